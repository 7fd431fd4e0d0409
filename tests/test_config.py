import pytest

from drakecap.activities import NAMES as ACTIVITIES
from drakecap.config import load_config
from drakecap.errors import DrakecapError


@pytest.mark.parametrize("activity", ACTIVITIES)
def test_every_activity_ships_valid_settings(activity):
    config = load_config(activity)
    assert config.dynamics.knots_per_second > 0 and config.dynamics.weights.coordinates > 0


def test_each_activity_is_one_module_and_one_settings_file():
    """The shipped settings files are base.yaml and one per activity, each activity's module
    naming itself as its file does."""
    from importlib import resources

    from drakecap.activities import ACTIVITIES as found

    files = {p.name for p in resources.files("drakecap.configs").iterdir() if p.name.endswith(".yaml")}
    assert files == {"base.yaml"} | {f"{name}.yaml" for name in ACTIVITIES}
    assert all(activity.name == name for name, activity in found.items())
    assert "jump" in found and list(found)[-1] == "other"          # "other" takes what is left


def test_mesh_density_follows_opencap(tmp_path):
    assert load_config("walking").dynamics.knots_per_second == 100
    assert load_config("sts").dynamics.knots_per_second == 50


@pytest.mark.parametrize("text, message", [
    ("dynamics:\n  knots_per_second: 50\n  filter_hz: 6\n  max_iterations: 9\n  weights:\n"
     "    coordinates: 1\n    speeds: 1\n    accelerations: 1\n    effort: 1\n  typo: 3\n",
     "unknown key 'typo'"),
    ("dynamics:\n  knots_per_second: fast\n", "knots_per_second must be float"),
    ("refine:\n  solver: newton\n", "refine solver 'newton'"),
    ("dynamics: [1, 2]\n", "expected a mapping"),
])
def test_bad_settings_are_named(tmp_path, text, message):
    path = tmp_path / "mine.yaml"
    path.write_text(text)
    with pytest.raises(DrakecapError, match=message):
        load_config(str(path))


def test_unknown_activity_is_a_clear_error():
    with pytest.raises(DrakecapError, match="neither an activity"):
        load_config("juggling")


def test_a_file_overrides_the_base_settings_and_an_activity_adds_to_them(tmp_path):
    """One source of every value: configs/base.yaml; a file or an activity changes some."""
    base = load_config("other")
    path = tmp_path / "mine.yaml"
    path.write_text("dynamics:\n  filter_hz: 5\n  coordinate_factors:\n    pelvis_tx: 2.0\n")
    mine = load_config(str(path))
    assert mine.dynamics.filter_hz == 5.0 and mine.dynamics.max_iterations == base.dynamics.max_iterations
    assert mine.dynamics.coordinate_factors == {**base.dynamics.coordinate_factors, "pelvis_tx": 2.0}
    assert mine.refine == base.refine
    walking = load_config("walking")
    assert walking.dynamics.coordinate_factors["mtp_angle_r"] == base.dynamics.coordinate_factors["mtp_angle_r"]
    assert walking.refine.stage2.flat_floor != base.refine.stage2.flat_floor

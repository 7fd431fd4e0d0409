import pytest

from drakecap.config import ACTIVITIES, load_config
from drakecap.errors import DrakecapError


@pytest.mark.parametrize("activity", ACTIVITIES)
def test_every_activity_ships_valid_settings(activity):
    config = load_config(activity)
    assert config.dynamics.knots_per_second > 0 and config.dynamics.weights.coordinates > 0


def test_mesh_density_follows_opencap(tmp_path):
    assert load_config("walking").dynamics.knots_per_second == 100
    assert load_config("sts").dynamics.knots_per_second == 50


@pytest.mark.parametrize("text, message", [
    ("dynamics:\n  knots_per_second: 50\n  filter_hz: 6\n  max_iterations: 9\n  weights:\n"
     "    coordinates: 1\n    speeds: 1\n    accelerations: 1\n    effort: 1\n  typo: 3\n",
     "unknown key 'typo'"),
    ("dynamics:\n  knots_per_second: fast\n", "knots_per_second must be float"),
    ("dynamics:\n  filter_hz: 6\n", "knots_per_second is missing"),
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

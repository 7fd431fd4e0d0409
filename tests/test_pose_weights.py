"""The set-up step: what it checks and what it says when it cannot fetch the weights."""

import zipfile

import pytest

from drakecap.errors import DrakecapError
from drakecap.pose import weights


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DRAKECAP_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_offline_with_nothing_cached_says_what_to_run(empty_cache, monkeypatch):
    monkeypatch.setenv("PIP_NO_INDEX", "1")          # pip as on a machine with no network
    assert not weights.is_set_up()
    with pytest.raises(DrakecapError, match=r"drakecap setup --wheel FILE.*pip download --no-deps mediapipe==0\.10\.21"):
        weights.load_graph("pose_detection")


def test_a_wheel_with_other_files_is_refused(empty_cache, tmp_path):
    wheel = tmp_path / "mediapipe-0.10.21-cp311-cp311-linux_x86_64.whl"
    with zipfile.ZipFile(wheel, "w") as archive:
        for member, _ in weights.MODELS.values():
            archive.writestr(member, b"not the BlazePose weights")
    with pytest.raises(DrakecapError, match="sha256"):
        weights.setup(wheel=wheel, log=lambda _: None)
    assert not weights.is_set_up()
    assert not any(weights.tflite_path(name).exists() for name in weights.MODELS)
    (tmp_path / "not.whl").write_bytes(b"plain text")
    with pytest.raises(DrakecapError, match="not a mediapipe==0.10.21 wheel"):
        weights.setup(wheel=tmp_path / "not.whl", log=lambda _: None)

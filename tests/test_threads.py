"""The thread count of the Torch and OpenCV stages: --threads, DRAKECAP_THREADS, the default."""

import os
import subprocess
import sys

import pytest

from drakecap.app.cli import main
from drakecap.errors import DrakecapError
from drakecap.threads import DEFAULT, ENV, resolve, set_threads


def test_the_option_wins_over_the_variable_which_wins_over_the_default(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    assert resolve() == DEFAULT
    monkeypatch.setenv(ENV, "3")
    assert resolve() == 3
    assert resolve(2) == 2


@pytest.mark.parametrize("text", ["two", "0", "-1", "1.5"])
def test_a_bad_thread_count_is_one_line(monkeypatch, text):
    monkeypatch.setenv(ENV, text)
    with pytest.raises(DrakecapError):
        resolve()


def test_torch_and_opencv_run_with_the_count_set():
    """In a fresh process (Torch's inter-op pool can be sized only before its first use)."""
    code = ("import cv2, torch; from drakecap.threads import set_threads; set_threads(); "
            "print(torch.get_num_threads(), torch.get_num_interop_threads(), cv2.getNumThreads())")
    env = dict(os.environ, **{ENV: "2"})
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["2", "2", "2"]
    set_threads(1)
    import torch
    assert torch.get_num_threads() == 1


def test_the_command_line_option_is_honoured(tmp_path, capsys):
    """`--threads N` reaches the stage before any work (here a refine that then fails on
    its missing input)."""
    import torch

    set_threads(1)
    assert main(["refine", str(tmp_path / "none.npz"), "--camera", str(tmp_path / "none.yaml"),
                 "--height", "1.7", "-o", str(tmp_path / "out"), "--threads", "2"]) == 2
    assert torch.get_num_threads() == 2
    assert "drakecap: error" in capsys.readouterr().err
    set_threads(1)
    assert main(["refine", str(tmp_path / "none.npz"), "--camera", str(tmp_path / "none.yaml"),
                 "--height", "1.7", "-o", str(tmp_path / "out"), "--threads", "0"]) == 2
    assert "threads" in capsys.readouterr().err


def test_every_stage_command_sets_the_blas_threads_before_numpy_loads(tmp_path):
    """NumPy's BLAS reads its thread count when it loads, which is after the options are read."""
    code = ("import os, sys; from drakecap.app.cli import main; assert 'numpy' not in sys.modules; "
            f"status = main(['ik', {str(tmp_path / 'none.trc')!r}, '--mass', '60', '-o', {str(tmp_path / 'o')!r}, "
            "'--threads', '3']); print(status, os.environ['OPENBLAS_NUM_THREADS'], os.environ['OMP_NUM_THREADS'])")
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=tmp_path)
    assert out.stdout.split() == ["2", "3", "3"], out.stderr[-2000:]

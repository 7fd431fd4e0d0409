"""The documentation's examples run as they stand."""

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_the_python_example_runs(tmp_path, monkeypatch, capsys):
    from drakecap.examples import example_video
    from helpers import needs_blazepose

    needs_blazepose()
    if not example_video().is_file():
        pytest.skip(f"the example video is not in {example_video().parent}: run `drakecap setup`")
    text = (DOCS / "python.md").read_text()
    code = "\n".join(re.findall(r"```python\n(.*?)```", text, re.S))
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "docs/python.md", "exec"), {})
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].endswith("frames usable") and "Gauss-Newton iterations" in printed[1]
    assert (tmp_path / "out" / "demo" / "ik" / "kinematics.mot").is_file()

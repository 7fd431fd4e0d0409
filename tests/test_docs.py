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
    assert (tmp_path / "out" / "python_demo" / "ik" / "kinematics.mot").is_file()


def test_every_option_of_every_command_is_in_cli_md():
    """docs/cli.md against the parser: each command's section names each of its options; the
    options every command shares are named once, before the first section."""
    import argparse

    from drakecap.app.cli import _parser

    text = (DOCS / "cli.md").read_text()
    preamble, *sections = re.split(r"^## ", text, flags=re.M)
    documented = {}
    for section in sections:
        for name in re.findall(r"`drakecap ([a-z-]+)", section.splitlines()[0]):
            documented[name] = documented.get(name, "") + section
    shared = {"--out", "--quiet", "--threads"}
    assert all(option in preamble for option in shared | {"--version"})
    commands = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    missing = {name: [option for action in command._actions for option in action.option_strings
                      if option.startswith("--") and option not in shared | {"--help"}
                      and option not in documented.get(name, "")]
               for name, command in commands.items()}
    assert set(documented) == set(commands)
    assert not any(missing.values()), missing

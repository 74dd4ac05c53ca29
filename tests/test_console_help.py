"""Every console script is installed and answers `--help` (a `%` in a field comment once crashed argparse's help
formatter). In this process: each script's entry function with `sys.argv` set as its console wrapper sets it, so the
suite pays the torch and LeRobot imports once, not once per script."""

import importlib
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
SCRIPTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_help_exits_zero_without_a_traceback(name, monkeypatch, capsys):
    assert Path(sys.executable).with_name(name).is_file(), f"{name} is not installed: pip install -e ."
    module, function = SCRIPTS[name].split(":")
    entry = getattr(importlib.import_module(module), function)
    monkeypatch.setattr(sys, "argv", [name, "--help"])
    with pytest.raises(SystemExit) as exit_:
        entry()
    out = capsys.readouterr()
    assert exit_.value.code in (0, None), out.err[-3000:]
    assert "usage" in out.out.lower() and "Traceback" not in out.out + out.err, out.out[-2000:] + out.err[-2000:]

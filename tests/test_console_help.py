"""Every console script answers `--help` (a `%` in a field comment once crashed argparse's help formatter)."""

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
SCRIPTS = sorted(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"])


@pytest.fixture(scope="module")
def helps() -> dict[str, subprocess.CompletedProcess]:
    """`<script> --help` of every script, started together (each spends seconds importing torch and LeRobot)."""
    procs = {name: subprocess.Popen([str(Path(sys.executable).with_name(name)), "--help"], stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True) for name in SCRIPTS}  # fmt: skip
    done = {}
    for name, p in procs.items():
        out, err = p.communicate(timeout=300)  # reads both pipes while waiting: a full pipe cannot block the child
        done[name] = subprocess.CompletedProcess(p.args, p.returncode, out, err)
    return done


@pytest.mark.parametrize("name", SCRIPTS)
def test_help_exits_zero_without_a_traceback(helps, name):
    result = helps[name]
    assert result.returncode == 0 and "Traceback" not in result.stdout + result.stderr, result.stderr[-3000:]
    assert "usage" in result.stdout.lower(), result.stdout[-2000:]

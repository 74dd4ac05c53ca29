"""Every script in examples/ runs, so the documented Python API never rots."""

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).parents[1] / "examples"


def run(script: str, *args: str) -> str:
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True, timeout=300,
        env={"HF_HUB_OFFLINE": "1", "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


@pytest.mark.slow
def test_train_then_act_and_inspect_skills(tmp_path):
    out = run("train_from_dataset.py", "--out", str(tmp_path / "policy"), "--steps", "20")
    assert "step 20: recon=" in out and "saved to" in out
    out = run("act_and_inspect_skills.py", "--policy", str(tmp_path / "policy"), "--root",
              str(tmp_path / "switching_dataset"))  # fmt: skip
    assert "skill per step (posterior argmax):" in out and "skills used:" in out and "goal" in out


def test_every_example_is_covered():
    assert {p.name for p in EXAMPLES.glob("*.py")} == {"train_from_dataset.py", "act_and_inspect_skills.py"}

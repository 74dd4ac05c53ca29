"""Bad input at the command line gives one clear `error:` line and no traceback (real CLI subprocesses)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
FIXTURE = Path(__file__).parent / "fixtures" / "checkpoints" / "v1" / "latentfb"


def run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / cmd[0]), *cmd[1:]], capture_output=True, text=True, env=ENV, timeout=300)


def one_clear_line(result: subprocess.CompletedProcess, *words: str) -> None:
    assert result.returncode != 0
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and all(w in errors[0] for w in words), result.stderr[-2000:]


@pytest.fixture
def corrupted(tmp_path) -> Path:
    ckpt = shutil.copytree(FIXTURE, tmp_path / "ckpt")
    data = (ckpt / "model.safetensors").read_bytes()
    (ckpt / "model.safetensors").write_bytes(data[: len(data) // 2])  # truncated, as by an interrupted copy
    return ckpt


@pytest.mark.slow
def test_wrong_policy_path(tmp_path):
    one_clear_line(run("latentfb-robustness", f"--policy_paths=[{tmp_path / 'nothing'}]", "--env.type=fetch_push",
                       f"--output_dir={tmp_path / 'out'}"), "policy_paths", "config.json")  # fmt: skip
    one_clear_line(run("latentfb-push", f"--policy.path={tmp_path / 'nothing'}", "--repo_id=me/x"), "policy.path")


@pytest.mark.slow
def test_corrupted_model_safetensors(corrupted, tmp_path):
    one_clear_line(run("latentfb-robustness", f"--policy_paths=[{corrupted}]", "--env.type=fetch_push",
                       "--n_episodes=1", f"--output_dir={tmp_path / 'out'}"), "model.safetensors",
                   "corrupted or truncated")  # fmt: skip


@pytest.mark.slow
def test_env_type_without_an_expert(tmp_path):
    one_clear_line(run("latentfb-collect", "--env.type=pusht", f"--root={tmp_path / 'd'}", "--n_episodes=1"),
                   "env.type", "scripted expert")  # fmt: skip


@pytest.mark.slow
def test_push_without_repo_id_or_with_a_missing_eval_file(tmp_path):
    one_clear_line(run("latentfb-push", f"--policy.path={FIXTURE}"), "repo_id", "<user>/<name>")
    one_clear_line(run("latentfb-push", f"--policy.path={FIXTURE}", "--repo_id=me/x",
                       f"--eval_path={tmp_path / 'none.json'}"), "eval_path")  # fmt: skip


@pytest.mark.slow
def test_dataset_whose_features_do_not_match_the_policy(switching_dataset, tmp_path):
    # The fixture policy reads a 28-d FetchPush state; the switching dataset has a 2-d one.
    one_clear_line(run("latentfb-skills", f"--policy.path={FIXTURE}", "--dataset.repo_id=local/switching",
                       f"--dataset.root={switching_dataset}", f"--output_dir={tmp_path / 'out'}"),
                   "observation.state")  # fmt: skip


@pytest.mark.slow
def test_reference_dataset_without_stats(tmp_path):
    data = tmp_path / "fetch_push"
    collect = run("latentfb-collect", "--n_episodes=2", f"--root={data}", "--progress=false")
    assert collect.returncode == 0, collect.stderr[-2000:]
    (data / "meta" / "stats.json").unlink()
    one_clear_line(run("latentfb-robustness", f"--policy_paths=[{FIXTURE}]", "--env.type=fetch_push",
                       f"--reference_stats={data}", "--n_episodes=1", f"--output_dir={tmp_path / 'out'}"),
                   "reference_stats")  # fmt: skip

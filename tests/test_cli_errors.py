"""Bad input at the command line gives one clear `error:` line and no traceback (each command's entry function, in
this process: conftest's `command`; tests/test_console_help.py checks that every command is installed)."""

import shutil
from pathlib import Path

import pytest
from conftest import CommandResult

FIXTURE = Path(__file__).parent / "fixtures" / "checkpoints" / "v1" / "latentfb"


def one_clear_line(result: CommandResult, *words: str) -> None:
    assert result.failed
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and all(w in errors[0] for w in words), result.stderr[-2000:]


@pytest.fixture
def corrupted(tmp_path) -> Path:
    ckpt = shutil.copytree(FIXTURE, tmp_path / "ckpt")
    data = (ckpt / "model.safetensors").read_bytes()
    (ckpt / "model.safetensors").write_bytes(data[: len(data) // 2])  # truncated, as by an interrupted copy
    return ckpt


def test_wrong_policy_path(command, tmp_path):
    one_clear_line(command("latentfb-robustness", f"--policy_paths=[{tmp_path / 'nothing'}]", "--env.type=fetch_push",
                       f"--output_dir={tmp_path / 'out'}"), "policy_paths", "config.json")  # fmt: skip
    one_clear_line(command("latentfb-push", f"--policy.path={tmp_path / 'nothing'}", "--repo_id=me/x"), "policy.path")


def test_corrupted_model_safetensors(command, corrupted, tmp_path):
    one_clear_line(command("latentfb-robustness", f"--policy_paths=[{corrupted}]", "--env.type=fetch_push",
                       "--n_episodes=1", f"--output_dir={tmp_path / 'out'}"), "model.safetensors",
                   "corrupted or truncated")  # fmt: skip


def test_env_type_without_an_expert(command, tmp_path):
    one_clear_line(command("latentfb-collect", "--env.type=pusht", f"--root={tmp_path / 'd'}", "--n_episodes=1"),
                   "env.type", "scripted expert")  # fmt: skip


def test_push_without_repo_id_or_with_a_missing_eval_file(command, tmp_path):
    one_clear_line(command("latentfb-push", f"--policy.path={FIXTURE}"), "repo_id", "<user>/<name>")
    one_clear_line(command("latentfb-push", f"--policy.path={FIXTURE}", "--repo_id=me/x",
                       f"--eval_path={tmp_path / 'none.json'}"), "eval_path")  # fmt: skip


def test_dataset_whose_features_do_not_match_the_policy(command, switching_dataset, tmp_path):
    # The fixture policy reads a 28-d FetchPush state; the switching dataset has a 2-d one.
    one_clear_line(command("latentfb-skills", f"--policy.path={FIXTURE}", "--dataset.repo_id=local/switching",
                       f"--dataset.root={switching_dataset}", f"--output_dir={tmp_path / 'out'}"),
                   "observation.state")  # fmt: skip


def test_reference_dataset_without_stats(command, tmp_path):
    data = tmp_path / "fetch_push"
    collect = command("latentfb-collect", "--n_episodes=2", f"--root={data}", "--progress=false")
    assert not collect.failed, collect.stderr[-2000:]
    (data / "meta" / "stats.json").unlink()
    one_clear_line(command("latentfb-robustness", f"--policy_paths=[{FIXTURE}]", "--env.type=fetch_push",
                       f"--reference_stats={data}", "--n_episodes=1", f"--output_dir={tmp_path / 'out'}"),
                   "reference_stats")  # fmt: skip

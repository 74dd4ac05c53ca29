"""Closed-loop checkpoint selection (`evaluation.selection`): which checkpoints a run saved, which one is kept, and
`latentfb-select`'s errors. The command end to end on real lerobot-train checkpoints is in
tests/test_robustness_cli.py (it shares that file's trained runs)."""

import json
import os
from pathlib import Path

import pytest

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.selection import best, run_checkpoints


def fake_checkpoint(folder: Path) -> Path:
    """A folder with a config.json: what `run_checkpoints` counts as a saved checkpoint (nothing loads it here)."""
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"type": "latentfb"}))
    return folder


def test_lerobot_train_checkpoints_are_listed_by_step_without_the_last_link(tmp_path):
    for step in ("000010", "000002", "000100"):
        fake_checkpoint(tmp_path / "checkpoints" / step / "pretrained_model")
    os.symlink(tmp_path / "checkpoints" / "000100", tmp_path / "checkpoints" / "last")
    (tmp_path / "checkpoints" / "000200").mkdir()  # a checkpoint still being written: no pretrained_model yet
    found = run_checkpoints(tmp_path)
    assert [step for step, _ in found] == [2, 10, 100]  # numeric order, not the folder names' string order
    assert found[1][1] == tmp_path / "checkpoints" / "000010" / "pretrained_model"


def test_the_project_trainers_snapshots_are_listed_by_step(tmp_path):
    for step in (8000, 2000, 10000):
        fake_checkpoint(tmp_path / "snapshots" / f"step_{step}")
    assert run_checkpoints(tmp_path) == [(s, tmp_path / "snapshots" / f"step_{s}") for s in (2000, 8000, 10000)]


def test_a_run_without_saved_checkpoints_says_how_to_save_them(tmp_path):
    fake_checkpoint(tmp_path / "pretrained_model")  # a lone checkpoint is not a run
    with pytest.raises(LatentFBError, match=r"policy_paths.*no checkpoint there.*--save_freq"):
        run_checkpoints(tmp_path)


def sweep(scales: list[float], success: dict[str, list[float]], auc: dict[str, float | None]) -> dict:
    """The fields of an `evaluate_robustness` result that `best` reads."""
    return {"noise_scales": scales, "noise_kind": "gauss",
            "policies": {n: {"success": s, "auc": auc[n]} for n, s in success.items()}}  # fmt: skip


def test_the_highest_auc_is_kept_and_a_tie_goes_to_the_first():
    names = ["a", "b", "c"]
    result = sweep([0.0, 0.2], {n: [1.0, 0.0] for n in names}, {"a": 0.2, "b": 0.5, "c": 0.5})
    chosen = best(result, names)
    assert chosen == {"key": "auc", "criterion": "auc", "scores": [0.2, 0.5, 0.5], "index": 1}
    assert best(result, ["c", "b", "a"])["index"] == 0  # the order given decides a tie: c before b


def test_one_severity_keeps_the_highest_success_there():
    result = sweep([0.1], {"a": [0.4], "b": [0.9]}, {"a": None, "b": None})
    assert best(result, ["a", "b"]) == {"key": "success", "criterion": "success at σ=0.1", "scores": [0.4, 0.9],
                                        "index": 1}  # fmt: skip


def test_runs_whose_folders_share_a_name_must_be_named(tmp_path, command):
    done = command("latentfb-select", f"--policy_paths=[{tmp_path / 'a' / 'run'},{tmp_path / 'b' / 'run'}]",
                   "--env.type=fetch_push", f"--output_dir={tmp_path / 'out'}")  # fmt: skip
    assert done.failed and "policy_names" in done.stderr and "['run', 'run']" in done.stderr, done.stderr[-2000:]
    assert "--policy_names='[a,b]'" in done.stderr and "Traceback" not in done.stderr

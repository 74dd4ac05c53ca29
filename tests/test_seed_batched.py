"""seed_batched: K training seeds in one vectorised run, each member as if trained alone (`train_in_memory`) with its
seed, up to float summation order (batched vs single GEMMs); its own plateau, its own checkpoint."""

import json
import logging
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from conftest import random_batch, small_policy
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors
from safetensors.torch import load_file

from lerobot_latentfb import LatentFBConfig
from lerobot_latentfb.benchmarks.jobs import TrainJob, reusable, seed_groups, train, train_all
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.seed_batched import seed_batched, why_not_batched
from lerobot_latentfb.training import Plateau, train_in_memory

SEEDS = [0, 1, 2]
REL = 1e-4  # the issue's: weights within 1e-4 (relative) after 20 steps


def config(head: str = "latentfb", **overrides) -> LatentFBConfig:
    return LatentFBConfig(head=head, n_skills=3, latent_dim=4, hidden_dims=(16,), device="cpu", **overrides)


def both(dataset, tmp_path: Path, make_config, steps: int = 20, **kwargs) -> tuple[list[Path], list[Path]]:
    """Each seed trained alone, and all of them seed-batched: their pretrained_model folders."""
    alone = [train_in_memory(make_config(), dataset, steps, 16, s, tmp_path / f"alone{s}", False, **kwargs)
             for s in SEEDS]  # fmt: skip
    batched = seed_batched(make_config(), dataset, steps, 16, SEEDS, [tmp_path / f"batched{s}" for s in SEEDS], False,
                           **kwargs)  # fmt: skip
    return alone, batched


def relative_gap(a: Path, b: Path) -> float:
    x, y = ({k: v.double() for k, v in load_file(c / "model.safetensors").items()} for c in (a, b))
    assert x.keys() == y.keys()
    return max(((x[k] - y[k]).abs().max() / x[k].abs().max().clamp_min(1e-12)).item() for k in x)


def log(ckpt: Path) -> dict:
    return json.loads((ckpt.parent / "training_log.json").read_text())


@pytest.fixture(scope="module")
def dataset(switching_dataset):
    return LeRobotDataset("local/switching", root=switching_dataset)


@pytest.mark.parametrize(("head", "controller"), [("latentfb", "p"), ("mdn_fb", "p"), ("mdn", "p"), ("bc", "p"),
                                                  ("latentfb", "pi"), ("mdn_fb", "pi"),
                                                  ("latentfb", "goal_descent")])  # fmt: skip
def test_every_member_is_its_seed_trained_alone(dataset, tmp_path, head, controller):
    extra = {"pi": {"controller": "pi"}, "goal_descent": {"goal_descent_weight": 1.0}}.get(controller, {})
    alone, batched = both(dataset, tmp_path, lambda: config(head, **extra))
    for a, b in zip(alone, batched, strict=True):
        assert relative_gap(a, b) < REL
        assert log(b)["log"][-1]["loss"] == pytest.approx(log(a)["log"][-1]["loss"], rel=1e-4)
        assert log(b)["settings"]["seed_batched"] == len(SEEDS)
    assert relative_gap(alone[0], alone[1]) > 0.01  # the seeds differ: the check above can fail
    policy = LatentFBPolicy.from_pretrained(batched[1])  # an ordinary checkpoint, as LeRobot's factory loads it
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(batched[1]))
    action = post(policy.select_action(pre({"observation.state": torch.zeros(2)})))
    assert action.shape == (1, 2) and torch.isfinite(action).all()


def test_members_stop_at_their_own_plateau_and_keep_their_own_weights(dataset, tmp_path, val_dataset):
    """The same plateau steps, kept steps and held-out curves as alone, though the members stop at different steps
    (a stopped member leaves the stack, the others go on with their Adam state)."""
    plateau = Plateau(eval_every=10, patience=1, min_steps=20, max_steps=300, rel_tol=0.05)
    alone, batched = both(dataset, tmp_path, config, val_dataset=val_dataset, plateau=plateau)
    stops = [log(a)["settings"]["plateau_step"] for a in alone]
    assert len(set(stops)) > 1 and all(stops), stops  # the test needs members that stop apart
    for a, b in zip(alone, batched, strict=True):
        assert log(b)["settings"]["plateau_step"] == log(a)["settings"]["plateau_step"]
        assert log(b)["settings"]["kept_step"] == log(a)["settings"]["kept_step"]
        curve = lambda ckpt: [row["val_loss"] for row in log(ckpt)["log"]]  # noqa: E731
        assert curve(b) == pytest.approx(curve(a), rel=1e-4)
        assert relative_gap(a, b) < REL


@pytest.fixture(scope="module")
def val_dataset(switching_dataset):
    return LeRobotDataset("local/switching", root=switching_dataset, episodes=list(range(15, 20)))


@pytest.mark.slow
def test_held_out_curves_agree_over_2000_steps(dataset, val_dataset, tmp_path):
    """The issue's long check: summation-order differences do not grow into a different model."""
    alone, batched = both(dataset, tmp_path, config, steps=2000, val_dataset=val_dataset)
    for a, b in zip(alone, batched, strict=True):
        for row_a, row_b in zip(log(a)["log"], log(b)["log"], strict=True):
            assert row_b["val_loss"] == pytest.approx(row_a["val_loss"], rel=0.01), (row_a["step"], row_a, row_b)


def test_a_non_finite_loss_stops_the_run_before_its_update_as_alone(dataset, tmp_path):
    """An lr that diverges: the same error, at the same step, as the seed trained alone; nothing is written."""
    make = lambda: config("mdn", optimizer_lr=1e4, action_std_floor=1e-6)  # noqa: E731
    with pytest.raises(LatentFBError, match="a finite loss") as alone:
        train_in_memory(make(), dataset, 200, 16, SEEDS[0], tmp_path / "alone", False)
    with pytest.raises(LatentFBError, match="a finite loss") as batched:
        seed_batched(make(), dataset, 200, 16, SEEDS, [tmp_path / f"b{s}" for s in SEEDS], False)
    step = lambda error: str(error.value).split("at training step ")[1].split(" ")[0]  # noqa: E731
    assert step(batched) == step(alone)
    assert not any((tmp_path / f"b{s}").exists() for s in SEEDS)


def test_what_cannot_be_vectorised_trains_one_seed_at_a_time_and_says_so(dataset, tmp_path, caplog):
    make = lambda: config(goal_init="kmeans")  # noqa: E731
    assert "goal_init=kmeans" in why_not_batched(make())
    assert why_not_batched(config()) is None and why_not_batched(config("bc")) is None
    with caplog.at_level(logging.INFO):
        alone, batched = both(dataset, tmp_path, make, steps=5)
    assert any("one seed at a time" in r.getMessage() and "kmeans" in r.getMessage() for r in caplog.records)
    assert all(relative_gap(a, b) == 0.0 for a, b in zip(alone, batched, strict=True))


def test_seeds_and_output_dirs_must_pair_up(dataset, tmp_path):
    with pytest.raises(LatentFBError, match="seeds.*one output_dir each"):
        seed_batched(config(), dataset, 5, 16, [0, 1], [tmp_path / "a"], False)
    with pytest.raises(LatentFBError, match="seeds.*distinct"):
        seed_batched(config(), dataset, 5, 16, [0, 0], [tmp_path / "a", tmp_path / "b"], False)


def test_snapshots_are_those_of_the_seed_trained_alone(dataset, tmp_path):
    alone, batched = both(dataset, tmp_path, config, steps=6, snapshot_every=3)
    for a, b in zip(alone, batched, strict=True):
        for step in ("step_3", "step_6"):
            assert relative_gap(a.parent / "snapshots" / step, b.parent / "snapshots" / step) < REL


def job(switching_dataset: Path, out: Path, seed: int, head: str = "latentfb") -> TrainJob:
    settings = {"n_skills": 3, "latent_dim": 4, "hidden_dims": (16,), "device": "cpu"}
    return TrainJob(head, settings, "local/switching", switching_dataset, out / f"{head}_s{seed}", seed, 16, steps=5)


def test_train_all_batches_the_seeds_of_one_configuration(switching_dataset, tmp_path):
    """Jobs that differ only in seed share a seed-batched run, split so that every worker trains, unless the groups
    would be too small to pay; the others train alone; each member's folder is what `train` writes, and a rerun
    reuses it."""
    jobs = [job(switching_dataset, tmp_path, s) for s in range(4)] + [job(switching_dataset, tmp_path, 0, "bc")]
    jobs.append(replace(jobs[0], steps=6, out=tmp_path / "longer"))  # another budget: another configuration
    assert seed_groups(jobs, workers=1) == [[0, 1, 2, 3], [4], [5]]
    assert seed_groups(jobs, workers=2) == [[0], [1], [2], [3], [4], [5]]  # two groups of 2: each seed alone
    many = [replace(jobs[0], seed=s, out=tmp_path / str(s)) for s in range(20)]
    assert seed_groups(many, workers=2) == [list(range(g, 20, 3)) for g in range(3)]  # ⌈20 / 8⌉ = 3 groups
    assert seed_groups(many[:8], workers=2) == [[0, 2, 4, 6], [1, 3, 5, 7]]
    paths = train_all(jobs, workers=1, launcher="local")
    assert paths == [j.checkpoint for j in jobs]
    batched = [log(p)["settings"].get("seed_batched") for p in paths]
    assert batched == [4, 4, 4, 4, None, None]
    alone = train(replace(jobs[1], out=tmp_path / "alone"))
    assert relative_gap(alone, paths[1]) < REL
    assert all(reusable(j) for j in jobs)
    stamps = [(p / "model.safetensors").stat().st_mtime_ns for p in paths]
    train_all(jobs, workers=1, launcher="local")
    assert [(p / "model.safetensors").stat().st_mtime_ns for p in paths] == stamps


def test_train_bf16_runs_the_training_gemms_in_bfloat16_and_evaluates_in_float32(dataset, tmp_path):
    """A training step's loss under bf16 autocast differs from float32's by bf16's rounding; a no-grad evaluation is
    float32's exactly; a seed-batched bf16 member stays near its seed trained alone in bf16 (both round the GEMMs)."""
    policy, batch = small_policy(), random_batch(32)
    torch.manual_seed(1)
    fp32 = policy.forward(batch)[0]
    policy.config.train_bf16 = True
    torch.manual_seed(1)
    bf16 = policy.forward(batch)[0]
    assert bf16.dtype == torch.float32 and 0 < abs(bf16.item() - fp32.item()) < 0.05 * abs(fp32.item())
    with torch.no_grad():
        torch.manual_seed(1)
        evaluated = policy.forward(batch)[0]
    policy.config.train_bf16 = False
    with torch.no_grad():
        torch.manual_seed(1)
        assert evaluated.item() == policy.forward(batch)[0].item()
    alone, batched = both(dataset, tmp_path, lambda: config(train_bf16=True))
    assert all(relative_gap(a, b) < 0.05 for a, b in zip(alone, batched, strict=True))


def test_a_bad_train_bf16_is_refused_by_name():
    with pytest.raises(LatentFBError, match=r"policy.train_bf16.*true or false.*'yes'"):
        config(train_bf16="yes")

"""Short in-process training on a known switching system: the ELBO must rise."""

import json

import numpy as np
import pytest
import torch
from conftest import small_config

from lerobot_latentfb.datasets import switching_system
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy


def normalised_switching_data(n_episodes: int) -> dict[str, torch.Tensor]:
    episodes = list(switching_system.episodes(n_episodes, seed=0))
    states = np.concatenate([e[0] for e in episodes])
    actions = np.concatenate([e[1] for e in episodes])
    norm = lambda x: torch.tensor((x - x.mean(0)) / x.std(0), dtype=torch.float32)  # noqa: E731
    return {"observation.state": norm(states), "action": norm(actions)}


def test_elbo_rises_on_a_known_switching_system():
    data = normalised_switching_data(30)
    torch.manual_seed(0)
    cfg = small_config("latentfb", 2, 2, n_skills=4, hidden_dims=(64, 64), n_latent_samples=4)
    policy = LatentFBPolicy(cfg)

    def full_data_terms() -> dict[str, float]:
        torch.manual_seed(123)  # the same z samples before and after
        with torch.no_grad():
            return policy.forward(data)[1]

    before = full_data_terms()
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    n = len(data["action"])
    for _ in range(150):
        idx = torch.randint(0, n, (128,))
        loss, _ = policy.forward({k: v[idx] for k, v in data.items()})
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after = full_data_terms()
    assert after["elbo"] > before["elbo"] + 1.0, (before, after)
    assert after["action_log_lik"] > before["action_log_lik"] + 0.5, (before, after)
    assert after["recon"] > before["recon"], (before, after)


def test_in_memory_training_writes_a_lerobot_checkpoint(switching_dataset, tmp_path):
    """training.py's checkpoint loads through LeRobot's factory exactly like a lerobot-train one."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    from lerobot_latentfb import LatentFBConfig
    from lerobot_latentfb.training import train_in_memory

    dataset = LeRobotDataset("local/switching", root=switching_dataset)
    config = LatentFBConfig(head="mdn", n_skills=3, latent_dim=4, hidden_dims=(16,), device="cpu")
    ckpt = train_in_memory(config, dataset, steps=5, batch_size=16, seed=0, output_dir=tmp_path, progress=False)
    loaded_cfg = PreTrainedConfig.from_pretrained(ckpt)
    policy = get_policy_class(loaded_cfg.type).from_pretrained(ckpt)
    pre, post = make_pre_post_processors(loaded_cfg, pretrained_path=str(ckpt))
    # the saved normaliser uses the dataset's stats: the dataset mean maps to 0
    mean = torch.tensor(dataset.meta.stats["observation.state"]["mean"], dtype=torch.float32)
    torch.testing.assert_close(pre({"observation.state": mean})["observation.state"], torch.zeros(1, 2))
    action = post(policy.select_action(pre({"observation.state": mean})))
    assert action.shape == (1, 2) and torch.isfinite(action).all()


def test_in_memory_training_builds_histories_for_the_lstm_backbone(switching_dataset, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_latentfb import LatentFBConfig
    from lerobot_latentfb.processor_latentfb import make_latentfb_pre_post_processors
    from lerobot_latentfb.training import normalised_frames, train_in_memory

    dataset = LeRobotDataset("local/switching", root=switching_dataset)
    config = LatentFBConfig(head="latentfb", n_skills=3, latent_dim=4, hidden_dims=(16,), n_obs_steps=3, device="cpu")
    ckpt = train_in_memory(config, dataset, steps=3, batch_size=16, seed=0, output_dir=tmp_path, progress=False)
    assert LatentFBPolicy.from_pretrained(ckpt).model.backbone.history is not None
    pre, _ = make_latentfb_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    flat, history = normalised_frames(dataset, pre), normalised_frames(dataset, pre, n_obs_steps=3)
    assert history["observation.state"].shape == (len(flat["action"]), 3, 2)
    torch.testing.assert_close(history["observation.state"][:, -1], flat["observation.state"])  # current frame last
    torch.testing.assert_close(history["observation.state"][0, 0], flat["observation.state"][0])  # padded at start


def test_plateau_training_stops_when_held_out_demos_stop_improving(switching_dataset, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_latentfb import LatentFBConfig
    from lerobot_latentfb.processor_latentfb import make_latentfb_pre_post_processors
    from lerobot_latentfb.training import Plateau, held_out_metrics, normalised_frames, train_in_memory

    train = LeRobotDataset("local/switching", root=switching_dataset, episodes=list(range(15)))
    val = LeRobotDataset("local/switching", root=switching_dataset, episodes=list(range(15, 20)))
    cfg = LatentFBConfig(head="mdn", n_skills=3, latent_dim=4, hidden_dims=(32, 32), device="cpu", optimizer_lr=3e-2)
    plateau = Plateau(eval_every=20, patience=2, min_steps=40, max_steps=2000, rel_tol=0.5)
    out = train_in_memory(cfg, train, 0, 64, 0, tmp_path / "run", False, val, plateau)
    log = json.loads((tmp_path / "run" / "training_log.json").read_text())
    settings, curve = log["settings"], log["log"]
    # With a 50% improvement requirement the plateau comes long before the cap, after `patience` flat evals.
    assert settings["plateau_step"] is not None and settings["plateau_step"] < plateau.max_steps
    assert settings["steps"] == settings["plateau_step"] == curve[-1]["step"]
    # The kept weights are those with the best held-out executed-action error, and they are what was saved.
    best = min(curve, key=lambda r: r["val_action_mse"])
    assert settings["kept_step"] == best["step"]
    policy = LatentFBPolicy.from_pretrained(out)
    preprocess, _ = make_latentfb_pre_post_processors(policy.config, dataset_stats=train.meta.stats)
    again = held_out_metrics(policy, normalised_frames(val, preprocess))
    assert abs(again["val_action_mse"] - best["val_action_mse"]) < 1e-5
    with pytest.raises(LatentFBError, match="val_dataset"):
        train_in_memory(cfg, train, 0, 64, 0, tmp_path / "bad", False, None, plateau)
    # keep_from_min_steps: the same run (deterministic), but the kept weights are the best evaluation from min_steps
    # on; a floor above the unrestricted best makes the two differ
    floor = Plateau(eval_every=20, patience=2, min_steps=best["step"] + 40, max_steps=2000, rel_tol=0.5)
    train_in_memory(cfg, train, 0, 64, 0, tmp_path / "floor", False, val, floor, keep_from_min_steps=True)
    floored = json.loads((tmp_path / "floor" / "training_log.json").read_text())
    eligible = [r for r in floored["log"] if r["step"] >= floor.min_steps]
    assert floored["settings"]["kept_step"] == min(eligible, key=lambda r: r["val_action_mse"])["step"]
    assert floored["settings"]["kept_step"] >= floor.min_steps > settings["kept_step"]


def test_snapshots_are_loadable_checkpoints_and_change_no_training(switching_dataset, tmp_path):
    """train_in_memory(snapshot_every=3) saves steps 3 and 6 as checkpoints and trains exactly as without them; a run
    without snapshots cannot be selected from (`jobs.closed_loop_selection` says how to get them)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from safetensors.torch import load_file

    from lerobot_latentfb import LatentFBConfig
    from lerobot_latentfb.benchmarks.jobs import closed_loop_selection
    from lerobot_latentfb.training import train_in_memory

    dataset = LeRobotDataset("local/switching", root=switching_dataset)
    runs = {}
    for name, every in (("plain", 0), ("snapshots", 3)):
        config = LatentFBConfig(head="latentfb", n_skills=3, latent_dim=4, hidden_dims=(16,), device="cpu")
        train_in_memory(config, dataset, steps=6, batch_size=16, seed=0, output_dir=tmp_path / name, progress=False,
                        snapshot_every=every)  # fmt: skip
        runs[name] = load_file(tmp_path / name / "pretrained_model" / "model.safetensors")
    assert runs["plain"].keys() == runs["snapshots"].keys()
    assert all(torch.equal(runs["plain"][k], runs["snapshots"][k]) for k in runs["plain"])
    snapshots = tmp_path / "snapshots" / "snapshots"
    assert sorted(p.name for p in snapshots.iterdir()) == ["step_3", "step_6"]
    last = load_file(snapshots / "step_6" / "model.safetensors")
    assert all(torch.equal(last[k], runs["plain"][k]) for k in last)  # a fixed budget keeps the last step
    assert LatentFBPolicy.from_pretrained(snapshots / "step_3").config.n_skills == 3
    with pytest.raises(LatentFBError, match=r"run_dir.*no checkpoint there.*snapshot_every > 0"):
        closed_loop_selection(tmp_path / "plain", None, (0.0, 0.1), 0, 1, tmp_path, tmp_path / "x.json")

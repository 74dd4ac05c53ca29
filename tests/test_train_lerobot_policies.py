"""`training.train_in_memory` on LeRobot's own policy types (ACT, Diffusion) as the peers benchmark trains them:
LeRobot's factories, the delta-timestamp frames lerobot-train's loader gives, the held-out plateau, and a checkpoint
the project's loader and the robustness tool read."""

import json
import math

import pytest
import torch
from lerobot.configs import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_policy_config, make_pre_post_processors
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_latentfb.benchmarks import peers
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.scripts.collect import main as collect
from lerobot_latentfb.training import Plateau, train_in_memory, windowed_frames

TINY = {  # a few ms per step on one core
    "act": {"dim_model": 32, "n_heads": 2, "dim_feedforward": 64, "n_encoder_layers": 1, "n_decoder_layers": 1,
            "chunk_size": 4, "n_action_steps": 4, "use_vae": False, "pretrained_backbone_weights": None},
    "diffusion": {"down_dims": (16, 32), "horizon": 8, "n_action_steps": 4, "num_inference_steps": 2,
                  "diffusion_step_embed_dim": 16, "pretrained_backbone_weights": None},
}  # fmt: skip


@pytest.fixture(scope="module")
def split_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("split") / "data"
    collect(["--env.type=fetch_push", "--env.state_split=true", "--env.render_mode=null", "--n_episodes=4",
             "--seed=0", f"--root={root}", "--repo_id=local/split", "--progress=false"])  # fmt: skip
    return root


def config(policy_type: str, **settings) -> PreTrainedConfig:
    return make_policy_config(policy_type, device="cpu", push_to_hub=False, **{**TINY[policy_type], **settings})


def test_frames_are_the_loaders_windows_normalised(split_data):
    dataset = LeRobotDataset("local/split", root=split_data, episodes=[0, 1])
    cfg = config("diffusion")
    make_policy(cfg, ds_meta=dataset.meta)  # fills the features from the dataset, as lerobot-train does
    pre, _ = make_pre_post_processors(cfg, dataset_stats=dataset.meta.stats)
    frames = windowed_frames(dataset, cfg, pre)
    n = dataset.num_frames
    assert frames[OBS_STATE].shape == (n, 2, 10) and frames[OBS_ENV_STATE].shape == (n, 2, 18)
    assert frames[ACTION].shape == (n, 8, 3) and frames["action_is_pad"].shape == (n, 8)
    assert frames[f"{OBS_STATE}_is_pad"][0].tolist() == [True, False]  # an episode's first frame has no past
    assert frames["action_is_pad"][n - 1].tolist() == [False, False] + [True] * 6  # nor its last a future (n_obs 2)
    low, high = (torch.as_tensor(dataset.meta.stats[OBS_STATE][k], dtype=torch.float32) for k in ("min", "max"))
    expected = (dataset[5][OBS_STATE] - low) / (high - low)
    torch.testing.assert_close(frames[OBS_STATE][5, -1], expected * 2 - 1, rtol=1e-5, atol=1e-5)  # MIN_MAX to [−1, 1]


@pytest.mark.parametrize("policy_type", ["act", "diffusion"])
def test_a_lerobot_policy_trains_to_its_plateau_and_loads(policy_type, split_data, tmp_path):
    train, val = (LeRobotDataset("local/split", root=split_data, episodes=e) for e in ([0, 1, 2], [3]))
    plateau = Plateau(eval_every=2, patience=1, min_steps=2, max_steps=6)
    ckpt = train_in_memory(config(policy_type), train, 0, 8, 0, tmp_path / "run", False, val, plateau)
    log = json.loads((tmp_path / "run" / "training_log.json").read_text())
    assert log["settings"]["episodes"] == 3 and log["log"][0]["step"] == 2
    assert all(math.isfinite(row["val_loss"]) and math.isfinite(row["val_action_mse"]) for row in log["log"])
    loaded = load_policy(policy_type, ckpt, None, "cpu")
    assert loaded.config.type == policy_type
    obs = {OBS_STATE: torch.zeros(1, 10), OBS_ENV_STATE: torch.zeros(1, 18)}
    loaded.policy.reset()
    action = loaded.postprocessor(loaded.policy.select_action(loaded.preprocessor(obs)))
    assert action.shape == (1, 3) and torch.isfinite(action).all()


@pytest.mark.parametrize("policy_type", ["act", "diffusion"])
def test_the_peers_normalise_the_environment_state_lerobots_defaults_leave_it_raw(policy_type, split_data):
    dataset = LeRobotDataset("local/split", root=split_data)
    stats = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in dataset.meta.stats[OBS_ENV_STATE].items()}
    obs = {OBS_STATE: torch.as_tensor(dataset.meta.stats[OBS_STATE]["mean"], dtype=torch.float32)[None],
           OBS_ENV_STATE: stats["max"][None]}  # fmt: skip
    peer = peers.PRESETS["default"].policies[policy_type].settings["normalization_mapping"]
    seen = {}
    for label, mapping in (("lerobot", None), ("peers", peer)):
        cfg = config(policy_type) if mapping is None else config(policy_type, normalization_mapping=mapping)
        make_policy(cfg, ds_meta=dataset.meta)
        pre, _ = make_pre_post_processors(cfg, dataset_stats=dataset.meta.stats)
        seen[label] = pre(dict(obs))[OBS_ENV_STATE][0]
    torch.testing.assert_close(seen["lerobot"], stats["max"])  # LeRobot 0.6.1: no ENV entry, the raw coordinates
    if policy_type == "diffusion":  # MIN_MAX to [−1, 1]: the data's maximum is 1 (a constant dimension's value −1)
        expected = torch.where(stats["max"] > stats["min"], torch.ones(18), -torch.ones(18))
    else:  # MEAN_STD
        expected = (stats["max"] - stats["mean"]) / (stats["std"] + 1e-8)
    torch.testing.assert_close(seen["peers"], expected, rtol=1e-4, atol=1e-4)

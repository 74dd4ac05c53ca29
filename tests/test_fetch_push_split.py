"""`--env.state_split=true`: FetchPush's 28-d state as the robot's observation.state and the block's and goal's
observation.environment_state (what ACT and Diffusion need), the same information and the same episodes; the expert,
`latentfb-collect`, the robustness tool's expert row, LeRobot's ACT and latentfb all read it."""

import json

import numpy as np
import pytest
import torch
from conftest import lerobot_train_here
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs.utils import env_to_policy_features
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from lerobot_latentfb.envs.experts import EXPERTS
from lerobot_latentfb.envs.fetch_push import (
    ENVIRONMENT_NAMES,
    ROBOT_NAMES,
    STATE_NAMES,
    FetchPushEnvConfig,
    join_split_state,
    make_fetch_push_env,
)
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.evaluation.robustness import evaluate_kinds
from lerobot_latentfb.scripts.collect import main as collect

SPLIT = FetchPushEnvConfig(state_split=True, render_mode=None)


def test_the_split_partitions_the_28_dims_into_robot_and_environment():
    assert len(ROBOT_NAMES) == 10 and len(ENVIRONMENT_NAMES) == 18
    assert sorted(ROBOT_NAMES + ENVIRONMENT_NAMES) == sorted(STATE_NAMES)
    assert all(n.startswith(("block_", "goal_")) for n in ENVIRONMENT_NAMES)
    features = env_to_policy_features(SPLIT)
    assert features[OBS_STATE].shape == (10,) and features[OBS_ENV_STATE].shape == (18,)
    assert SPLIT.feature_names[OBS_STATE] == ROBOT_NAMES and SPLIT.feature_names[OBS_ENV_STATE] == ENVIRONMENT_NAMES
    assert OBS_ENV_STATE not in env_to_policy_features(FetchPushEnvConfig())  # off by default: the paper's 28-d


def test_the_split_env_runs_the_same_episode_and_the_expert_acts_the_same():
    full_env, split_env = make_fetch_push_env(render_mode=None), make_fetch_push_env(render_mode=None, state_split=True)
    full_expert, split_expert = EXPERTS["fetch_push"](FetchPushEnvConfig()), EXPERTS["fetch_push"](SPLIT)
    full, _ = full_env.reset(seed=4)
    split, _ = split_env.reset(seed=4)
    for _ in range(50):
        joined = join_split_state(np.concatenate([split["agent_pos"], split["environment_state"]]))
        np.testing.assert_array_equal(joined, full["agent_pos"])
        action = split_expert(np.concatenate([split["agent_pos"], split["environment_state"]]))
        np.testing.assert_array_equal(action, full_expert(full["agent_pos"]))
        full, _, _, _, full_info = full_env.step(action)
        split, _, _, _, split_info = split_env.step(action)
    assert split_info["is_success"] == full_info["is_success"]


# ACT's normalisation map with the environment state (the README's flag)
ACT_MAPPING = '{"VISUAL": "MEAN_STD", "STATE": "MEAN_STD", "ENV": "MEAN_STD", "ACTION": "MEAN_STD"}'


@pytest.mark.slow
def test_collect_act_latentfb_and_the_expert_row_on_the_split(tmp_path):
    root = tmp_path / "split"
    collect(["--env.type=fetch_push", "--env.state_split=true", "--env.render_mode=null", "--n_episodes=3",
             "--seed=0", f"--root={root}", "--repo_id=local/split", "--progress=false"])  # fmt: skip
    ds = LeRobotDataset("local/split", root=root)
    assert ds.features[OBS_STATE]["names"] == ROBOT_NAMES and ds.features[OBS_ENV_STATE]["names"] == ENVIRONMENT_NAMES
    stats = json.loads((root / "meta" / "stats.json").read_text())
    assert len(stats[OBS_ENV_STATE]["std"]) == 18
    flags = {"act": ["--policy.type=act", "--policy.dim_model=32", "--policy.n_heads=2", "--policy.dim_feedforward=64",
                     "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1", "--policy.chunk_size=4",
                     "--policy.n_action_steps=4", "--policy.use_vae=false",
                     "--policy.pretrained_backbone_weights=null", f"--policy.normalization_mapping={ACT_MAPPING}"],
             "latentfb": ["--policy.type=latentfb", "--policy.n_skills=3"]}  # fmt: skip
    for name, policy in flags.items():
        lerobot_train_here(*policy, "--policy.device=cpu", "--policy.push_to_hub=false",
                           "--dataset.repo_id=local/split", f"--dataset.root={root}", "--steps=2", "--batch_size=8",
                           "--save_freq=2", "--num_workers=0", "--wandb.enable=false",
                           f"--output_dir={tmp_path / name}")  # fmt: skip
    paths = [tmp_path / name / "checkpoints" / "last" / "pretrained_model" for name in flags]
    result = evaluate_kinds(paths, SPLIT, ["gauss"], [0.0, 0.2], policy_names=list(flags), n_episodes=2,
                            batch_size=2, seed=7, include_expert=True, progress=False)  # fmt: skip
    sweep = result["kinds"]["gauss"]["policies"]
    for name in flags:  # both read, and are perturbed on, the robot state and the environment state
        assert sweep[name]["noise_keys"] == [OBS_ENV_STATE, OBS_STATE]
    assert sorted(sweep["expert"]["noise_keys"]) == [OBS_ENV_STATE, OBS_STATE]
    assert sweep["expert"]["success"][0] == 1.0  # the expert reads the split state as it reads the full one
    # the README's flag: ACT normalises the environment state (LeRobot 0.6.1's default map has no ENV entry)
    act = load_policy("act", paths[0], None, "cpu")
    mean = {k: torch.as_tensor(stats[k]["mean"], dtype=torch.float32)[None] for k in (OBS_STATE, OBS_ENV_STATE)}
    assert act.preprocessor(mean)[OBS_ENV_STATE].abs().max() < 1e-4

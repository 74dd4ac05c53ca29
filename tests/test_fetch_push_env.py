"""FetchPush env config and wrapper against real MuJoCo: registration, spaces, vector envs, success."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from lerobot.envs.configs import EnvConfig
from lerobot.envs.factory import make_env, make_env_config
from lerobot.envs.utils import env_to_policy_features
from torch import nn

from lerobot_latentfb.envs.experts import EXPERTS, FetchPushExpert
from lerobot_latentfb.envs.fetch_push import GOAL_DISTANCE, FetchPushEnvConfig, make_fetch_push_env, push_failure
from lerobot_latentfb.errors import LatentFBError


def test_config_is_registered_with_paper_features():
    assert EnvConfig.get_choice_class("fetch_push") is FetchPushEnvConfig
    cfg = make_env_config("fetch_push")
    assert cfg.fps == 25 and cfg.episode_length == 50
    features = env_to_policy_features(cfg)
    assert features["observation.state"].shape == (28,)
    assert features["action"].shape == (3,)
    assert env_to_policy_features(FetchPushEnvConfig(use_gripper=True))["action"].shape == (4,)


def test_unknown_task_raises():
    with pytest.raises(LatentFBError, match="env.task"):
        FetchPushEnvConfig(task="FetchReach-v4")
    with pytest.raises(LatentFBError, match="env.task"):
        make_fetch_push_env(task="FetchReach-v4")


def test_obs_action_and_success_only_at_the_end():
    env = make_fetch_push_env(seed=0, width=64, height=64)
    obs, info = env.reset(seed=3)
    assert obs["agent_pos"].shape == (28,) and obs["agent_pos"].dtype == np.float32
    assert env.action_space.shape == (3,)
    assert env.observation_space["agent_pos"].contains(obs["agent_pos"])
    np.testing.assert_allclose(obs["agent_pos"][25:], env.unwrapped.goal, atol=1e-6)
    expert, infos, done = FetchPushExpert(), [info], False
    while not done:
        obs, _, terminated, truncated, info = env.step(expert(obs["agent_pos"]))
        done = terminated or truncated
        infos.append(info)
    assert len(infos) == 51 and truncated
    assert any(i["block_on_target"] for i in infos[:-1]), "the expert should reach the target before the end"
    assert not any(i["is_success"] for i in infos[:-1])
    assert infos[-1]["is_success"] is True and infos[-1]["block_on_target"] is True
    assert env.render().shape == (64, 64, 3)  # lerobot-eval renders videos by default
    env.close()


def test_push_failure_reads_the_block_to_goal_distance_as_the_env_does():
    """Its block and goal dims are the env's, its threshold the env's on-target test, and it tells an episode whose
    block came to the goal and left from one whose block never got there."""
    env = make_fetch_push_env(seed=0)
    obs, info = env.reset(seed=3)
    rows, on_target, expert, done = [obs["agent_pos"]], [info["block_on_target"]], FetchPushExpert(), False
    while not done:
        obs, _, terminated, truncated, info = env.step(expert(obs["agent_pos"]))
        rows.append(obs["agent_pos"])
        on_target.append(info["block_on_target"])
        done = terminated or truncated
    env.close()
    states = np.stack(rows)
    for t in range(len(states)):  # the env's own on-target test, step by step
        assert (push_failure(states[: t + 1])["final_distance"] < GOAL_DISTANCE) == on_target[t], t
    assert push_failure(states)["left_goal"]  # the expert's block reached the goal
    away = states.copy()
    away[-5:, 3:6] = away[-5:, 25:28] + np.array([0.3, 0.0, 0.0])  # then pushed 30 cm past it
    assert push_failure(away) == {"left_goal": True, "final_distance": pytest.approx(0.3, abs=1e-6)}
    short = states.copy()
    short[:, 3:6] = short[:, 25:28] + np.array([0.0, 0.1, 0.0])  # always 10 cm off
    assert push_failure(short) == {"left_goal": False, "final_distance": pytest.approx(0.1, abs=1e-6)}


def test_full_gripper_action_option():
    env = make_fetch_push_env(seed=0, use_gripper=True, render_mode=None)
    assert env.action_space.shape == (4,)
    env.reset(seed=0)
    env.step(np.array([0.0, 0.0, 0.0, 1.0], dtype=np.float32))
    expert = EXPERTS["fetch_push"](FetchPushEnvConfig(use_gripper=True))
    assert expert(env.reset(seed=0)[0]["agent_pos"]).shape == (4,)


def test_expert_succeeds_on_most_seeds():
    env, expert = make_fetch_push_env(render_mode=None), FetchPushExpert()
    successes = []
    for seed in range(100, 110):
        obs, _ = env.reset(seed=seed)
        for _ in range(50):
            obs, _, _, _, info = env.step(expert(obs["agent_pos"]))
        successes.append(info["is_success"])
    assert sum(successes) >= 9, successes


@pytest.mark.parametrize("use_async", [False, True])
def test_create_envs_builds_and_steps_vector_envs(use_async):
    envs = make_env(FetchPushEnvConfig(), n_envs=2, use_async_envs=use_async)
    assert list(envs) == ["fetch_push"] and list(envs["fetch_push"]) == [0]
    vec = envs["fetch_push"][0]
    try:
        assert isinstance(vec, gym.vector.AsyncVectorEnv if use_async else gym.vector.SyncVectorEnv)
        assert vec.call("_max_episode_steps") == (50, 50)  # lerobot-eval reads the horizon this way
        assert vec.single_action_space.shape == (3,)
        obs, _ = vec.reset(seed=[0, 1])
        assert obs["agent_pos"].shape == (2, 28)
        expert = FetchPushExpert()
        for step in range(50):
            actions = np.stack([expert(o) for o in obs["agent_pos"]])
            obs, _, _, truncated, info = vec.step(actions)
            assert truncated.all() == (step == 49)
        assert info["final_info"]["is_success"].all()
    finally:
        vec.close()


class _ExpertPolicy(nn.Module):
    """The scripted expert behind the minimal interface lerobot-eval's rollout() uses."""

    def __init__(self):
        super().__init__()
        self.expert = FetchPushExpert()

    def reset(self):
        pass

    def select_action(self, batch):
        states = batch["observation.state"].numpy()
        return torch.from_numpy(np.stack([self.expert(s) for s in states]))


def test_lerobot_rollout_sees_success_only_at_the_last_step():
    from lerobot.scripts.lerobot_eval import rollout

    cfg = FetchPushEnvConfig()
    vec = make_env(cfg, n_envs=2)["fetch_push"][0]
    env_pre, env_post = cfg.get_env_processors()
    try:
        data = rollout(vec, _ExpertPolicy(), env_pre, env_post, lambda x: x, lambda x: x, seeds=[0, 1])
    finally:
        vec.close()
    assert data["success"].shape == (2, 50)
    assert data["success"][:, -1].all() and not data["success"][:, :-1].any()


def test_wrong_action_size_raises():
    env = make_fetch_push_env(seed=0, render_mode=None)
    with pytest.raises(LatentFBError, match="use_gripper"):
        env.step(np.zeros(4, dtype=np.float32))

"""The `writing` env (§IV-E): registration, pen integration, success only at the end, bad input, and a
real `lerobot-eval` subprocess on a tiny latentfb policy trained on synthetic letters."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.envs.factory import make_env, make_env_config
from lerobot.envs.utils import env_to_policy_features

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.datasets import letters
from lerobot_latentfb.envs import letter_plant
from lerobot_latentfb.envs.writing import DEFAULT_MARGIN, WritingEnv, WritingEnvConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.training import train_in_memory


def run_episode(env: WritingEnv, actions: np.ndarray) -> list[dict]:
    """Play `actions`, then zero displacements until the episode ends; the infos of every step."""
    env.reset(seed=0)
    infos, truncated, t = [], False, 0
    while not truncated:
        u = actions[t] if t < len(actions) else np.zeros(3)
        _, _, terminated, truncated, info = env.step(u)
        assert not terminated
        infos.append(info)
        t += 1
    return infos


def test_registered_with_state_token_and_action_features():
    assert EnvConfig.get_choice_class("writing") is WritingEnvConfig
    cfg = make_env_config("writing", letter="o")
    assert cfg.task == "o" and cfg.fps == letter_plant.FPS
    features = env_to_policy_features(cfg)
    assert features["observation.state"].shape == features["action"].shape == (3,)
    assert features["observation.environment_state"].shape == (20,)
    assert cfg.episode_length == len(letter_plant.template_episode("o")[0]) + DEFAULT_MARGIN


def test_starts_at_the_generator_start_and_integrates_displacements():
    env = WritingEnv("m")
    obs, info = env.reset(seed=3)
    np.testing.assert_array_equal(obs["agent_pos"], letter_plant.START.astype(np.float32))
    np.testing.assert_array_equal(obs["environment_state"], letter_plant.one_hot("m"))
    assert obs["agent_pos"].dtype == np.float32 and not info["is_success"]
    assert env.observation_space.contains(obs)
    obs, *_ = env.step(np.array([0.1, -0.2, 0.05]))
    obs, *_, info = env.step(np.array([0.1, 0.0, 0.0]))
    np.testing.assert_allclose(obs["agent_pos"], letter_plant.START + [0.2, -0.2, 0.05], atol=1e-6)
    assert info["final_displacement"] == pytest.approx((np.linalg.norm([0.1, -0.2, 0.05]) + 0.1) / 2)
    assert env.task == "m" and "m" in env.task_description
    assert env.render().shape == (128, 128, 3)


@pytest.mark.parametrize("letter", ["a", "g", "h", "m", "o", "z"])
def test_replayed_demos_succeed_only_at_the_final_step_and_stop(letter):
    env, rng = WritingEnv(letter), np.random.default_rng(0)
    for _ in range(10):
        _, actions = letters.letter_episode(letter, rng)
        infos = run_episode(env, actions)
        assert len(infos) == env._max_episode_steps >= len(actions)
        assert not any(i["is_success"] for i in infos[:-1]) and infos[-1]["is_success"]
        assert infos[-1]["final_displacement"] == 0.0  # the pen stopped after the letter


def test_a_pen_that_keeps_drawing_fails_and_its_displacement_shows():
    env = WritingEnv("a")
    _, actions = letter_plant.template_episode("a")
    infos = run_episode(env, np.concatenate([actions, np.tile([[0.05, 0.05, 0.0]], (200, 1))]))
    assert not infos[-1]["is_success"] and infos[-1]["distance_to_end"] > env.success_tolerance
    assert infos[-1]["final_displacement"] == pytest.approx(0.05 * np.sqrt(2))
    assert run_episode(env, actions)[-1]["distance_to_end"] == pytest.approx(0.0, abs=1e-9)  # the template


def test_vector_env_for_lerobot_eval():
    envs = make_env(WritingEnvConfig(letter="z"), n_envs=2)
    vec = envs["writing"][0]
    try:
        assert list(envs) == ["writing"] and vec.num_envs == 2
        assert vec.call("_max_episode_steps")[0] == WritingEnvConfig(letter="z").episode_length
        assert vec.call("task") == ("z", "z")
        obs, _ = vec.reset(seed=[0, 1])
        assert obs["agent_pos"].shape == (2, 3) and obs["environment_state"].shape == (2, 20)
    finally:
        vec.close()


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"letter": "f"}, "env.letter"),  # two strokes: not in the set
        ({"letter": "a", "task": "b"}, "env.task"),
        ({"margin_steps": -1}, "env.margin_steps"),
        ({"success_tolerance": 0.0}, "env.success_tolerance"),
    ],
)
def test_bad_config(kwargs, key):
    with pytest.raises(LatentFBError, match=key):
        WritingEnvConfig(**kwargs)


def test_bad_letter_and_action():
    with pytest.raises(LatentFBError, match="env.letter"):
        WritingEnv("x")
    env = WritingEnv("a")
    env.reset()
    for bad in (np.zeros(2), np.array([0.0, np.nan, 0.0])):
        with pytest.raises(LatentFBError, match="action"):
            env.step(bad)


@pytest.mark.slow
def test_lerobot_eval_on_a_tiny_letters_policy(tmp_path):
    """letters dataset → train_in_memory (a few steps) → `lerobot-eval --env.type=writing` subprocess."""
    letters.write_letters_dataset(tmp_path / "data", "local/letters", ["a", "o"], n_per_letter=2, progress=False)
    dataset = LeRobotDataset("local/letters", root=tmp_path / "data")
    config = LatentFBConfig(n_skills=3, latent_dim=4, hidden_dims=(16, 16), n_latent_samples=2, device="cpu")
    ckpt = train_in_memory(config, dataset, steps=5, batch_size=16, seed=0, output_dir=tmp_path / "run", progress=False)
    cmd = [
        str(Path(sys.executable).with_name("lerobot-eval")), f"--policy.path={ckpt}", "--policy.device=cpu",
        "--env.type=writing", "--env.letter=o", "--eval.n_episodes=2", "--eval.batch_size=2",
        "--eval.use_async_envs=false", f"--output_dir={tmp_path / 'eval'}",
    ]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2 and list(info["per_group"]) == ["writing"]
    assert 0.0 <= info["overall"]["pc_success"] <= 100.0

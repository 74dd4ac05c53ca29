"""Roll out a scripted expert in a LeRobot env and write the episodes as a LeRobotDataset.

The env is built through the env config's own `create_envs` (the path lerobot-eval uses), so the
recorded observations are exactly what a policy sees at evaluation time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
from lerobot.configs import FeatureType
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE
from tqdm import tqdm

from lerobot_latentfb.datasets.writer import write_frames
from lerobot_latentfb.envs.experts import EXPERTS, Expert
from lerobot_latentfb.errors import LatentFBError


@dataclass
class Episode:
    """One expert rollout: per-step observations (dataset key -> (T, ...)), actions (T, A), its task."""

    seed: int
    task: str
    observations: dict[str, np.ndarray]
    actions: np.ndarray
    success: bool


def make_expert(env_cfg: EnvConfig) -> Expert:
    """The scripted expert registered for this env type, or a LatentFBError naming the known ones."""
    if env_cfg.type not in EXPERTS:
        raise LatentFBError(
            "env.type",
            f"one with a scripted expert: {sorted(EXPERTS)}",
            repr(env_cfg.type),
            f"pass --env.type={next(iter(EXPERTS))} or register an expert in lerobot_latentfb.envs.experts",
        )
    return EXPERTS[env_cfg.type](env_cfg)


def make_single_env(env_cfg: EnvConfig) -> tuple[gym.vector.SyncVectorEnv, gym.Env]:
    """(vector env to close, its only sub-env) built by `env_cfg.create_envs(1)`."""
    envs = env_cfg.create_envs(n_envs=1, use_async_envs=False)
    vec = next(iter(next(iter(envs.values())).values()))
    return vec, vec.envs[0]


def obs_key_map(env_cfg: EnvConfig) -> dict[str, str]:
    """Raw env observation key -> dataset key, for the non-visual observation features."""
    return {
        raw: env_cfg.features_map[raw]
        for raw, ft in env_cfg.features.items()
        if ft.type not in (FeatureType.ACTION, FeatureType.VISUAL)
    }


def dataset_features(env_cfg: EnvConfig) -> dict[str, dict]:
    """LeRobotDataset feature spec (float32 vectors with per-dimension names) for state and action."""
    names = getattr(env_cfg, "feature_names", {})
    raw_keys = {**{v: k for k, v in obs_key_map(env_cfg).items()}, ACTION: ACTION}
    features = {}
    for key, raw in raw_keys.items():
        shape = tuple(env_cfg.features[raw].shape)
        default_names = [f"{key}_{i}" for i in range(shape[0])]
        features[key] = {"dtype": "float32", "shape": shape, "names": names.get(key, default_names)}
    return features


def task_description(env: gym.Env) -> str:
    """The language task stored with every frame: the env's `task_description`, else its `task`."""
    try:
        return str(env.get_wrapper_attr("task_description"))
    except AttributeError:
        return str(env.get_wrapper_attr("task"))


# Salt of the DART execution-noise streams, so they share no draws with the env's reset RNG
# (`default_rng(seed)`) or the evaluation noise.
DART_SALT = 0x44415254


def execution_noise_rng(seed: int) -> np.random.Generator:
    """The execution-noise generator of the episode started from `seed`."""
    return np.random.default_rng(np.random.SeedSequence([DART_SALT, seed]))


def rollout(env: gym.Env, expert: Expert, seed: int, key_map: dict[str, str], execution_noise: float = 0.0) -> Episode:
    """Run one episode from `env.reset(seed=seed)`; success is the final step's `info['is_success']`.

    DART (Laskey et al. 2017): with `execution_noise` > 0 the env executes the expert's action plus
    N(0, execution_noise²) per dimension (env action units), while the CLEAN expert action is recorded, so
    the demos visit off-nominal states with correct labels.
    """
    state_key = next(raw for raw, key in key_map.items() if key == OBS_STATE)
    noise = execution_noise_rng(seed)
    obs, info = env.reset(seed=seed)
    observations: dict[str, list[np.ndarray]] = {key: [] for key in key_map.values()}
    actions = []
    done = False
    while not done:
        for raw, key in key_map.items():
            observations[key].append(np.asarray(obs[raw], dtype=np.float32))
        action = np.asarray(expert(obs[state_key]), dtype=np.float32)
        actions.append(action)
        executed = action + execution_noise * noise.standard_normal(action.shape) if execution_noise else action
        obs, _, terminated, truncated, info = env.step(executed.astype(np.float32))
        done = terminated or truncated
    return Episode(
        seed=seed,
        task=task_description(env),
        observations={key: np.stack(values) for key, values in observations.items()},
        actions=np.stack(actions),
        success=bool(info.get("is_success", False)),
    )


def collect_episodes(
    env_cfg: EnvConfig, n_episodes: int, seed: int, progress: bool = True, execution_noise: float = 0.0
) -> list[Episode]:
    """Episode i starts from seed `seed + i`; `execution_noise` > 0 collects DART demos (see `rollout`)."""
    if n_episodes < 1:
        raise LatentFBError("n_episodes", "an integer >= 1", str(n_episodes), "pass --n_episodes=200")
    if not (isinstance(execution_noise, int | float) and np.isfinite(execution_noise) and execution_noise >= 0):
        raise LatentFBError(
            "execution_noise",
            "a finite std ≥ 0 in env action units",
            repr(execution_noise),
            "pass --execution_noise=0.3 (DART) or 0 (clean demos)",
        )
    expert = make_expert(env_cfg)
    vec, env = make_single_env(env_cfg)
    key_map = obs_key_map(env_cfg)
    try:
        seeds = tqdm(range(seed, seed + n_episodes), desc="expert rollouts", disable=not progress)
        return [rollout(env, expert, s, key_map, execution_noise) for s in seeds]
    finally:
        vec.close()


def write_dataset(
    episodes: list[Episode], env_cfg: EnvConfig, repo_id: str, root: Path, progress: bool = True
) -> LeRobotDataset:
    """Write `episodes` (non-empty) into a new LeRobotDataset at `root` (which must not exist)."""
    frames = (({**e.observations, ACTION: e.actions}, e.task) for e in episodes)
    return write_frames(root, repo_id, env_cfg.fps, dataset_features(env_cfg), frames, progress)

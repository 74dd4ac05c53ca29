"""Robustness sweep: success of LeRobot policies vs observation-noise scale, on matched episode seeds.

Every (policy, scale) arm runs THE SAME episode seeds (`seed`, `seed + 1`, ...), so σ = 0 is the matched
unperturbed control arm and the noise draws of an episode are the same standard normals at every scale
(only multiplied by σ). Rollouts use lerobot-eval's own `rollout`, the policy's saved processors and the
env's processors, so an arm at σ = 0 is an ordinary lerobot-eval run.
"""

import os
import platform
import shlex
import sys
import time
from collections.abc import Sequence
from contextlib import nullcontext
from importlib.metadata import version
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from lerobot.configs import PreTrainedConfig
from lerobot.envs import close_envs, make_env, make_env_pre_post_processors
from lerobot.envs.configs import EnvConfig
from lerobot.scripts.lerobot_eval import rollout
from lerobot.utils.constants import ACTION
from lerobot.utils.random_utils import set_seed
from tqdm import tqdm

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.loading import (
    LoadedPolicy,
    check_features,
    load_policy,
    resolve_checkpoint,
    state_keys,
)
from lerobot_latentfb.evaluation.noise import (
    ActionNoiseStep,
    ObservationNoiseStep,
    load_normalizer_stats,
    noise_stds,
    validate_scale,
    with_noise,
)
from lerobot_latentfb.evaluation.stats import robustness_auc, wilson_interval


def episode_successes(success: torch.Tensor, done: torch.Tensor) -> list[bool]:
    """Per episode: `is_success` at any step up to and including the first done.

    `success` and `done` are rollout()'s (batch, steps) tensors, `done` cumulative. (lerobot-eval's mask
    also keeps the step after the first done, which belongs to the auto-reset next episode; it makes no
    difference for fixed-horizon envs.)
    """
    first_done = done.int().argmax(dim=1, keepdim=True)
    up_to_done = torch.arange(done.shape[1]) <= first_done
    return (success.bool() & up_to_done).any(dim=1).tolist()


def seed_batches(episode_seeds: Sequence[int], batch_size: int) -> list[tuple[list[int], int]]:
    """(seeds, n_real) per vector-env batch; the last batch is padded with the following seeds (discarded)."""
    batches = []
    for start in range(0, len(episode_seeds), batch_size):
        real = list(episode_seeds[start : start + batch_size])
        pad = [episode_seeds[-1] + 1 + i for i in range(batch_size - len(real))]
        batches.append((real + pad, len(real)))
    return batches


def machine_info() -> dict[str, Any]:
    """Where the numbers came from: host, CPU/GPU, versions."""
    return {
        "host": platform.node(),
        "platform": platform.platform(),
        "cpu": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "gpu": torch.cuda.get_device_name() if torch.cuda.is_available() else None,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "lerobot": version("lerobot"),
    }


def _default_name(path: str | Path) -> str:
    """The run folder of a checkpoint path: `out/x/checkpoints/000100/pretrained_model` -> `x`."""
    skip = {"pretrained_model", "checkpoints", "last"}
    return [p for p in Path(path).resolve().parts if p not in skip and not p.isdigit()][-1]


def _check_inputs(names: Sequence[str], paths: Sequence, scales: Sequence, n_episodes: int, batch_size: int):
    if not paths or len(names) != len(paths) or len(set(names)) != len(names):
        raise LatentFBError(
            "policy_names",
            f"{len(paths)} unique names, one per policy path (≥ 1)",
            repr(list(names)),
            "pass --policy_names='[a,b]' matching --policy_paths='[...]'",
        )
    values = [validate_scale(s, f"noise_scales[{i}]") for i, s in enumerate(scales)]
    if not values or any(b <= a for a, b in zip(values, values[1:], strict=False)):
        raise LatentFBError(
            "noise_scales",
            "a non-empty, strictly increasing list",
            repr(list(scales)),
            "pass --noise_scales='[0,0.05,0.1,0.15,0.2,0.25,0.3]'",
        )
    for key, value in (("n_episodes", n_episodes), ("batch_size", batch_size)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise LatentFBError(key, "an integer ≥ 1", repr(value), f"pass --{key}=10")
    return values


def _noise_keys(name: str, cfg: PreTrainedConfig, requested: Sequence[str] | None) -> list[str]:
    available = state_keys(cfg)
    keys = list(requested) if requested else available
    if not keys or not set(keys) <= set(available):
        raise LatentFBError(
            f"noise_keys of policy {name!r}",
            f"non-image policy inputs among {available}",
            repr(keys),
            "omit --noise_keys to perturb every state/env-state input",
        )
    return keys


def _prepare(
    name: str, path: str | Path, env_cfg: EnvConfig, noise_keys: Sequence[str] | None, plant: float
) -> tuple[str, Path, dict, dict]:
    """Check one checkpoint against the env and read its noise stds, without loading its weights."""
    ckpt = resolve_checkpoint(path)
    cfg = PreTrainedConfig.from_pretrained(ckpt)
    check_features(name, cfg, env_cfg)
    stats = load_normalizer_stats(ckpt)
    obs_stds = noise_stds(stats, _noise_keys(name, cfg, noise_keys), str(ckpt))
    action_stds = noise_stds(stats, [ACTION], str(ckpt)) if plant > 0 else {}
    return name, ckpt, obs_stds, action_stds


def _autocast(cfg: PreTrainedConfig):
    """Mixed precision exactly when lerobot-eval would use it (`use_amp`)."""
    return torch.autocast(device_type=torch.device(cfg.device).type) if cfg.use_amp else nullcontext()


def _run_arm(
    loaded: LoadedPolicy,
    vec_envs: list[gym.vector.VectorEnv],
    env_processors: tuple,
    obs_noise: ObservationNoiseStep,
    action_noise: ActionNoiseStep,
    batches: list[tuple[list[int], int]],
    seed: int,
    bar: tqdm,
) -> list[bool]:
    """Successes of one (policy, scale) arm over all tasks and episode seeds."""
    env_pre, env_post = with_noise(*env_processors, obs_noise, action_noise)
    set_seed(seed)  # policy-internal sampling is matched across arms too
    successes: list[bool] = []
    for env in vec_envs:
        for seeds, n_real in batches:
            obs_noise.reseed(seeds)  # reseeded with the very seeds rollout() resets the sub-envs with
            action_noise.reseed(seeds)
            data = rollout(
                env=env,
                policy=loaded.policy,
                env_preprocessor=env_pre,
                env_postprocessor=env_post,
                preprocessor=loaded.preprocessor,
                postprocessor=loaded.postprocessor,
                seeds=seeds,
            )
            batch = episode_successes(data["success"], data["done"])[:n_real]
            successes += batch
            bar.update(n_real)
    return successes


def evaluate_robustness(
    policy_paths: Sequence[str | Path],
    env_cfg: EnvConfig,
    noise_scales: Sequence[float],
    *,
    policy_names: Sequence[str] | None = None,
    n_episodes: int = 50,
    seed: int = 1000,
    plant_noise_scale: float = 0.0,
    noise_keys: Sequence[str] | None = None,
    batch_size: int = 10,
    use_async_envs: bool = False,
    device: str | None = None,
    command: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Evaluate each policy at each observation-noise scale on the same `n_episodes` episode seeds.

    Args:
        policy_paths: `pretrained_model` folders (or lerobot-train output dirs) of any LeRobot policies.
        env_cfg: the LeRobot env config (any type); every task of it is evaluated and pooled.
        noise_scales: strictly increasing σ ≥ 0; the noise std is σ × the training-data std per dimension.
        policy_names: labels for the report (default: the checkpoint folder names).
        plant_noise_scale: σ of Gaussian noise on the executed action (× action std), at every scale.
        noise_keys: observation keys to perturb (default: every state / env-state input of the policy).
        batch_size: episodes run side by side in one vector env.
        device: overrides the checkpoint's `device` (e.g. "cpu").
        command: recorded in the result (default: this process's command line).

    Returns:
        A JSON-able dict: `noise_scales`, `episode_seeds`, `command`, `machine`, env info, and under
        `policies[name]`: `success`, `ci_low`, `ci_high` (Wilson 95%) per scale as fractions, `auc` (fraction;
        None with a single scale), `n_episodes` (per scale, all tasks), `episode_success` per scale, `path`.
    """
    names = list(policy_names) if policy_names else [_default_name(p) for p in policy_paths]
    scales = _check_inputs(names, policy_paths, noise_scales, n_episodes, batch_size)
    plant = validate_scale(plant_noise_scale, "plant_noise_scale")
    # Fail fast on every checkpoint (features, stats) before the first rollout.
    prepared = [
        _prepare(name, path, env_cfg, noise_keys, plant)
        for name, path in zip(names, policy_paths, strict=True)
    ]

    episode_seeds = [seed + i for i in range(n_episodes)]
    batches = seed_batches(episode_seeds, min(batch_size, n_episodes))
    envs = make_env(env_cfg, n_envs=min(batch_size, n_episodes), use_async_envs=use_async_envs)
    tasks = [(suite, task_id) for suite, group in envs.items() for task_id in group]
    vec_envs = [envs[suite][task_id] for suite, task_id in tasks]
    result: dict[str, Any] = {
        "env": env_cfg.type,
        "env_task": env_cfg.task,
        "tasks": [f"{suite}/{task_id}" for suite, task_id in tasks],
        "noise_scales": scales,
        "plant_noise_scale": plant,
        "episode_seeds": episode_seeds,
        "n_episodes_per_task": n_episodes,
        "batch_size": min(batch_size, n_episodes),
        "command": command if command is not None else shlex.join(sys.argv),
        "machine": machine_info(),
        "policies": {},
    }
    total = len(prepared) * len(scales) * len(tasks) * n_episodes
    try:
        with tqdm(total=total, desc="episodes", unit="ep", disable=not progress) as bar:
            for name, ckpt, obs_stds, action_stds in prepared:
                loaded = load_policy(name, ckpt, env_cfg, device)
                env_processors = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=loaded.config)
                start, per_scale = time.perf_counter(), []
                with torch.no_grad(), _autocast(loaded.config):
                    for scale in scales:
                        bar.set_description(f"{name} σ={scale:g}")
                        obs_noise, action_noise = (
                            ObservationNoiseStep(obs_stds, scale),
                            ActionNoiseStep(action_stds, plant),
                        )
                        arm = _run_arm(
                            loaded, vec_envs, env_processors, obs_noise, action_noise, batches, seed, bar
                        )
                        per_scale.append(arm)
                result["policies"][name] = _summary(loaded, scales, per_scale, time.perf_counter() - start)
                result["policies"][name]["noise_keys"] = sorted(obs_stds)
    finally:
        close_envs(envs)
    return result


def _summary(loaded: LoadedPolicy, scales: list[float], per_scale: list[list[bool]], seconds: float) -> dict:
    n = len(per_scale[0])
    counts = [sum(s) for s in per_scale]
    intervals = [wilson_interval(k, n) for k in counts]
    success = [k / n for k in counts]
    return {
        "path": str(loaded.path),
        "type": loaded.config.type,
        "device": str(loaded.config.device),
        "n_episodes": n,
        "success": success,
        "ci_low": [lo for lo, _ in intervals],
        "ci_high": [hi for _, hi in intervals],
        "auc": robustness_auc(scales, success) if len(scales) > 1 else None,
        "episode_success": [[int(x) for x in s] for s in per_scale],
        "eval_s": seconds,
        "s_per_episode": seconds / (n * len(scales)),
    }

"""Fig. 6 (§IV-F): Fréchet distance per time step between the latent states of policy rollouts and of the
training demonstrations, under increasing observation noise and, separately, plant noise.

"An unstable controller would likely result in latent states that diverge from the training set, while a
stable controller would keep generating states bounded close to those seen at training time." Per time
step t, Gaussians are fitted to {z_t} of the rollout episodes and of the demo episodes and compared with
the squared Fréchet distance (`stability.frechet_per_step`).

Each policy's latent space is its own (every encoder is trained separately, so coordinates of two policies
are unrelated): each policy's rollouts are compared with ITS OWN encoding of the demos, and the curves of
two policies compare distances, never latent states.

Rollouts are lerobot-eval's `rollout` with the noise steps and matched seeds of `robustness.py`: every
policy and scale runs the same episode seeds, and the noise of an episode is the same standard normals at
every scale. z_t is `policy.last_latent` after each select_action (rollout's predicted_latents_callback).
"""

import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from lerobot.envs import close_envs, make_env, make_env_pre_post_processors
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION
from lerobot.utils.random_utils import set_seed
from tqdm import tqdm

from lerobot_latentfb.envs.pen import FINAL_WINDOW
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.latents import EpisodeLatents, encode_episodes, load_dataset
from lerobot_latentfb.evaluation.loading import LoadedPolicy, check_skill_head, config_of, load_policy
from lerobot_latentfb.evaluation.noise import (
    ActionNoiseStep,
    ObservationNoiseStep,
    load_normalizer_stats,
    validate_scale,
)
from lerobot_latentfb.evaluation.robustness import prepare_checkpoint
from lerobot_latentfb.evaluation.rollouts import check_inputs, default_name, episode_successes, play, seed_batches
from lerobot_latentfb.evaluation.skill_stats import skills_used
from lerobot_latentfb.evaluation.stability import frechet_per_step
from lerobot_latentfb.provenance import machine_info

SWEEPS = ("observation", "plant")


@dataclass
class LatentRecorder:
    """rollout()'s predicted_latents_callback: z_t and the executed skill c_t after every select_action."""

    latents: list[np.ndarray] = field(default_factory=list)  # per step (B, S)
    skills: list[np.ndarray] = field(default_factory=list)  # per step (B,)

    def __call__(self, policy: torch.nn.Module) -> None:
        self.latents.append(policy.last_latent.float().cpu().numpy())
        self.skills.append(policy.last_skill.cpu().numpy())


@dataclass
class ArmRollouts:
    """The episodes of one (policy, observation σ, plant σ) arm, each cut at its first done."""

    latents: list[np.ndarray] = field(default_factory=list)  # (T_i, S)
    skills: list[np.ndarray] = field(default_factory=list)  # (T_i,) executed skill (argmax p(δ|z) by default)
    states: list[np.ndarray] = field(default_factory=list)  # (T_i, D) raw observation vector the env returned
    actions: list[np.ndarray] = field(default_factory=list)  # (T_i, A) executed (raw) actions
    success: list[bool] = field(default_factory=list)
    final_displacement: list[float] = field(default_factory=list)  # mean ‖action‖ over the last 10 steps


def check_scales(scales: Sequence[float], key: str) -> list[float]:
    """A non-empty, strictly increasing list of σ ≥ 0, else a LatentFBError for `key`."""
    values = [validate_scale(s, f"{key}[{i}]") for i, s in enumerate(scales)]
    if not values or any(b <= a for a, b in zip(values, values[1:], strict=False)):
        raise LatentFBError(key, "a non-empty, strictly increasing list", repr(list(scales)), f"pass --{key}='[0,0.1]'")
    return values


def select_demos(
    episodes: list[EpisodeLatents], demo_task: str | None, env_task: str | None
) -> tuple[list, str | None]:
    """The demos to compare with: task `demo_task`; by default the env's task if the dataset has it (a writing
    env's letter), else every episode (FetchPush's env task id is not a dataset task)."""
    if demo_task is None and any(e.task == env_task for e in episodes):
        demo_task = env_task
    chosen = [e for e in episodes if demo_task is None or e.task == demo_task]
    if len(chosen) < 2:
        raise LatentFBError(
            "demo_task",
            "a task with at least 2 demo episodes (one Gaussian per time step)",
            f"{len(chosen)} episodes of {demo_task!r}; tasks {sorted({e.task for e in episodes})}",
            "pass --demo_task=<a dataset task> or a larger dataset",
        )
    return chosen, demo_task


def hold_end(episodes: Sequence[np.ndarray], length: int) -> list[np.ndarray]:
    """Each (T_i, S) episode extended to `length` steps by repeating its last row. For demos that end at
    rest (the letters' final hold) this is exact: z = μ(o) depends only on the observation, which no longer
    changes, so it is what the encoder gives for the demo held still until the rollout ends."""
    return [np.concatenate([e, np.repeat(e[-1:], max(0, length - len(e)), axis=0)]) for e in episodes]


def run_arm(
    loaded: LoadedPolicy,
    vec_env: gym.vector.VectorEnv,
    env_processors: tuple,
    obs_noise: ObservationNoiseStep,
    action_noise: ActionNoiseStep,
    batches: list[tuple[list[int], int]],
    seed: int,
) -> ArmRollouts:
    """All episode seeds of one arm on the shared harness (`rollouts.play`), recording latents, skills, actions."""
    set_seed(seed)  # policy-internal sampling is matched across arms too
    arm = ArmRollouts()
    processors = (loaded.preprocessor, loaded.postprocessor)
    for data, n_real, recorder in play(loaded.policy, processors, loaded.config, vec_env, env_processors, obs_noise,
                                       action_noise, batches, recorder=LatentRecorder):  # fmt: skip
        z, skills = np.stack(recorder.latents, axis=1), np.stack(recorder.skills, axis=1)  # (B, T, ...)
        lengths = (data["done"].int().argmax(dim=1) + 1).tolist()  # steps up to and including the first done
        actions = data[ACTION].numpy()  # what the env executed (after plant noise)
        successes = episode_successes(data["success"], data["done"])
        states = torch.cat([data["observation"][k] for k in loaded.config.state_keys], dim=-1).numpy()
        for i in range(n_real):  # the padding episodes of the last batch are dropped
            length = lengths[i]
            arm.latents.append(z[i, :length])
            arm.skills.append(skills[i, :length])
            arm.states.append(states[i, :length])
            arm.actions.append(actions[i, :length])
            arm.success.append(successes[i])
            last = actions[i, max(0, length - FINAL_WINDOW) : length]
            arm.final_displacement.append(float(np.linalg.norm(last, axis=1).mean()))
    return arm


def latent_variance(episodes: Sequence[np.ndarray]) -> float:
    """tr Σ of all latents pooled over episodes and steps: the scale of a policy's own latent space."""
    return float(np.trace(np.atleast_2d(np.cov(np.concatenate(episodes), rowvar=False))))


def sweep_summary(scales: list[float], arms: list[ArmRollouts], demo_z: list[np.ndarray]) -> dict[str, list]:
    """Per scale: the Fréchet curve and its mean / final value, the mean relative to the demo latents' total
    variance (d² scales with the square of a latent space's units, which differ per policy), success,
    final displacement and skills used."""
    curves = [frechet_per_step(arm.latents, demo_z) for arm in arms]
    variance = latent_variance(demo_z)
    return {
        "scales": scales,
        "frechet": [c.tolist() for c in curves],
        "frechet_mean": [float(c.mean()) for c in curves],
        "frechet_mean_relative": [float(c.mean() / variance) for c in curves],
        "frechet_final": [float(c[-1]) for c in curves],
        "success": [float(np.mean(arm.success)) for arm in arms],
        "final_displacement": [float(np.mean(arm.final_displacement)) for arm in arms],
        "skills_used": [float(np.mean([skills_used(s) for s in arm.skills])) for arm in arms],
    }


def run_sweeps(
    loaded: LoadedPolicy,
    env_cfg: EnvConfig,
    vec_env: gym.vector.VectorEnv,
    stds: tuple[dict, dict],
    scales: dict[str, list[float]],
    batches: list[tuple[list[int], int]],
    seed: int,
    bar: tqdm,
) -> dict[str, list[ArmRollouts]]:
    """The arms of both sweeps for one policy: observation σ with plant σ = 0, and plant σ with observation
    σ = 0. An arm in both (σ = 0 twice) runs once."""
    env_processors = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=loaded.config)
    cache: dict[tuple[float, float], ArmRollouts] = {}
    sweeps: dict[str, list[ArmRollouts]] = {}
    for sweep, values in scales.items():
        sweeps[sweep] = []
        for scale in values:
            key = (scale, 0.0) if sweep == "observation" else (0.0, scale)
            if key not in cache:
                bar.set_description(f"{sweep} σ={scale:g}")
                noise = ObservationNoiseStep(stds[0], key[0]), ActionNoiseStep(stds[1], key[1])
                cache[key] = run_arm(loaded, vec_env, env_processors, *noise, batches, seed)
                bar.update()
            sweeps[sweep].append(cache[key])
    return sweeps


def evaluate_latent_frechet(
    policy_paths: Sequence[str | Path],
    env_cfg: EnvConfig,
    dataset_repo_id: str,
    dataset_root: str | Path | None,
    noise_scales: Sequence[float],
    plant_noise_scales: Sequence[float],
    *,
    policy_names: Sequence[str] | None = None,
    n_episodes: int = 10,
    seed: int = 1000,
    noise_keys: Sequence[str] | None = None,
    demo_task: str | None = None,
    hold_demo_end: bool = False,
    batch_size: int = 10,
    use_async_envs: bool = False,
    device: str | None = None,
    command: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Latent Fréchet curves of each policy vs its own encoding of the demos, per noise scale.

    Args:
        policy_paths: latentfb skill-head checkpoints (`pretrained_model` folders or train output dirs).
        env_cfg: any LeRobot env config with a single task (e.g. fetch_push, writing).
        dataset_repo_id, dataset_root: the LeRobotDataset the policies were trained on (the demos).
        noise_scales: observation-noise σ (× training std of `noise_keys`), with no plant noise.
        plant_noise_scales: plant-noise σ (× action std, on the executed action), with no observation noise.
        demo_task: dataset task to compare with (default: the env's task if the dataset has it, else all).
        hold_demo_end: extend demos that end at rest to the rollout length (`hold_end`); otherwise a curve
            stops where fewer than 2 demos are still running.
        Others as `robustness.evaluate_robustness`.

    Returns:
        A JSON-able dict with the run's provenance and, under `policies[name][sweep]` for sweep in
        ("observation", "plant"): `scales`, `frechet` (one curve per scale), `frechet_mean`,
        `frechet_mean_relative` (÷ `demo_latent_variance`), `frechet_final`, `success`,
        `final_displacement`, `skills_used` (per scale, means over episodes)."""
    names = list(policy_names) if policy_names else [default_name(p) for p in policy_paths]
    obs_scales = check_inputs(names, policy_paths, noise_scales, n_episodes, batch_size)
    plant_scales = check_scales(plant_noise_scales, "plant_noise_scales")
    if n_episodes < 2:
        raise LatentFBError("n_episodes", "an integer ≥ 2 (a covariance per time step)", repr(n_episodes), "pass 10")
    # Fail fast on every checkpoint (features, stats, head) and the dataset before the first rollout.
    prepared = [
        prepare_checkpoint(name, path, env_cfg, noise_keys, max(plant_scales) > 0)
        for name, path in zip(names, policy_paths, strict=True)
    ]
    for name, ckpt, *_ in prepared:
        check_skill_head(config_of(ckpt), f"policy {name!r}")  # z_t per step: skill heads
    dataset = load_dataset(dataset_repo_id, dataset_root, None)

    episode_seeds = [seed + i for i in range(n_episodes)]
    n_envs = min(batch_size, n_episodes)
    batches = seed_batches(episode_seeds, n_envs)
    envs = make_env(env_cfg, n_envs=n_envs, use_async_envs=use_async_envs)
    tasks = [(suite, task_id) for suite, group in envs.items() for task_id in group]
    result: dict[str, Any] = {
        "env": env_cfg.type,
        "env_task": env_cfg.task,
        "episode_seeds": episode_seeds,
        "n_episodes": n_episodes,
        "batch_size": n_envs,
        "noise_scales": obs_scales,
        "plant_noise_scales": plant_scales,
        "dataset": {"repo_id": dataset_repo_id, "root": str(dataset_root), "hold_demo_end": hold_demo_end},
        "command": command if command is not None else shlex.join(sys.argv),
        "machine": machine_info(),
        "policies": {},
    }
    try:
        if len(tasks) != 1:
            raise LatentFBError("env", "an env with one task (one demo set per run)", f"tasks {tasks}", "pick one task")
        vec_env = envs[tasks[0][0]][tasks[0][1]]
        scales = dict(zip(SWEEPS, (obs_scales, plant_scales), strict=True))
        n_arms = len({(s, 0.0) for s in obs_scales} | {(0.0, s) for s in plant_scales})
        with tqdm(total=len(prepared) * n_arms, desc="arms", disable=not progress) as bar:
            for name, ckpt, obs_stds, action_stds in prepared:
                start = time.perf_counter()
                loaded = load_policy(name, ckpt, env_cfg, device)
                demos = encode_episodes(loaded, dataset, progress=False)
                demos, result["dataset"]["demo_task"] = select_demos(demos, demo_task, env_cfg.task)
                sweeps = run_sweeps(loaded, env_cfg, vec_env, (obs_stds, action_stds), scales, batches, seed, bar)
                demo_z = [e.z for e in demos]
                if hold_demo_end:
                    demo_z = hold_end(demo_z, max(len(z) for arms in sweeps.values() for a in arms for z in a.latents))
                result["policies"][name] = {
                    "path": str(loaded.path),
                    "head": loaded.config.head,
                    "latent_dim": loaded.config.latent_dim,
                    "noise_keys": sorted(obs_stds),
                    "n_demo_episodes": len(demos),
                    "demo_skills_used": float(np.mean([skills_used(e.skills) for e in demos])),
                    "demo_latent_variance": latent_variance(demo_z),
                    **{sweep: sweep_summary(scales[sweep], arms, demo_z) for sweep, arms in sweeps.items()},
                    "eval_s": time.perf_counter() - start,
                }
    finally:
        close_envs(envs)
    return result


def rollout_episodes(
    path: str | Path, env_cfg: EnvConfig, n_episodes: int, seed: int, batch_size: int = 10, device: str | None = None
) -> tuple[LoadedPolicy, list[EpisodeLatents]]:
    """Noise-free rollouts of a skill policy in any single-task LeRobot env, as EpisodeLatents (skills =
    the executed argmax of p(δ|z), z = `last_latent`; actions in the policy's normalised units)."""
    name = default_name(path)
    check_inputs([name], [path], [0.0], n_episodes, batch_size)
    _, ckpt, _, _ = prepare_checkpoint(name, path, env_cfg, None, False)
    check_skill_head(config_of(ckpt), f"policy {name!r}")  # z_t per step: skill heads
    stats = load_normalizer_stats(ckpt)[ACTION]
    n_envs = min(batch_size, n_episodes)
    envs = make_env(env_cfg, n_envs=n_envs, use_async_envs=False)
    try:
        (suite, group), *others = envs.items()
        if others or len(group) != 1:
            raise LatentFBError("env", "an env with one task", f"suites {list(envs)}", "pick one task")
        loaded = load_policy(name, ckpt, env_cfg, device)
        processors = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=loaded.config)
        noise = ObservationNoiseStep({}, 0.0), ActionNoiseStep({}, 0.0)
        batches = seed_batches([seed + i for i in range(n_episodes)], n_envs)
        arm = run_arm(loaded, next(iter(group.values())), processors, *noise, batches, seed)
    finally:
        close_envs(envs)
    task = env_cfg.task or env_cfg.type
    episodes = [
        EpisodeLatents(i, task, states, (actions - stats["mean"]) / stats["std"], z, skills.astype(np.int64))
        for i, (states, actions, z, skills) in enumerate(
            zip(arm.states, arm.actions, arm.latents, arm.skills, strict=True)
        )
    ]
    return loaded, episodes

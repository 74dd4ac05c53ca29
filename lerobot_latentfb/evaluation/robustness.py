"""Robustness sweep: success of LeRobot policies vs the severity of a perturbation, on matched episode seeds.

A sweep perturbs by one kind (`noise.NOISE_KINDS`: Gaussian or constant sensor noise, stale, late or dropped
observations, late actions), at each severity of its grid (by default the kind's `noise.SEVERITY_GRIDS`).
Every (policy, kind, severity) arm runs THE SAME episode seeds (`seed`, `seed + 1`, ...), so severity 0 is the
matched unperturbed control arm of every kind, and the draws of an episode are the same at every severity
(Gaussian noise: the same standard normals, only multiplied by σ). Rollouts use lerobot-eval's own `rollout`, the
policy's saved processors and the env's processors, and each arm is seeded and built in eval_main's order
(`set_seed`, envs, policy, processors), so an arm at severity 0 is exactly `lerobot-eval --seed=<seed>`,
stochastic policies included.

One noise definition for every row: the std is σ × the per-dimension std of ONE reference (by default the
first policy's normaliser stats), so policies trained on different data get the same absolute noise. An
optional "expert" row runs the env's scripted expert through the same rollout loop, seeds and noise.
"""

import shlex
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.configs import FeatureType, PolicyFeature, PreTrainedConfig
from lerobot.envs import close_envs, make_env, make_env_pre_post_processors
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import env_to_policy_features
from lerobot.processor import PolicyProcessorPipeline, make_policy_processor_pipelines
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from lerobot.utils.random_utils import set_seed
from tqdm import tqdm

from lerobot_latentfb.envs.experts import EXPERTS, Expert
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.loading import (
    check_features,
    check_normalizer_stats,
    config_of,
    load_policy,
    resolve_checkpoint,
    state_keys,
)
from lerobot_latentfb.evaluation.noise import (
    CAMERA_KINDS,
    DISTURBANCE_KINDS,
    DISTURBANCE_SEEDING,
    NOISE_SALT,
    OBSERVATION_KINDS,
    SEEDING,
    SEVERITIES,
    SEVERITY_GRIDS,
    ReferenceStats,
    check_noise_kinds,
    load_normalizer_stats,
    load_reference_stats,
    noise_means,
    noise_stds,
    noise_steps,
    severity_grid,
    unperturbed_dims,
    validate_scale,
)
from lerobot_latentfb.evaluation.rollouts import (
    check_inputs,
    default_name,
    episode_successes,
    play,
    seed_batches,
)  # fmt: skip
from lerobot_latentfb.evaluation.stats import robustness_auc, wilson_interval
from lerobot_latentfb.provenance import machine_info

EXPERT_NAME = "expert"  # the row of the scripted expert (`include_expert`)
PAPER_SCALES = SEVERITY_GRIDS["gauss"]  # the paper's FetchPush σ sweep (AUC over 0–0.3), gauss's default grid
ARM_SEEDING = "per (row, σ) arm: set_seed(seed), make_env, make_policy, processors, rollouts (eval_main's order)"


def _check_seed(seed: object) -> int:
    """Episode seeds seed, seed + 1, ... seed the env and (through SeedSequence) the noise: ints ≥ 0."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise LatentFBError("seed", "an integer ≥ 0", repr(seed), "pass --seed=1000")
    return seed


def env_token_keys(env_cfg: EnvConfig) -> tuple[str, ...]:
    """The observation keys an env config declares as task tokens (one-hot ids, not measurements) with a
    `token_keys` attribute; none by default. They are left un-noised unless named in `noise_keys`."""
    return tuple(getattr(env_cfg, "token_keys", ()))


def camera_keys(cfg: PreTrainedConfig) -> list[str]:
    """The policy's camera inputs, sorted."""
    return sorted(k for k, ft in cfg.input_features.items() if ft.type is FeatureType.VISUAL)


def _noise_keys(
    name: str, cfg: PreTrainedConfig, requested: Sequence[str] | None, token_keys: Sequence[str] = ()
) -> list[str]:
    available = state_keys(cfg)
    cameras = camera_keys(cfg)
    keys = list(requested) if requested else [k for k in available if k not in token_keys]
    if not keys or not set(keys) <= set(available + cameras):
        raise LatentFBError(
            f"noise_keys of policy {name!r}",
            f"policy inputs among {available} (task tokens {list(token_keys)} and cameras {cameras} only if named)",
            repr(keys),
            "omit --noise_keys to perturb every state/env-state input that is not a task token",
        )
    return keys


def _check_std_shapes(name: str, features: dict[str, PolicyFeature], stds: dict[str, np.ndarray], source: str) -> None:
    """The reference std of every noised key must have the shape of the row's feature."""
    for key, std in stds.items():
        expected = tuple(features[key].shape)
        # a camera's std may be LeRobot's per-channel image stat (C, 1, 1), which broadcasts over the frame
        per_channel = features[key].type is FeatureType.VISUAL and std.shape == (expected[0], 1, 1)
        if std.shape != expected and not per_channel:
            raise LatentFBError(
                f"reference std of {key!r} for {name!r}",
                f"shape {expected} (the feature's)",
                f"shape {std.shape} in {source}",
                "pass --reference_stats= of a checkpoint or dataset with the same features as the policies",
            )


def prepare_checkpoint(
    name: str,
    path: str | Path,
    env_cfg: EnvConfig,
    noise_keys: Sequence[str] | None,
    perturbs_action: bool,
    reference: ReferenceStats | None = None,
) -> tuple[str, Path, dict, dict]:
    """Check one checkpoint against the env and its own normaliser stats, and read its noise stds from
    `reference` (default: its own normaliser stats), without loading its weights; the action's std only where
    something perturbs the executed action (`perturbs_action`: plant noise or a disturbance kind)."""
    ckpt = resolve_checkpoint(path)
    cfg = config_of(ckpt)
    check_features(name, cfg, env_cfg)
    check_normalizer_stats(name, ckpt, cfg)
    ref = reference or ReferenceStats(str(ckpt), "checkpoint", load_normalizer_stats(ckpt))
    obs_stds = noise_stds(ref.stats, _noise_keys(name, cfg, noise_keys, env_token_keys(env_cfg)), ref.source)
    action_stds = noise_stds(ref.stats, [ACTION], ref.source) if perturbs_action else {}
    _check_std_shapes(name, {**cfg.input_features, **cfg.output_features}, {**obs_stds, **action_stds}, ref.source)
    return name, ckpt, obs_stds, action_stds


class ExpertPolicy(torch.nn.Module):
    """A scripted expert (`envs.experts`, raw flat state → action) behind the part of the policy interface
    lerobot's `rollout` uses (an nn.Module with `reset` and `select_action`)."""

    def __init__(self, expert: Expert):
        super().__init__()
        self.expert = expert

    def reset(self) -> None:
        """Called at every rollout start; the experts are memoryless."""

    def select_action(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, A) float32 actions from the (B, D) raw, possibly noised, `observation.state` (followed by
        `observation.environment_state` where the env has one, as `latentfb-collect` feeds the expert)."""
        states = torch.cat([batch[k] for k in (OBS_STATE, OBS_ENV_STATE) if k in batch], -1).cpu().numpy()
        if getattr(self.expert, "task_conditioned", False):  # lerobot's rollout adds each sub-env's task string
            actions = [self.expert.act(task, s) for task, s in zip(batch["task"], states, strict=True)]
        else:
            actions = [self.expert(s) for s in states]
        return torch.from_numpy(np.stack([np.asarray(a, dtype=np.float32) for a in actions]))


@dataclass
class Actor:
    """What one arm rolls out: a policy (or the expert) with its pre/post-processors."""

    policy: torch.nn.Module
    preprocessor: PolicyProcessorPipeline
    postprocessor: PolicyProcessorPipeline
    config: PreTrainedConfig | None  # None for the scripted expert

    @property
    def kind(self) -> str:
        return "scripted_expert" if self.config is None else self.config.type

    @property
    def device(self) -> str:
        return "cpu" if self.config is None else str(self.config.device)


def _check_expert(env_cfg: EnvConfig) -> None:
    if env_cfg.type not in EXPERTS:
        raise LatentFBError(
            "include_expert",
            f"an env type with a scripted expert: {sorted(EXPERTS)}",
            f"env.type={env_cfg.type!r}",
            "drop --include_expert or register the env's expert in lerobot_latentfb.envs.experts.EXPERTS",
        )


def expert_actor(env_cfg: EnvConfig) -> Actor:
    """The env's scripted expert with identity processors: it acts on the raw state the env returns."""
    _check_expert(env_cfg)
    pre, post = make_policy_processor_pipelines(input_steps=[], output_steps=[])
    return Actor(ExpertPolicy(EXPERTS[env_cfg.type](env_cfg)), pre, post, None)


def policy_actor(name: str, ckpt: Path, env_cfg: EnvConfig, device: str | None) -> Actor:
    """A checkpoint loaded as eval_main loads it (make_policy, then its saved processors)."""
    loaded = load_policy(name, ckpt, env_cfg, device)
    return Actor(loaded.policy, loaded.preprocessor, loaded.postprocessor, loaded.config)


def _expert_stds(
    env_cfg: EnvConfig, noise_keys: Sequence[str] | None, reference: ReferenceStats, perturbs_action: bool
) -> tuple[dict, dict]:
    """Reference noise stds of what the expert sees: `observation.state` (and the environment state where the env
    has one), each noised unless it is a task token or `noise_keys` leaves it out."""
    seen = [key for key in (OBS_STATE, OBS_ENV_STATE) if key in env_to_policy_features(env_cfg)]
    if noise_keys:
        keys = [key for key in seen if key in noise_keys]
    else:
        keys = [key for key in seen if key not in env_token_keys(env_cfg)]
    obs_stds = noise_stds(reference.stats, keys, reference.source)
    action_stds = noise_stds(reference.stats, [ACTION], reference.source) if perturbs_action else {}
    _check_std_shapes(EXPERT_NAME, env_to_policy_features(env_cfg), {**obs_stds, **action_stds}, reference.source)
    return obs_stds, action_stds


@dataclass
class Row:
    """One row of the table: how to build its actor, and its noise stds."""

    name: str
    build: Callable[[], Actor]
    obs_stds: dict[str, np.ndarray]
    action_stds: dict[str, np.ndarray]
    path: str | None  # None for the scripted expert
    obs_means: dict[str, np.ndarray]  # reference means of the obs_stds keys (what dropout reads); {} without dropout
    cameras: list[str]  # the camera inputs, which the camera kinds corrupt ([] for the scripted expert)


@dataclass
class ArmResult:
    tasks: list[str]
    successes: list[bool]
    actor: Actor
    skill_switches: list[int] | None  # per episode: executed-skill changes (policies that count them)
    trajectories: list[dict[str, list[list[float]]]] | None  # per episode: raw observations, actions


def _run_arm(
    row: Row,
    env_cfg: EnvConfig,
    n_envs: int,
    use_async_envs: bool,
    scale: float,
    plant: float,
    batches: list[tuple[list[int], int]],
    seed: int,
    bar: tqdm,
    n_arms: int,
    trajectory_key: str | None = None,
    noise_kind: str = "gauss",
) -> ArmResult:
    """Successes of one (row, kind, scale) arm over all tasks and episode seeds, set up as eval_main does.

    eval_main seeds BEFORE it builds the envs and the policy, and building a policy draws from the torch RNG
    (parameter init before the weights are loaded): so a stochastic policy only replays lerobot-eval's
    actions if each arm repeats that whole sequence, fresh envs and policy included.
    """
    set_seed(seed)
    envs = make_env(env_cfg, n_envs=n_envs, use_async_envs=use_async_envs)
    try:
        actor = row.build()
        env_processors = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=actor.config)
        obs_noise, action_noise = noise_steps(noise_kind, scale, row.obs_stds, row.action_stds, plant, row.obs_means,
                                              row.cameras)  # fmt: skip
        tasks = [(suite, task_id) for suite, group in envs.items() for task_id in group]
        if bar.total is None:  # the number of tasks is known once the first arm has built the envs
            bar.total = n_arms * len(tasks) * sum(n for _, n in batches)
            bar.refresh()
        successes: list[bool] = []
        switches: list[int] | None = []
        trajectories: list[dict[str, list[list[float]]]] | None = [] if trajectory_key else None
        processors = (actor.preprocessor, actor.postprocessor)
        # rollout() returns the observations (raw: before the env processors add the noise) only with a callback;
        # the callback also records the executed skill of skill heads (`last_skill`) at every step
        recorder = skill_recorder if trajectory_key else None
        for suite, task_id in tasks:
            vec_env = envs[suite][task_id]
            for data, n_real, callback in play(actor.policy, processors, actor.config, vec_env, env_processors,
                                               obs_noise, action_noise, batches, recorder):  # fmt: skip
                successes += episode_successes(data["success"], data["done"])[:n_real]
                if trajectories is not None:
                    trajectories += episode_trajectories(data, trajectory_key, callback.skills)[:n_real]
                # latentfb policies count their skill changes since rollout()'s reset (fixed-horizon envs)
                counted = getattr(actor.policy, "skill_switches", None)
                keep = switches is not None and counted is not None
                switches = switches + counted[:n_real].tolist() if keep else None
                bar.update(n_real)
    finally:
        close_envs(envs)
    return ArmResult([f"{suite}/{task_id}" for suite, task_id in tasks], successes, actor, switches, trajectories)


def skill_recorder() -> Callable[[torch.nn.Module], None]:
    """A fresh per-batch rollout callback that keeps the policy's executed skill (`last_skill`, (B,)) of each step
    in its `skills` list; empty for policies without skills."""
    skills: list[torch.Tensor] = []

    def callback(policy: torch.nn.Module) -> None:
        skill = getattr(policy, "last_skill", None)
        if skill is not None:
            skills.append(skill.detach().clone())

    callback.skills = skills
    return callback


def episode_trajectories(
    data: dict[str, Any], key: str, skills: list[torch.Tensor] | None = None
) -> list[dict[str, list]]:
    """Per episode of one rollout batch: {"observation": `key` before each step, "action": the executed action of
    each step, and "skill": the executed skill of each step where `skills` (per step, (B,)) has them}, from the
    reset to the episode's end (its first done step), as lists. The observation after the last
    step is not there: the vector env's same-step autoreset replaces it with the next episode's reset, so a plant's
    final state is the env's to reconstruct (x_T = x_{T-1} + u_{T-1} for the pen). rollout() stacks (B, T + 1, D)
    observations, (B, T, A) actions (after the env postprocessor: plant noise included) and (B, T) dones."""
    if key not in data.get("observation", {}):
        raise LatentFBError(
            "trajectory_key", f"an observation key of the env, among {sorted(data.get('observation', {}))}",
            repr(key), "pass e.g. trajectory_key='observation.state'",
        )  # fmt: skip
    observations, actions, done = data["observation"][key], data["action"], data["done"].bool()
    ends = [int(d.nonzero()[0]) + 1 if d.any() else d.numel() for d in done]  # steps per episode
    per_step = torch.stack(skills, dim=1) if skills else None  # (B, T)
    return [{"observation": observations[b, : ends[b]].tolist(), "action": actions[b, : ends[b]].tolist(),
             **({"skill": per_step[b, : ends[b]].tolist()} if per_step is not None else {})}
            for b in range(len(ends))]  # fmt: skip


def _reference(reference_stats: str | Path | None, first_ckpt: Path | None) -> ReferenceStats:
    """The stats every row's noise std comes from: `reference_stats`, else the first policy's checkpoint."""
    if reference_stats is None:
        return ReferenceStats(str(first_ckpt), "checkpoint", load_normalizer_stats(first_ckpt))
    return load_reference_stats(reference_stats)


def _noise_record(reference: ReferenceStats, rows: list[Row]) -> dict[str, Any]:
    """What the noise was: its std source and, per noised key, the std vector and the unperturbed dims."""
    stds = {k: v for row in rows for k, v in {**row.obs_stds, **row.action_stds}.items()}
    return {
        "source": reference.source,
        "kind": reference.kind,
        "std": {key: std.tolist() for key, std in sorted(stds.items())},
        "unperturbed_dims": unperturbed_dims(stds),
    }


def evaluate_kinds(
    policy_paths: Sequence[str | Path],
    env_cfg: EnvConfig,
    noise_kinds: Sequence[str],
    noise_scales: Sequence[float] | None = None,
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
    reference_stats: str | Path | None = None,
    include_expert: bool = False,
    trajectory_key: str | None = None,
) -> dict[str, Any]:
    """One sweep per perturbation kind: each policy at each severity of the kind's grid, on the same `n_episodes`
    episode seeds for every kind and severity. Every input (kinds and grids included) is checked before the first
    rollout.

    Args:
        policy_paths: `pretrained_model` folders (or lerobot-train output dirs) of any LeRobot policies.
        env_cfg: the LeRobot env config (any type); every task of it is evaluated and pooled.
        noise_kinds: the kinds (`noise.NOISE_KINDS`, severities `noise.SEVERITIES`), one sweep each: observation
            kinds perturb `noise_keys`, action kinds the executed action.
        noise_scales: strictly increasing severities ≥ 0, every kind's grid (gauss and bias: σ, the noise std being
            σ × the reference std per dimension; hold and dropout: probabilities; delays: whole steps). Default:
            each kind's `noise.SEVERITY_GRIDS`.
        policy_names: labels for the report (default: the checkpoint folder names).
        plant_noise_scale: σ of Gaussian noise on the executed action (× action std), at every arm of every kind.
        noise_keys: observation keys to perturb (default: every state / env-state input of the policy that
            the env does not declare a task token, `env_cfg.token_keys`).
        batch_size: episodes run side by side in one vector env.
        device: overrides the checkpoint's `device` (e.g. "cpu").
        command: recorded in the result (default: this process's command line).
        reference_stats: a `pretrained_model` folder or a LeRobotDataset root whose std (and, for dropout, mean)
            defines the perturbation of EVERY row (default: the first policy's checkpoint). Dimensions with
            std < 1e-8 get no Gaussian noise.
        include_expert: add a row "expert": the env's scripted expert (`envs.experts.EXPERTS`) on the same
            rollout loop, seeds and (reference-std) noise on the raw state it reads.
        trajectory_key: also keep, per episode, this raw observation (e.g. "observation.state", before the noise)
            before each step and the executed action, under `episode_trajectories` per scale
            (`episode_trajectories`; for trajectory metrics).

    Returns:
        A JSON-able dict: `noise_kinds`, `episode_seeds`, `command`, and under `kinds[kind]` that kind's sweep in
        the format of `evaluate_robustness`.
    """
    kinds = check_noise_kinds(noise_kinds)
    grids = {kind: severity_grid(kind, noise_scales) for kind in kinds}
    names = list(policy_names) if policy_names else [default_name(p) for p in policy_paths]
    for grid in grids.values():
        check_inputs(names, policy_paths, grid, n_episodes, batch_size, include_expert)
    plant = validate_scale(plant_noise_scale, "plant_noise_scale")
    seed = _check_seed(seed)
    if include_expert:
        _check_expert(env_cfg)
        if EXPERT_NAME in names:
            raise LatentFBError(
                "policy_names",
                f"names other than {EXPERT_NAME!r} (the scripted expert's row)",
                repr(names),
                "rename that policy with --policy_names",
            )
    # Fail fast on every checkpoint (features, stats, dropout's means) before the first rollout.
    if not policy_paths and reference_stats is None:
        raise LatentFBError(
            "reference_stats", "the stats that define the expert-only row's noise", "None",
            "pass --reference_stats=<the training dataset root> or a policy path",
        )  # fmt: skip
    reference = _reference(reference_stats, resolve_checkpoint(policy_paths[0]) if policy_paths else None)

    def means(obs_stds: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return noise_means(reference.stats, obs_stds, reference.source) if "dropout" in kinds else {}

    rows = []
    perturbs_action = plant > 0 or any(kind in DISTURBANCE_KINDS for kind in kinds)
    for name, path in zip(names, policy_paths, strict=True):
        _, ckpt, obs_stds, action_stds = prepare_checkpoint(name, path, env_cfg, noise_keys, perturbs_action,
                                                            reference)  # fmt: skip
        build = partial(policy_actor, name, ckpt, env_cfg, device)
        cameras = camera_keys(config_of(ckpt))
        rows.append(Row(name, build, obs_stds, action_stds, str(ckpt), means(obs_stds), cameras))
    if include_expert:
        obs_stds, action_stds = _expert_stds(env_cfg, noise_keys, reference, perturbs_action)
        rows.append(Row(EXPERT_NAME, partial(expert_actor, env_cfg), obs_stds, action_stds, None, means(obs_stds), []))
    blind = [row.name for row in rows if not row.cameras]
    if blind and any(kind in CAMERA_KINDS for kind in kinds):
        raise LatentFBError(
            "noise_kind", f"policies that read a camera for the camera kinds {[k for k in kinds if k in CAMERA_KINDS]}",
            f"no camera input in {blind}", "drop the camera kinds, or the rows without a camera (e.g. the expert)",
        )  # fmt: skip

    episode_seeds = [seed + i for i in range(n_episodes)]
    n_envs = min(batch_size, n_episodes)
    batches = seed_batches(episode_seeds, n_envs)
    command = command if command is not None else shlex.join(sys.argv)
    machine = machine_info()
    sweeps: dict[str, dict[str, Any]] = {}
    n_arms = len(rows) * sum(len(grid) for grid in grids.values())
    with tqdm(total=None, desc="episodes", unit="ep", disable=not progress) as bar:
        for kind, scales in grids.items():
            result: dict[str, Any] = {
                "env": env_cfg.type,
                "env_task": env_cfg.task,
                "tasks": [],
                "noise_scales": scales,
                "plant_noise_scale": plant,
                "noise_kind": kind,
                "noise_severity": SEVERITIES[kind],
                "episode_seeds": episode_seeds,
                "n_episodes_per_task": n_episodes,
                "batch_size": n_envs,
                "noise_reference": _noise_record(reference, rows),
                "token_keys": list(env_token_keys(env_cfg)),
                "noise_seeding": DISTURBANCE_SEEDING if kind in DISTURBANCE_KINDS else SEEDING,
                "noise_salt": NOISE_SALT,
                "arm_seeding": ARM_SEEDING,
                "command": command,
                "machine": machine,
                "policies": {},
            }
            for row in rows:
                start, per_scale, per_scale_switches, per_scale_trajectories = time.perf_counter(), [], [], []
                for scale in scales:
                    bar.set_description(f"{row.name} {kind}={scale:g}")
                    arm = _run_arm(row, env_cfg, n_envs, use_async_envs, scale, plant, batches, seed, bar, n_arms,
                                   trajectory_key, kind)  # fmt: skip
                    result["tasks"] = arm.tasks
                    per_scale.append(arm.successes)
                    per_scale_switches.append(arm.skill_switches)
                    per_scale_trajectories.append(arm.trajectories)
                summary = _summary(row.path, arm.actor, scales, per_scale, time.perf_counter() - start)
                perturbed = row.cameras if kind in CAMERA_KINDS else sorted(row.obs_stds)
                perturbed = perturbed if kind in OBSERVATION_KINDS else [ACTION]
                result["policies"][row.name] = {**summary, "noise_keys": perturbed}
                if all(s is not None for s in per_scale_switches):
                    result["policies"][row.name]["episode_skill_switches"] = per_scale_switches
                if trajectory_key:
                    result["policies"][row.name]["episode_trajectories"] = per_scale_trajectories
            sweeps[kind] = result
    return {"noise_kinds": kinds, "episode_seeds": episode_seeds, "command": command, "kinds": sweeps}


def evaluate_robustness(
    policy_paths: Sequence[str | Path],
    env_cfg: EnvConfig,
    noise_scales: Sequence[float],
    *,
    noise_kind: str = "gauss",
    **kwargs: Any,
) -> dict[str, Any]:
    """Evaluate each policy at each severity `noise_scales` of one `noise_kind` on the same episode seeds: the
    sweep of `evaluate_kinds` (whose keyword arguments `kwargs` are) for that one kind.

    Returns:
        A JSON-able dict: `noise_scales`, `noise_kind`, `noise_severity` (what a scale means), `episode_seeds`,
        `command`, `machine`, env info, `noise_reference` (`source`, `kind`, `std` and `unperturbed_dims` per key),
        `token_keys`, `noise_seeding`, `noise_salt`, `arm_seeding`, and under `policies[name]`: `success`,
        `ci_low`, `ci_high` (Wilson 95%) per scale as fractions, the same as lerobot-eval names them
        (`n_success`, `pc_success`, `pc_success_ci95` per scale, in percent), `auc` (fraction; None with a single
        scale), `n_episodes` (per scale, all tasks), `episode_success` per scale (in `episode_seeds` order, task
        by task), `noise_keys` (the perturbed keys: `action` for action kinds), `path` (None for the expert),
        `type`.
    """
    return evaluate_kinds(policy_paths, env_cfg, [noise_kind], noise_scales, **kwargs)["kinds"][noise_kind]


def _summary(path: str | None, actor: Actor, scales: list[float], per_scale: list[list[bool]], seconds: float) -> dict:
    n = len(per_scale[0])
    counts = [sum(s) for s in per_scale]
    intervals = [wilson_interval(k, n) for k in counts]
    success = [k / n for k in counts]
    return {
        "path": path,
        "type": actor.kind,
        "device": actor.device,
        "n_episodes": n,
        # lerobot-eval's eval_info.json names (LeRobot PR #4628, lerobot.utils.eval_stats.success_summary; not in
        # 0.6.1), per scale: the count, the rate and its 95% Wilson interval in percent. The same interval as
        # ci_low / ci_high (z = 1.96; LeRobot's z = 1.95996 moves a bound by < 0.01 percentage points).
        "n_success": counts,
        "pc_success": [100 * s for s in success],
        "pc_success_ci95": [[100 * lo, 100 * hi] for lo, hi in intervals],
        "success": success,
        "ci_low": [lo for lo, _ in intervals],
        "ci_high": [hi for _, hi in intervals],
        "auc": robustness_auc(scales, success) if len(scales) > 1 else None,
        "episode_success": [[int(x) for x in s] for s in per_scale],
        "eval_s": seconds,
        "s_per_episode": seconds / (n * len(scales)),
    }

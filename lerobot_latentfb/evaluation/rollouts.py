"""The one rollout harness of every evaluator (robustness, latent Fréchet, rollout-sourced skills).

The pieces an evaluator composes: episode seeds in vector-env batches, per-episode success up to the first done,
checkpoint-name and input checks, mixed precision exactly as lerobot-eval, and `play`: LeRobot's own `rollout` over
the seed batches with the noise streams reseeded per batch (optionally recording per-step latents).
"""

import io
from collections.abc import Callable, Iterator, Sequence
from contextlib import nullcontext, redirect_stderr
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from lerobot.configs import PreTrainedConfig
from lerobot.scripts.lerobot_eval import rollout

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.noise import ActionNoiseStep, ObservationNoiseStep, validate_scale, with_noise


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


def default_name(path: str | Path) -> str:
    """The run folder of a checkpoint path: `out/x/checkpoints/000100/pretrained_model` -> `x`."""
    skip = {"pretrained_model", "checkpoints", "last"}
    return [p for p in Path(path).resolve().parts if p not in skip and not p.isdigit()][-1]


def check_inputs(
    names: Sequence[str], paths: Sequence, scales: Sequence, n_episodes: int, batch_size: int, expert: bool = False
):
    if (not paths and not expert) or len(names) != len(paths) or len(set(names)) != len(names):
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


def autocast_for(cfg: PreTrainedConfig | None):
    """Mixed precision exactly when lerobot-eval would use it (`use_amp`); never for the scripted expert."""
    if cfg is None or not cfg.use_amp:
        return nullcontext()
    return torch.autocast(device_type=torch.device(cfg.device).type)


def play(
    policy: torch.nn.Module,
    processors: tuple[Any, Any],
    config: PreTrainedConfig | None,
    vec_env: gym.vector.VectorEnv,
    env_processors: tuple,
    obs_noise: ObservationNoiseStep,
    action_noise: ActionNoiseStep,
    batches: list[tuple[list[int], int]],
    recorder: Callable[[], Callable[[torch.nn.Module], None]] | None = None,
) -> Iterator[tuple[dict[str, torch.Tensor], int, Any]]:
    """LeRobot's `rollout` over every seed batch: yields (rollout data, n_real, the batch's recorder or None).

    The noise streams are reseeded with the very seeds `rollout` resets the sub-envs with, so noise depends only
    on (episode, stream, key); `recorder()` makes a fresh per-step callback (rollout's predicted_latents_callback)
    per batch, and asks rollout for the observations too. LeRobot's own per-batch tqdm bar (off only under
    SLURM) is silenced: the evaluators count episodes with theirs.
    """
    env_pre, env_post = with_noise(*env_processors, obs_noise, action_noise)
    preprocessor, postprocessor = processors
    episode_length = int(vec_env.call("_max_episode_steps")[0])  # rollout()'s step limit: action_drift's T
    with torch.no_grad(), autocast_for(config):
        for seeds, n_real in batches:
            obs_noise.reseed(seeds)
            action_noise.reseed(seeds, episode_length)
            callback = recorder() if recorder is not None else None
            extra = {"predicted_latents_callback": callback, "return_observations": True} if callback else {}
            with redirect_stderr(io.StringIO()):
                data = rollout(
                    env=vec_env, policy=policy, env_preprocessor=env_pre, env_postprocessor=env_post,
                    preprocessor=preprocessor, postprocessor=postprocessor, seeds=seeds, **extra,
                )  # fmt: skip
            yield data, n_real, callback

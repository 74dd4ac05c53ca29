"""Soak: train a head for many steps and watch for non-finite values and runaway magnitudes.

A monitor (`Monitor`, passed to `train_in_memory` as `on_step`) checks after every optimizer step that the loss
terms and every parameter are finite, and every `every` steps records the largest |z| (encoder mean), σ (encoder
and action stds) and feedback gain |K| reached. `adversarial` turns expert episodes into the data that breaks
naive mixture heads: constant observation dimensions, long runs of exactly repeated zero actions, and 1% of
frames as outliers at 100× the data std. `latentfb-bench --benchmark=soak` runs it at scale; the tests run a short
version.
"""

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lerobot_latentfb.datasets.collect import Episode
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.heads import SkillHead
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.training import train_in_memory


@dataclass
class Monitor:
    every: int = 100  # steps between magnitude measurements (the finiteness checks run every step)
    non_finite: list[dict[str, Any]] = field(default_factory=list)  # step and what was non-finite
    max_abs_z: float = 0.0
    max_sigma: float = 0.0
    max_gain: float = 0.0

    def __call__(self, step: int, policy: LatentFBPolicy, batch: dict[str, torch.Tensor]) -> None:
        bad = [name for name, p in policy.named_parameters() if not math.isfinite(p.detach().sum().item())]
        if bad:
            self.non_finite.append({"step": step, "parameters": bad})
        if step % self.every:
            return
        head = policy.model.head
        if not isinstance(head, SkillHead):
            return
        with torch.no_grad():
            _, h = policy.model.features(batch)
            mean, std = head.encode(h)
            _, _, action_std = head.components(mean)
            sigmas = [action_std.max().item(), *([std.max().item()] if std is not None else [])]
            self.max_abs_z = max(self.max_abs_z, mean.abs().max().item())
            self.max_sigma = max(self.max_sigma, *sigmas)
            self.max_gain = max(self.max_gain, head.goals_and_gains()[1].abs().max().item())


def adversarial(episodes: list[Episode], seed: int = 0) -> list[Episode]:
    """The same episodes with constant dims 0–2, the first 30 actions of each episode exactly zero, and 1% of
    frames (observation, but its constant dims, and action) replaced by outliers at 100× the per-dimension std."""
    rng = np.random.default_rng(seed)
    obs_key = "observation.state"
    all_obs = np.concatenate([e.observations[obs_key] for e in episodes])
    all_act = np.concatenate([e.actions for e in episodes])
    obs_std, act_std = all_obs.std(0) + 1e-3, all_act.std(0) + 1e-3
    out = []
    for e in episodes:
        obs, act = e.observations[obs_key].copy(), e.actions.copy()
        obs[:, :3] = 0.5  # constant dimensions: std 0 in the dataset stats
        act[:30] = 0.0  # long runs of exactly repeated zero actions
        outliers = np.zeros(len(obs), bool)  # 1% of the frames (at least one), after the exact zero-action run
        outliers[rng.choice(np.arange(30, len(obs)), max(1, round(0.01 * len(obs))), replace=False)] = True
        sign = rng.choice([-1.0, 1.0], size=(outliers.sum(), obs.shape[1] - 3))
        obs[np.ix_(outliers, np.arange(3, obs.shape[1]))] = 100 * obs_std[3:] * sign  # the constant dims stay
        act[outliers] = 100 * act_std * rng.choice([-1.0, 1.0], size=(outliers.sum(), act.shape[1]))
        out.append(replace(e, observations={**e.observations, obs_key: obs.astype(np.float32)},
                           actions=act.astype(np.float32)))  # fmt: skip
    return out


def soak(config, dataset, steps: int, batch_size: int, out: Path, every: int = 100) -> dict[str, Any]:
    """Train `config` for `steps` under the monitor; a non-finite loss is the policy's own LatentFBError."""
    monitor = Monitor(every=every)
    error = None
    try:
        train_in_memory(config, dataset, steps, batch_size, 0, out, False, on_step=monitor)
    except LatentFBError as e:  # a non-finite loss stops training; the soak reports it (anything else propagates)
        error = str(e)
    return {"steps": steps, "non_finite_parameters": monitor.non_finite, "loss_error": error,
            "max_abs_z": monitor.max_abs_z, "max_sigma": monitor.max_sigma, "max_gain": monitor.max_gain}  # fmt: skip

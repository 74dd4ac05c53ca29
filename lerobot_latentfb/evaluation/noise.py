"""Seeded Gaussian observation and plant (action) noise, scaled by the policy's training-data std.

The noise is injected as LeRobot processor steps around the env's own processors, so it works for any env
type: observation noise goes on the LeRobot-keyed observation the policy sees (after the env preprocessor,
before the policy's normaliser), plant noise on the unnormalised action before the env postprocessor. Its
std is `scale × std` of the training data, read from the normaliser stats saved in the checkpoint, so no
dataset is needed at evaluation time.
"""

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from lerobot.processor import ActionProcessorStep, ObservationProcessorStep, PolicyProcessorPipeline
from lerobot.utils.constants import ACTION
from safetensors.torch import load_file

from lerobot_latentfb.errors import LatentFBError

PREPROCESSOR_FILE = "policy_preprocessor.json"
NORMALIZER_STEP = "normalizer_processor"
# Independent RNG streams per episode seed, so observation and plant noise never share draws.
OBS_STREAM, ACTION_STREAM = 0, 1


def validate_scale(value: object, name: str) -> float:
    """Return `value` as a float noise scale, or raise a LatentFBError if it is not a finite number ≥ 0."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        raise LatentFBError(
            name,
            "a finite number ≥ 0 (a multiple of the training-data std)",
            repr(value),
            f"use a number ≥ 0 for {name}, e.g. 0.1 (0 = no noise)",
        )
    return float(value)


def load_normalizer_stats(pretrained_path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Read the normaliser stats saved with a checkpoint: `{feature key: {"mean": ..., "std": ...}}`.

    LeRobot stores them as the state of the `normalizer_processor` step of `policy_preprocessor.json`, in
    the `.safetensors` file named by that step's `state_file`, flattened to `"<feature key>.<stat>"`.
    """
    path = Path(pretrained_path)
    config_file = path / PREPROCESSOR_FILE
    if not config_file.is_file():
        raise LatentFBError(
            "policy_path",
            f"a pretrained_model folder with {PREPROCESSOR_FILE}",
            f"no such file in {path}",
            "pass the checkpoint's .../pretrained_model folder",
        )
    steps = json.loads(config_file.read_text())["steps"]
    stats: dict[str, dict[str, np.ndarray]] = {}
    for step in steps:
        if step.get("registry_name") == NORMALIZER_STEP and step.get("state_file"):
            for flat_key, tensor in load_file(path / step["state_file"]).items():
                key, stat = flat_key.rsplit(".", 1)
                stats.setdefault(key, {})[stat] = tensor.numpy()
    return stats


def noise_stds(
    stats: dict[str, dict[str, np.ndarray]], keys: Iterable[str], source: str
) -> dict[str, np.ndarray]:
    """Per-dimension training-data std of each key; a LatentFBError names the first key without one."""
    stds = {}
    for key in keys:
        if "std" not in stats.get(key, {}):
            raise LatentFBError(
                f"normaliser stats[{key!r}]",
                "a saved per-dimension 'std'",
                f"stats for {sorted(stats)} in {source}",
                "evaluate a checkpoint trained by lerobot-train on a dataset with this feature",
            )
        stds[key] = np.asarray(stats[key]["std"], dtype=np.float32)
    return stds


@dataclass
class _SeededNoise:
    """Per-episode noise generators, one per sub-env of a vector env, reseeded from the episode seeds."""

    STREAM: ClassVar[int]
    stds: dict[str, np.ndarray]
    scale: float
    _rngs: list[np.random.Generator] = field(default_factory=list, init=False, repr=False)

    def reseed(self, episode_seeds: Sequence[int]) -> None:
        """Restart the noise of each batch row from its episode seed (call on every env reset)."""
        self._rngs = [np.random.default_rng([seed, self.STREAM]) for seed in episode_seeds]

    def add(self, key: str, value: torch.Tensor) -> torch.Tensor:
        """`value` (batch, ...) plus N(0, (scale·std)²) noise drawn row by row from that row's generator."""
        if len(self._rngs) != value.shape[0]:
            raise RuntimeError(
                f"noise seeded for {len(self._rngs)} episodes, got a batch of {value.shape[0]}"
            )
        draws = np.stack([rng.standard_normal(value.shape[1:]) for rng in self._rngs])
        noise = torch.from_numpy(draws * (self.scale * self.stds[key])).to(value.dtype)
        return value + noise.to(value.device)


@dataclass
class ObservationNoiseStep(ObservationProcessorStep, _SeededNoise):
    """Adds seeded Gaussian noise to the LeRobot observation keys in `stds`; scale 0 leaves them untouched."""

    STREAM: ClassVar[int] = OBS_STREAM

    def observation(self, observation: dict) -> dict:
        if self.scale == 0:
            return observation
        for key in sorted(self.stds):  # fixed order: each row's generator then draws the same sequence
            observation[key] = self.add(key, observation[key])
        return observation

    def transform_features(self, features):
        return features


@dataclass
class ActionNoiseStep(ActionProcessorStep, _SeededNoise):
    """Adds seeded Gaussian plant noise to the executed (unnormalised) action; scale 0 is a no-op."""

    STREAM: ClassVar[int] = ACTION_STREAM

    def action(self, action: torch.Tensor) -> torch.Tensor:
        return action if self.scale == 0 else self.add(ACTION, action)

    def transform_features(self, features):
        return features


def with_noise(
    env_preprocessor: PolicyProcessorPipeline,
    env_postprocessor: PolicyProcessorPipeline,
    obs_noise: ObservationNoiseStep,
    action_noise: ActionNoiseStep,
) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
    """The env's processors with observation noise appended and plant noise prepended (policy units)."""
    pre = PolicyProcessorPipeline(
        steps=[*env_preprocessor.steps, obs_noise],
        name="noisy_env_preprocessor",
        to_transition=env_preprocessor.to_transition,
        to_output=env_preprocessor.to_output,
    )
    post = PolicyProcessorPipeline(
        steps=[action_noise, *env_postprocessor.steps],
        name="noisy_env_postprocessor",
        to_transition=env_postprocessor.to_transition,
        to_output=env_postprocessor.to_output,
    )
    return pre, post

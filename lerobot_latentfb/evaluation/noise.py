"""Seeded perturbations of what a policy sees (observation kinds) and of what the plant executes (action kinds),
each with one severity `scale`, the x axis of a robustness sweep.

A success-vs-σ curve under iid Gaussian noise measures one thing: how the policy averages out white sensor noise.
Feedback policies fail in other ways too, so the kinds (`NOISE_KINDS`, severity meanings in `SEVERITIES`) probe
distinct failure modes:

- `gauss`: iid N(0, (σ·std)²) at every step: white sensor noise.
- `bias`: one N(0, (σ·std)²) offset drawn at the episode's start and added at every step: a calibration offset (the
  slowly varying disturbance an integral term cancels).
- `hold`: with probability p per step the key repeats its previous *observed* value: a stale sensor or lost packets
  (a policy that differentiates its input sees zero velocity, then a jump). The first step is never held.
- `delay`: the key arrives k steps late (the episode's first observation during the first k steps): sensing
  latency, the classic loss of phase margin of a feedback loop.
- `dropout`: each dimension independently reads its reference mean with probability p per step: a dead channel
  that reads 0 after normalisation, an in-distribution but uninformative value rather than an outlier.
- `camera_<corruption>`: every camera frame through one corruption of the `imagecorruptions` library (Michaelis et
  al. 2019's common corruptions, after Hendrycks & Dietterich's ImageNet-C) at its severity 1–5 (0: the clean frame):
  a dirty or defocused lens, motion blur, bad exposure, compression. The library's own code, never rewritten here;
  its random draws are seeded from the episode's stream (its global numpy RNG is set around each call, and
  restored). Camera kinds act on the policy's camera inputs, whatever `noise_keys` names.
- `action_delay`: the plant executes the action the policy produced k steps earlier: actuation latency. During the
  first k steps it repeats the episode's first action (the FIFO of `delay`, primed with the first value) rather
  than a zero action, which is no neutral command for absolute (e.g. position) action spaces.
- `action_bias`: one N(0, (σ·std)²) offset per episode and action dimension added to the executed action, in the
  env's action units (std: the training actions'): a constant plant disturbance (a miscalibrated actuator, a
  constant external force), the disturbance an integral term is meant to cancel. The action twin of `bias`.
- `action_drift`: a random walk added to the executed action, its per-step increment N(0, (σ·std/√T)²) with T the
  env's episode step limit, so that its std reaches σ·std at the episode's end: a slowly varying disturbance
  (a drifting offset, a load that builds up). Both draw from their own stream (`DISTURBANCE_STREAM`), so adding
  one leaves the plant noise's draws unchanged, and σ scales the same standard-normal draws at every severity.

The fixed plant noise (`plant_noise_scale`) is the `gauss` kind applied to the executed action at every arm of a
sweep, on its own stream; a sweep's kind acts at the swept severity on its side (`noise_steps`). Each kind has a
default severity grid (`SEVERITY_GRIDS`), so a robustness AUC per kind is defined without flags.

The perturbations are injected as LeRobot processor steps around the env's own processors, so they work for any
env type: observation kinds act on the LeRobot-keyed observation the policy sees (after the env preprocessor,
before the policy's normaliser), action kinds and plant noise on the unnormalised action before the env
postprocessor. Noise stds are `scale × std` of a reference (and `dropout` reads its mean): the normaliser stats
saved with a checkpoint or a dataset's `meta/stats.json`, so no data is loaded at evaluation time and every
compared policy gets the same perturbation.

Each (episode, stream, key) has its own generator, derived with `np.random.SeedSequence` from a fixed salt,
so the draws are shared by every policy and every severity (common random numbers: `hold` and `dropout` compare
one uniform per step with p, so a higher p perturbs a superset of the steps), share nothing with the env (whose
`reset(seed)` uses `default_rng(seed)`), and one key's draws do not depend on which other keys are perturbed.
"""

import math
import warnings
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from lerobot.datasets.io_utils import load_stats
from lerobot.processor import ActionProcessorStep, ObservationProcessorStep, PolicyProcessorPipeline
from lerobot.utils.constants import ACTION, OBS_IMAGE

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.loading import LAST_CHECKPOINT, PREPROCESSOR_FILE, saved_normalizers

DATASET_STATS_FILE = Path("meta/stats.json")
# Independent RNG streams per episode seed, so observation and plant noise never share draws.
OBS_STREAM, ACTION_STREAM = 0, 1
DISTURBANCE_STREAM = 2  # action_bias / action_drift; their sweeps record SEEDING with it (older results: SEEDING)
# Mixed into every noise seed. Without it, `default_rng([seed, 0])` is bit for bit `default_rng(seed)` (numpy
# pads short entropy with zero words), the generator gymnasium envs place their objects with on
# `reset(seed)`: the noise then reused the very draws that placed the FetchPush block and goal.
NOISE_SALT = 0x4E4F4953  # "NOIS"
# Below this a reference std is a (numerically) constant feature: its std is round-off, not a scale of
# variation, so σ × it would be no meaningful noise; such dimensions are left unperturbed (and reported).
MIN_STD = 1e-8
SEEDING = "SeedSequence(entropy=[NOISE_SALT, episode_seed, stream], spawn_key=(crc32(key),)); stream 0 obs, 1 plant"
DISTURBANCE_SEEDING = f"{SEEDING}, 2 action_bias / action_drift"
# imagecorruptions 1.1.2's 15 common corruptions less the two that fail on today's stack: glass_blur (scikit-image
# ≥ 0.19 dropped its `multichannel` argument) and fog (NumPy 2 removed np.float_). Measured at 128² on this machine's
# CPU: 0.2 (pixelate) to 32 ms (zoom_blur) a frame.
CORRUPTIONS = ("gaussian_noise", "shot_noise", "impulse_noise", "defocus_blur", "motion_blur", "zoom_blur", "snow",
               "frost", "brightness", "contrast", "elastic_transform", "pixelate", "jpeg_compression")  # fmt: skip
CAMERA_KINDS = tuple(f"camera_{name}" for name in CORRUPTIONS)  # prefixed: camera_gaussian_noise is not gauss
CORRUPTION_SEVERITIES = (0, 1, 2, 3, 4, 5)  # the library's 1–5; 0 = the clean frame
CORRUPTIONS_INSTALL = (
    "pip install 'lerobot_policy_latentfb[corruptions]' && pip install --no-deps imagecorruptions==1.1.2"
)
# act on the observation the policy sees
OBSERVATION_KINDS = ("gauss", "bias", "hold", "delay", "dropout", *CAMERA_KINDS)
DISTURBANCE_KINDS = ("action_bias", "action_drift")  # added to the executed action: plant disturbances
ACTION_KINDS = ("action_delay", *DISTURBANCE_KINDS)  # act on the action the plant executes
NOISE_KINDS = OBSERVATION_KINDS + ACTION_KINDS
PROBABILITY_KINDS = ("hold", "dropout")  # severity: a probability in [0, 1]
DELAY_KINDS = ("delay", "action_delay")  # severity: a whole number of steps
SEVERITIES = {  # what a kind's severity `scale` means (recorded in every result)
    "gauss": "σ: iid N(0, (σ·std)²) added at every step (std: the reference's, per dimension)",
    "bias": "σ: one N(0, (σ·std)²) offset per episode, added at every step",
    "hold": "p ∈ [0, 1]: per step and key, the probability that the key repeats its previous observed value",
    "delay": "k steps: the observation of step t − k (the episode's first during the first k steps)",
    "dropout": "p ∈ [0, 1]: per step, the probability that each dimension reads its reference mean",
    "action_delay": "k steps: the plant executes the policy's action of step t − k (its first during the first k)",
    "action_bias": "σ: one N(0, (σ·std)²) offset per episode added to the executed action (std: the actions')",
    "action_drift": "σ: a random walk added to the executed action, per-step std σ·std/√T (T: the episode's step "
    "limit), so σ·std at its end",
    **{f"camera_{name}": f"severity 0–5: imagecorruptions' {name} on every camera frame (0: clean)"
       for name in CORRUPTIONS},
}  # fmt: skip
PAPER_SCALES = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3)  # the paper's FetchPush σ sweep (AUC over 0–0.3)
PROBABILITIES = (0.0, 0.1, 0.25, 0.5, 0.75)  # 1 would be a sensor that never updates (hold) or is dead (dropout)
DELAYS = (0, 1, 2, 4, 8)  # steps: 8 is 0.32 s at FetchPush's 25 fps
SEVERITY_GRIDS: dict[str, tuple[float, ...]] = {  # each kind's default sweep (its AUC's range)
    "gauss": PAPER_SCALES,
    "bias": PAPER_SCALES,  # the same σ axis as gauss: a constant vs a white error of the same size
    "hold": PROBABILITIES,
    "delay": DELAYS,
    "dropout": PROBABILITIES,
    "action_delay": DELAYS,
    "action_bias": PAPER_SCALES,  # the σ axis of bias: the same size of offset, on the other side of the loop
    "action_drift": PAPER_SCALES,
    **{kind: CORRUPTION_SEVERITIES for kind in CAMERA_KINDS},
}


def check_noise_kind(kind: str, kinds: Sequence[str] = NOISE_KINDS) -> str:
    """`kind` if it is one of `kinds`, else a LatentFBError listing them."""
    if kind not in kinds:
        raise LatentFBError("noise_kind", f"one of {tuple(kinds)}", repr(kind), f"pass e.g. --noise_kind={kinds[0]}")
    return kind


def check_noise_kinds(kinds: Sequence[str]) -> list[str]:
    """`kinds` as a list, or a LatentFBError: at least one, each known (`check_noise_kind`), none twice."""
    checked = [check_noise_kind(kind) for kind in kinds]
    if not checked or len(set(checked)) != len(checked):
        raise LatentFBError(
            "noise_kind", "one or more distinct kinds", repr(list(kinds)), "pass e.g. --noise_kind=gauss,hold"
        )
    return checked


def parse_noise_kinds(text: str) -> list[str]:
    """The kinds of a comma-separated `--noise_kind` (e.g. "gauss,hold,delay")."""
    return check_noise_kinds([kind.strip() for kind in text.split(",")])


def check_severity(kind: str, value: object, name: str) -> float:
    """`value` as the float severity of `kind` (`SEVERITIES`), or a LatentFBError: a finite number ≥ 0 (× std) for
    gauss and bias, a probability in [0, 1] for `PROBABILITY_KINDS`, a whole number of steps for `DELAY_KINDS`."""
    if kind not in PROBABILITY_KINDS + DELAY_KINDS + CAMERA_KINDS:
        return validate_scale(value, name)
    number = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value) and value >= 0
    if kind in PROBABILITY_KINDS and not (number and value <= 1):
        expected = f"a probability in [0, 1] for noise_kind={kind} ({SEVERITIES[kind]})"
    elif kind in DELAY_KINDS and not (number and value == int(value)):
        expected = f"a whole number of steps ≥ 0 for noise_kind={kind} ({SEVERITIES[kind]})"
    elif kind in CAMERA_KINDS and not (number and value == int(value) and value <= CORRUPTION_SEVERITIES[-1]):
        expected = f"a whole severity in {CORRUPTION_SEVERITIES} for noise_kind={kind}"
    else:
        return float(value)
    raise LatentFBError(name, expected, repr(value), f"omit --noise_scales for {kind}'s grid {SEVERITY_GRIDS[kind]}")


def severity_grid(kind: str, scales: Sequence[float] | None = None) -> list[float]:
    """A sweep's severities: `scales` if given (checked for `kind`), else the kind's `SEVERITY_GRIDS`."""
    check_noise_kind(kind)
    grid = SEVERITY_GRIDS[kind] if scales is None else scales
    return [check_severity(kind, value, f"noise_scales[{i}]") for i, value in enumerate(grid)]


def key_stream(key: str) -> int:
    """A stable id of a feature key (crc32, unlike `hash()` the same in every process)."""
    return zlib.crc32(key.encode())


def noise_generator(episode_seed: int, stream: int, key: str) -> np.random.Generator:
    """The noise generator of one key in one episode: a function of (salt, seed, stream, key) only."""
    sequence = np.random.SeedSequence([NOISE_SALT, episode_seed, stream], spawn_key=(key_stream(key),))
    return np.random.default_rng(sequence)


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

    LeRobot stores them as the state of the `normalizer_processor` step of `policy_preprocessor.json`
    (`loading.saved_normalizers`), whatever the policy type. lerobot-train saves every stat of the dataset there,
    whichever mode (mean/std, min/max, quantiles) the policy normalises with: Diffusion's min/max states have a std.
    """
    path = Path(pretrained_path)
    if not (path / PREPROCESSOR_FILE).is_file():
        raise LatentFBError(
            "policy_path",
            f"a pretrained_model folder with {PREPROCESSOR_FILE}",
            f"no such file in {path}",
            "pass the checkpoint's .../pretrained_model folder",
        )
    stats: dict[str, dict[str, np.ndarray]] = {}
    for _, step_stats in saved_normalizers(path, PREPROCESSOR_FILE):
        for key, key_stats in step_stats.items():
            stats.setdefault(key, {}).update(key_stats)
    return stats


@dataclass(frozen=True)
class ReferenceStats:
    """The stats every compared policy's noise std is read from, and where they came from."""

    source: str  # the folder
    kind: str  # "checkpoint" (normaliser stats) or "dataset" (meta/stats.json)
    stats: dict[str, dict[str, np.ndarray]]


def load_reference_stats(path: str | Path) -> ReferenceStats:
    """Stats of a `pretrained_model` folder (or a lerobot-train output dir) or of a LeRobotDataset root."""
    path = Path(path)
    for candidate in (path, path / LAST_CHECKPOINT):
        if (candidate / PREPROCESSOR_FILE).is_file():
            return ReferenceStats(str(candidate), "checkpoint", load_normalizer_stats(candidate))
    if (path / DATASET_STATS_FILE).is_file():
        return ReferenceStats(str(path), "dataset", load_stats(path))
    raise LatentFBError(
        "reference_stats",
        f"a pretrained_model folder (with {PREPROCESSOR_FILE}) or a LeRobotDataset root (with {DATASET_STATS_FILE})",
        f"neither in {path}",
        "pass --reference_stats=<ckpt>/pretrained_model or the training dataset's --dataset.root",
    )


def noise_stds(stats: dict[str, dict[str, np.ndarray]], keys: Iterable[str], source: str) -> dict[str, np.ndarray]:
    """Per-dimension std of each key, 0 where it is < MIN_STD (or not finite); a LatentFBError names the
    first key without one."""
    stds = {}
    for key in keys:
        if "std" not in stats.get(key, {}):
            raise LatentFBError(
                f"normaliser stats[{key!r}]",
                "a saved per-dimension 'std'",
                f"stats for {sorted(stats)} in {source}",
                # policies of different types compared in one run: the reference may lack another row's input
                "pass --reference_stats= of a checkpoint or dataset with this feature (default: the first "
                "policy's normaliser stats), list a policy that reads it first, or leave it out of --noise_keys",
            )
        std = np.asarray(stats[key]["std"], dtype=np.float32)
        stds[key] = np.where(std >= MIN_STD, std, np.float32(0))  # NaN compares False: unperturbed too
    return stds


def missing_mean(key: str, found: str) -> LatentFBError:
    """The error of a `dropout` key without a reference mean (what a dropped dimension reads)."""
    return LatentFBError(
        f"reference stats[{key!r}]",
        "a per-dimension 'mean' (noise_kind=dropout reads a dropped dimension as it)",
        found,
        "pass --reference_stats= of a checkpoint or dataset with mean/std stats of this key, or leave it out of "
        "--noise_keys",
    )


def noise_means(stats: dict[str, dict[str, np.ndarray]], keys: Iterable[str], source: str) -> dict[str, np.ndarray]:
    """Per-dimension reference mean of each key (float32); a LatentFBError names the first key without one."""
    for key in keys:
        if "mean" not in stats.get(key, {}):
            raise missing_mean(key, f"stats {sorted(stats.get(key, {}))} for it in {source}")
    return {key: np.asarray(stats[key]["mean"], dtype=np.float32) for key in keys}


def unperturbed_dims(stds: dict[str, np.ndarray]) -> dict[str, list[int]]:
    """Per key, the (flat) indices of the dimensions that get no noise (std 0 after `noise_stds`)."""
    return {key: np.flatnonzero(std == 0).tolist() for key, std in sorted(stds.items())}


@dataclass
class _SeededNoise:
    """Per-episode noise generators, one per (sub-env of a vector env, key), reseeded from the episode seeds, and
    the past values that a stale or late signal replays (cleared by the same reseed)."""

    STREAM: ClassVar[int]
    stds: dict[str, np.ndarray]
    scale: float
    _rngs: list[dict[str, np.random.Generator]] = field(default_factory=list, init=False, repr=False)
    _offsets: dict[str, np.ndarray] = field(default_factory=dict, init=False, repr=False)
    _past: dict[str, list[torch.Tensor]] = field(default_factory=dict, init=False, repr=False)

    def reseed(self, episode_seeds: Sequence[int]) -> None:
        """Restart the noise of each batch row from its episode seed (call on every env reset)."""
        self._rngs = [{key: noise_generator(seed, self.STREAM, key) for key in self.stds} for seed in episode_seeds]
        self._offsets, self._past = {}, {}

    def _check_batch(self, value: torch.Tensor) -> None:
        if len(self._rngs) != value.shape[0]:
            raise RuntimeError(f"noise seeded for {len(self._rngs)} episodes, got a batch of {value.shape[0]}")

    def _uniforms(self, key: str, shape: tuple[int, ...], device: torch.device) -> torch.Tensor:
        """(batch, *shape) float64 U[0, 1) draws, row by row from that row's generator of `key`."""
        return torch.from_numpy(np.stack([rngs[key].random(shape) for rngs in self._rngs])).to(device)

    def add(self, key: str, value: torch.Tensor, per_episode: bool = False) -> torch.Tensor:
        """`value` (batch, ...) plus N(0, (scale·std)²) noise drawn row by row from that row's generator
        (`per_episode`, kind bias: the episode's first draw, kept until the next reseed)."""
        self._check_batch(value)
        if per_episode and key in self._offsets:
            draws = self._offsets[key]
        else:
            draws = np.stack([rngs[key].standard_normal(value.shape[1:]) for rngs in self._rngs])
            self._offsets[key] = draws
        noise = torch.from_numpy(draws * (self.scale * self.stds[key])).to(value.dtype)
        return value + noise.to(value.device)

    def delayed(self, key: str, value: torch.Tensor, steps: int) -> torch.Tensor:
        """`value` as it was `steps` calls earlier, the first call's value until then (a FIFO per key; the rows of
        a batch advance together, so this is every row's own FIFO)."""
        self._check_batch(value)
        past = self._past.setdefault(key, [])
        past.append(value.clone())
        if len(past) > steps + 1:
            del past[0]
        return past[0].clone()

    def held(self, key: str, value: torch.Tensor, p: float) -> torch.Tensor:
        """Per row, with probability `p` the previous output instead of `value` (one uniform per row and call; the
        first call after a reseed passes `value`, so holds chain: p = 1 repeats the first value)."""
        self._check_batch(value)
        if key in self._past:
            stale = self._uniforms(key, (), value.device) < p
            value = torch.where(stale.view(-1, *[1] * (value.dim() - 1)), self._past[key][0], value)
        self._past[key] = [value.clone()]
        return value

    def dropped(self, key: str, value: torch.Tensor, p: float, mean: np.ndarray) -> torch.Tensor:
        """Each element of `value` independently replaced by `mean` (broadcast, e.g. a camera's (C, 1, 1)) with
        probability `p` (one uniform per element and call)."""
        self._check_batch(value)
        dropped = self._uniforms(key, tuple(value.shape[1:]), value.device) < p
        return torch.where(dropped, torch.from_numpy(mean).to(value.device, value.dtype), value)


def is_camera(key: str) -> bool:
    """A LeRobot camera key: observation.image or observation.images.<name>."""
    return key == OBS_IMAGE or key.startswith(f"{OBS_IMAGE}s.")


def image_corruption():
    """imagecorruptions' `corrupt`, or a LatentFBError that says how to install it (an optional dependency)."""
    try:
        with warnings.catch_warnings():  # its scipy.ndimage.interpolation and pkg_resources imports warn
            warnings.simplefilter("ignore")
            from imagecorruptions import corrupt
    except ImportError as err:
        raise LatentFBError("noise_kind", "the imagecorruptions library for the camera_* kinds", f"ImportError: {err}",
                            CORRUPTIONS_INSTALL) from err  # fmt: skip
    return corrupt


def corrupt_frames(key: str, frames: torch.Tensor, name: str, severity: int, seeds: Sequence[int]) -> torch.Tensor:
    """Each frame (B, C, H, W) in [0, 1] through imagecorruptions' `name` at `severity` (the frame as the uint8 image
    a camera delivers), the library's numpy draws for row b seeded with `seeds[b]`; the global RNG is restored."""
    channels, height, width = frames.shape[1:]
    if channels not in (1, 3) or min(height, width) < 32:
        raise LatentFBError(f"camera frame {key!r}", "(C, H, W) with C 1 or 3 and H, W ≥ 32 (imagecorruptions')",
                            str(tuple(frames.shape[1:])), "leave this camera out, or render it at ≥ 32²")  # fmt: skip
    corrupt, out = image_corruption(), []
    for frame, seed in zip(frames, seeds, strict=True):
        image = (frame.clamp(0, 1) * 255).round().to(torch.uint8).permute(1, 2, 0).cpu().numpy()
        state = np.random.get_state()
        np.random.seed(seed)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                corrupted = corrupt(image.squeeze(-1) if channels == 1 else image, severity, name)
        finally:
            np.random.set_state(state)
        corrupted = torch.from_numpy(np.array(corrupted)).permute(2, 0, 1)[:channels]  # a writable copy; gray: 1 of 3
        out.append(corrupted.to(frames.dtype) / 255)
    return torch.stack(out).to(frames.device)


@dataclass
class ObservationNoiseStep(ObservationProcessorStep, _SeededNoise):
    """Perturbs the LeRobot observation keys in `stds` by `kind` at severity `scale`; scale 0 leaves them untouched."""

    STREAM: ClassVar[int] = OBS_STREAM
    kind: str = "gauss"  # one of OBSERVATION_KINDS; `scale` is its severity (SEVERITIES)
    means: dict[str, np.ndarray] = field(default_factory=dict)  # per-key reference mean: what dropout reads

    def __post_init__(self):
        check_noise_kind(self.kind, OBSERVATION_KINDS)
        check_severity(self.kind, self.scale, "scale")
        missing = [key for key in self.stds if key not in self.means] if self.kind == "dropout" else []
        if missing:
            raise missing_mean(missing[0], f"means for {sorted(self.means)}")
        if self.kind in CAMERA_KINDS and self.scale > 0 and not (self.stds and all(map(is_camera, self.stds))):
            raise LatentFBError("noise_kind", f"camera inputs for {self.kind} (keys {OBS_IMAGE}*)",
                                f"keys {sorted(self.stds)}", "evaluate a policy that reads a camera, or pick a "
                                "state kind (e.g. gauss)")  # fmt: skip

    def perturb(self, key: str, value: torch.Tensor) -> torch.Tensor:
        """One key's perturbed observation (batch, ...) at this step."""
        if self.kind == "hold":
            return self.held(key, value, self.scale)
        if self.kind == "delay":
            return self.delayed(key, value, int(self.scale))
        if self.kind == "dropout":
            return self.dropped(key, value, self.scale, self.means[key])
        if self.kind in CAMERA_KINDS:
            self._check_batch(value)
            seeds = [int(rngs[key].integers(2**32)) for rngs in self._rngs]  # one per row and step
            return corrupt_frames(key, value, self.kind.removeprefix("camera_"), int(self.scale), seeds)
        noisy = self.add(key, value, per_episode=self.kind == "bias")
        # a camera frame stays an image in [0, 1] (LeRobot's per-channel image std broadcasts over H, W)
        return noisy.clamp(0.0, 1.0) if key.startswith(OBS_IMAGE) else noisy

    def observation(self, observation: dict) -> dict:
        if self.scale == 0:
            return observation
        for key in self.stds:  # each key draws from its own generator: the order does not matter
            observation[key] = self.perturb(key, observation[key])
        return observation

    def transform_features(self, features):
        return features


@dataclass
class ActionNoiseStep(ActionProcessorStep, _SeededNoise):
    """The executed (unnormalised) action: the policy's action `delay` steps earlier (kind action_delay), plus a
    plant disturbance (`disturbance` at severity `disturbance_scale`: action_bias or action_drift), plus seeded
    Gaussian plant noise of std `scale` × the action std; scale 0, delay 0 and disturbance_scale 0 are a no-op."""

    STREAM: ClassVar[int] = ACTION_STREAM
    delay: int = 0  # action_delay's k: the action of k steps earlier (the episode's first during the first k)
    disturbance: str = "action_bias"  # one of DISTURBANCE_KINDS, added at severity disturbance_scale
    disturbance_scale: float = 0.0  # its σ (× the action std)
    _walk_rngs: list[np.random.Generator] = field(default_factory=list, init=False, repr=False)
    _disturbance: np.ndarray | None = field(default=None, init=False, repr=False)
    _episode_length: int = field(default=1, init=False, repr=False)

    def __post_init__(self):
        validate_scale(self.scale, "plant_noise_scale")
        self.delay = int(check_severity("action_delay", self.delay, "action_delay"))
        check_noise_kind(self.disturbance, DISTURBANCE_KINDS)
        self.disturbance_scale = check_severity(self.disturbance, self.disturbance_scale, "scale")
        if self.disturbance_scale > 0 and ACTION not in self.stds:
            raise LatentFBError(f"{self.disturbance} stds", f"the action std (key {ACTION!r})",
                                f"stds for {sorted(self.stds)}", "pass the reference's action std")  # fmt: skip

    def reseed(self, episode_seeds: Sequence[int], episode_length: int = 1) -> None:
        """As `_SeededNoise.reseed`; `episode_length` is the T of action_drift's per-step std σ·std/√T."""
        super().reseed(episode_seeds)
        if isinstance(episode_length, bool) or not isinstance(episode_length, int) or episode_length < 1:
            raise LatentFBError("episode_length", "a whole number of steps ≥ 1 (the env's step limit)",
                                repr(episode_length), "pass the env's _max_episode_steps")  # fmt: skip
        self._walk_rngs = [noise_generator(seed, DISTURBANCE_STREAM, ACTION) for seed in episode_seeds]
        self._disturbance, self._episode_length = None, episode_length

    def disturbed(self, action: torch.Tensor) -> torch.Tensor:
        """`action` plus this step's disturbance per row: the episode's one offset (action_bias) or the random walk
        advanced by one increment (action_drift), from the rows' own DISTURBANCE_STREAM generators."""
        self._check_batch(action)
        std = self.disturbance_scale * self.stds[ACTION]
        if self.disturbance == "action_drift" or self._disturbance is None:
            draws = np.stack([rng.standard_normal(action.shape[1:]) for rng in self._walk_rngs]) * std
            if self.disturbance == "action_drift":  # one more increment of the walk
                previous = 0 if self._disturbance is None else self._disturbance
                draws = previous + draws / math.sqrt(self._episode_length)
            self._disturbance = draws
        return action + torch.from_numpy(self._disturbance).to(action.device, action.dtype)

    def action(self, action: torch.Tensor) -> torch.Tensor:
        if self.delay:
            action = self.delayed(ACTION, action, self.delay)
        if self.disturbance_scale:
            action = self.disturbed(action)
        return action if self.scale == 0 else self.add(ACTION, action)

    def transform_features(self, features):
        return features


def noise_steps(
    kind: str,
    scale: float,
    obs_stds: dict[str, np.ndarray],
    action_stds: dict[str, np.ndarray],
    plant: float,
    means: dict[str, np.ndarray] | None = None,
    cameras: Sequence[str] = (),
) -> tuple[ObservationNoiseStep, ActionNoiseStep]:
    """The processor steps of one sweep arm: `kind` at severity `scale` on its side, and the plant noise (gauss,
    σ = `plant`) on the executed action at every arm. `means`: the reference means of `obs_stds`'s keys (dropout);
    `cameras`: the policy's camera keys, which the camera kinds corrupt (they read no std)."""
    if check_noise_kind(kind) in CAMERA_KINDS:
        unused_stds = {key: np.zeros(1, dtype=np.float32) for key in cameras}
        return ObservationNoiseStep(unused_stds, scale, kind), ActionNoiseStep(action_stds, plant)
    if kind in DISTURBANCE_KINDS:
        return ObservationNoiseStep(obs_stds, 0.0), ActionNoiseStep(action_stds, plant, disturbance=kind,
                                                                     disturbance_scale=scale)  # fmt: skip
    if kind in ACTION_KINDS:
        delay = int(check_severity(kind, scale, "scale"))
        return ObservationNoiseStep(obs_stds, 0.0), ActionNoiseStep(action_stds, plant, delay=delay)
    return ObservationNoiseStep(obs_stds, scale, kind, means or {}), ActionNoiseStep(action_stds, plant)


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

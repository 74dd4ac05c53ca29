"""Synthetic single-stroke letters: an offline stand-in for the robot writing task (§IV-E).

Each sample is a stroke of the letter plant (`envs/letter_plant.py`: waypoints, the switching goal-directed
pen controller, pen heights): state = pen position (x, y, z), action = the displacement to the next state,
task = the letter. Every sample varies in size, aspect, slant, waypoints, gain and action noise.

Task conditioning: the paper selects the letter with "a character embedding token" (§IV-E). Here every
frame also stores `observation.environment_state` = the one-hot of the letter over the 20 UCI letters
(`LETTERS` order), so a state-only policy, which concatenates observation.state ⊕
observation.environment_state, knows which letter to write. The UCI loader writes the same feature.
"""

from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from tqdm import tqdm

from lerobot_latentfb.datasets.writer import state_action_features, write_frames
from lerobot_latentfb.envs.letter_plant import (
    FPS,
    GAIN,
    LETTERS,
    WAYPOINTS,
    check_letters,
    one_hot,
    stroke_targets,
    write_stroke,
)
from lerobot_latentfb.errors import LatentFBError


def letter_features(state_dim: int = 3, action_dim: int = 3) -> dict[str, dict]:
    """Dataset features: pen state, displacement action and the one-hot letter (`observation.environment_state`)."""
    features = state_action_features(state_dim, action_dim)
    features[OBS_ENV_STATE] = {"dtype": "float32", "shape": (len(LETTERS),), "names": [f"letter_{c}" for c in LETTERS]}
    return features


def write_letter_episodes(
    root: str | Path, repo_id: str, fps: int, episodes: Iterable[tuple[np.ndarray, np.ndarray, str]]
) -> LeRobotDataset:
    """Episodes of (states (T, 3), actions (T, 3), letter), plus every frame's one-hot letter."""
    frames = (
        ({OBS_STATE: states, OBS_ENV_STATE: np.tile(one_hot(letter), (len(states), 1)), ACTION: actions}, letter)
        for states, actions, letter in episodes
    )
    return write_frames(root, repo_id, fps, letter_features(), frames)


def sample_waypoints(letter: str, rng: np.random.Generator) -> np.ndarray:
    """The letter's waypoints (K, 2) with random size, aspect, slant and jitter, shifted to start at 0."""
    points = np.array(WAYPOINTS[letter])
    size = rng.uniform(0.85, 1.15)
    aspect = rng.uniform(0.85, 1.15)
    slant = rng.uniform(-0.15, 0.15)
    points = points + 0.02 * rng.standard_normal(points.shape)
    points = size * np.stack([aspect * points[:, 0] + slant * points[:, 1], points[:, 1]], axis=1)
    return points - points[0]


def letter_episode(letter: str, rng: np.random.Generator, action_noise: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
    """One sample of `letter`: pen down at (0, 0), the stroke on the paper, pen up, stop."""
    check_letters([letter])
    xy = sample_waypoints(letter, rng)
    return write_stroke(stroke_targets(xy), GAIN * rng.uniform(0.8, 1.2), rng, action_noise)


def episodes(
    letters: Sequence[str] | None = None, n_per_letter: int = 10, seed: int = 0
) -> Iterator[tuple[np.ndarray, np.ndarray, str]]:
    """(states, actions, letter) for `write_letter_episodes`, letters interleaved."""
    letters = check_letters(letters)
    if n_per_letter < 1:
        raise LatentFBError("n_per_letter", "an integer ≥ 1", repr(n_per_letter), "pass e.g. 10")
    rng = np.random.default_rng(seed)
    for _ in range(n_per_letter):
        for letter in letters:
            yield (*letter_episode(letter, rng), letter)


def write_letters_dataset(
    root: str | Path,
    repo_id: str = "local/letters",
    letters: Sequence[str] | None = None,
    n_per_letter: int = 10,
    seed: int = 0,
    fps: int = FPS,
    progress: bool = True,
) -> LeRobotDataset:
    """A LeRobotDataset of synthetic letters at `root` (which must not exist yet)."""
    total = len(check_letters(letters)) * n_per_letter
    stream = tqdm(episodes(letters, n_per_letter, seed), "writing letters", total, disable=not progress)
    return write_letter_episodes(root, repo_id, fps, stream)

"""The letter plant of the writing task (§IV-E): letter templates and the pen they are written with.

Each letter is a pen stroke through per-letter waypoints, written by a switching goal-directed controller like
the one the paper's model should discover: pen down at the start point, one proportional segment
u = k (w_i − x) (clipped to a top speed) per waypoint w_i, pen up, then stop. State = pen position (x, y, z) with
z the pen height (PEN_DOWN on the paper, PEN_UP lifted); action = the displacement to the next state, so the
plant is x_{t+1} = x_t + u_t. As in the Character Trajectories data, strokes start at (0, 0).

The task token: the one-hot of the letter over the 20 UCI letters (`LETTERS` order), which the writing env
observes and the letter datasets store as `observation.environment_state`.

It lives with the envs because the writing env is built on it (`template_episode` defines an episode); the
synthetic letter datasets (`datasets/letters.py`) sample varied strokes from it, so the import arrow points
from datasets to envs, as for the scripted experts.
"""

from collections.abc import Sequence

import numpy as np

from lerobot_latentfb.errors import LatentFBError

# The 20 single-stroke letters of the UCI Character Trajectories set; x-height 1, ascenders to 2,
# descenders to −1. Retraced stems (h, m, n, ...) go down and back up the same line, as one stroke.
WAYPOINTS: dict[str, list[tuple[float, float]]] = {
    "a": [(0.8, 0.8), (0.4, 1.0), (0.0, 0.6), (0.1, 0.1), (0.5, 0.0), (0.8, 0.4), (0.8, 1.0), (0.8, 0.0)],
    "b": [(0.0, 2.0), (0.0, 0.0), (0.0, 0.6), (0.4, 1.0), (0.9, 0.6), (0.8, 0.1), (0.4, 0.0), (0.0, 0.2)],
    "c": [(0.9, 0.8), (0.5, 1.0), (0.1, 0.7), (0.1, 0.3), (0.5, 0.0), (0.9, 0.2)],
    "d": [(0.9, 0.8), (0.5, 1.0), (0.1, 0.6), (0.2, 0.1), (0.6, 0.0), (0.9, 0.4), (0.9, 2.0), (0.9, 0.0)],
    "e": [(0.1, 0.5), (0.9, 0.5), (0.8, 0.9), (0.4, 1.0), (0.1, 0.6), (0.2, 0.1), (0.6, 0.0), (0.9, 0.2)],
    "g": [(0.9, 0.8), (0.5, 1.0), (0.1, 0.6), (0.3, 0.2), (0.7, 0.3), (0.9, 1.0), (0.9, -0.6), (0.5, -1.0),
          (0.1, -0.7)],
    "h": [(0.0, 2.0), (0.0, 0.0), (0.0, 0.7), (0.4, 1.0), (0.8, 0.8), (0.9, 0.0)],
    "l": [(0.3, 2.0), (0.2, 0.2), (0.4, 0.0), (0.6, 0.1)],
    "m": [(0.0, 1.0), (0.0, 0.0), (0.0, 0.8), (0.3, 1.0), (0.5, 0.8), (0.5, 0.0), (0.5, 0.8), (0.8, 1.0),
          (1.0, 0.8), (1.0, 0.0)],
    "n": [(0.0, 1.0), (0.0, 0.0), (0.0, 0.7), (0.4, 1.0), (0.8, 0.8), (0.9, 0.0)],
    "o": [(0.5, 1.0), (0.1, 0.7), (0.1, 0.3), (0.5, 0.0), (0.9, 0.3), (0.9, 0.7), (0.5, 1.0)],
    "p": [(0.0, 1.0), (0.0, -1.0), (0.0, 0.6), (0.4, 1.0), (0.9, 0.7), (0.8, 0.1), (0.4, 0.0), (0.0, 0.2)],
    "q": [(0.9, 0.8), (0.5, 1.0), (0.1, 0.6), (0.2, 0.1), (0.6, 0.0), (0.9, 0.4), (0.9, 1.0), (0.9, -1.0),
          (1.1, -0.8)],
    "r": [(0.0, 1.0), (0.0, 0.0), (0.0, 0.7), (0.4, 1.0), (0.8, 0.9)],
    "s": [(0.9, 0.9), (0.5, 1.0), (0.1, 0.8), (0.2, 0.55), (0.8, 0.45), (0.9, 0.2), (0.5, 0.0), (0.1, 0.1)],
    "u": [(0.0, 1.0), (0.0, 0.2), (0.3, 0.0), (0.7, 0.1), (1.0, 0.5), (1.0, 1.0), (1.0, 0.0)],
    "v": [(0.0, 1.0), (0.5, 0.0), (1.0, 1.0)],
    "w": [(0.0, 1.0), (0.25, 0.0), (0.5, 0.7), (0.75, 0.0), (1.0, 1.0)],
    "y": [(0.0, 1.0), (0.45, 0.1), (1.0, 1.0), (0.4, -0.6), (0.1, -1.0)],
    "z": [(0.0, 1.0), (1.0, 1.0), (0.0, 0.0), (1.0, 0.0)],
}  # fmt: skip
LETTERS = tuple(WAYPOINTS)  # the one-hot order of observation.environment_state (UCI `consts.key` order)

PEN_DOWN, PEN_UP = 0.0, 0.3  # pen heights z: on the paper, lifted
GAIN = 0.4  # fraction of the distance to the current waypoint covered per step
MAX_STEP = 0.12  # top pen speed (units per step)
TOLERANCE = 0.05  # switch to the next waypoint when this close
HOLD_STEPS = 5  # zero-displacement steps at the end: the "stop" skill
MAX_SEGMENT_STEPS = 100  # safety cap per waypoint
FPS = 20
START = np.array([0.0, 0.0, PEN_UP])  # every stroke starts lifted above (0, 0)


def check_letters(letters: Sequence[str] | None) -> list[str]:
    """The letters to generate (all 20 by default); an unknown letter raises a LatentFBError."""
    letters = list(WAYPOINTS) if letters is None else list(letters)
    unknown = [c for c in letters if c not in WAYPOINTS]
    if not letters or unknown:
        raise LatentFBError(
            "letters",
            f"a non-empty list of single-stroke letters from {''.join(WAYPOINTS)}",
            f"unknown {unknown}" if unknown else "an empty list",
            "pick letters the generator knows, e.g. --letters='[a,o,z]'",
        )
    return letters


def one_hot(letter: str) -> np.ndarray:
    """The task token of `letter`: (20,) float32, 1 at its index in `LETTERS`."""
    if letter not in LETTERS:
        raise LatentFBError(
            "letter", f"one of the 20 single-stroke letters {''.join(LETTERS)}", repr(letter), "pick one of those"
        )
    token = np.zeros(len(LETTERS), dtype=np.float32)
    token[LETTERS.index(letter)] = 1.0
    return token


def write_stroke(
    targets: np.ndarray, gain: float, rng: np.random.Generator | None, action_noise: float
) -> tuple[np.ndarray, np.ndarray]:
    """Drive the pen from `START` through `targets` (K, 3), then hold still: states, actions (T, 3)."""
    x = START.copy()
    states, actions = [], []
    for target in targets:
        for _ in range(MAX_SEGMENT_STEPS):
            if np.linalg.norm(target - x) < TOLERANCE:
                break
            u = gain * (target - x)
            u *= min(1.0, MAX_STEP / np.linalg.norm(u))
            if action_noise > 0:
                u += action_noise * rng.standard_normal(3)
            states.append(x.copy())
            actions.append(u)
            x = x + u
    for _ in range(HOLD_STEPS):
        states.append(x.copy())
        actions.append(np.zeros(3))
    return np.array(states), np.array(actions)


def template_episode(letter: str) -> tuple[np.ndarray, np.ndarray]:
    """The letter's noise-free template: canonical waypoints, nominal gain, no action noise (states,
    actions (T, 3)). Its end point x_{T−1} + u_{T−1} and length T define the writing env's episode."""
    check_letters([letter])
    xy = np.array(WAYPOINTS[letter])
    return write_stroke(stroke_targets(xy - xy[0]), GAIN, None, 0.0)


def stroke_targets(xy: np.ndarray) -> np.ndarray:
    """Pen targets (K + 1, 3): every waypoint on the paper, then lift at the last one."""
    stroke = np.concatenate([xy, np.full((len(xy), 1), PEN_DOWN)], axis=1)
    return np.concatenate([stroke, [[*xy[-1], PEN_UP]]])

"""A known switching linear feedback system: the ground truth the latentfb model should recover.

A 2-D point first runs skill 0, u = k (g0 − x), toward g0 = (1, 0); once x₀ ≥ 0.8 it switches to
skill 1, u = k (g1 − x), toward g1 = (1, 1), and settles there. The skill is a function of the state,
as the paper's switcher p(δ|z) assumes.
"""

import numpy as np

GOALS = np.array([[1.0, 0.0], [1.0, 1.0]])
SWITCH_X = 0.8  # x₀ threshold between the two skills
GAIN = 0.3  # k: fraction of the goal error closed per step


def true_skill(states: np.ndarray) -> np.ndarray:
    return (states[..., 0] >= SWITCH_X).astype(np.int64)


def rollout(rng: np.random.Generator, steps: int, action_noise: float) -> tuple[np.ndarray, np.ndarray]:
    """One episode from a random start in [−1, 0]²: states (T, 2) and actions (T, 2)."""
    x = rng.uniform(-1.0, 0.0, size=2)
    states, actions = [], []
    for _ in range(steps):
        u = GAIN * (GOALS[true_skill(x)] - x) + action_noise * rng.standard_normal(2)
        states.append(x.copy())
        actions.append(u)
        x = x + u
    return np.array(states), np.array(actions)


def episodes(n_episodes: int, steps: int = 30, action_noise: float = 0.01, seed: int = 0):
    """Yields (states, actions, task) for `datasets.writer.write_episodes`."""
    rng = np.random.default_rng(seed)
    for _ in range(n_episodes):
        states, actions = rollout(rng, steps, action_noise)
        yield states, actions, "reach g0 then g1"

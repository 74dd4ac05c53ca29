"""Observation histories for the `n_obs_steps` > 1 (LSTM) backbone, built from flat frame tables."""

import numpy as np


def history_indices(episode_index: np.ndarray, n_steps: int) -> np.ndarray:
    """(N, n_steps) row indices of each frame's last n_steps frames, oldest first, for rows sorted by
    (episode, frame); before an episode's start the first frame repeats (as LeRobot pads histories)."""
    rows = np.arange(len(episode_index))
    first = np.searchsorted(episode_index, episode_index, side="left")  # the row where each episode starts
    window = rows[:, None] - np.arange(n_steps - 1, -1, -1)[None, :]
    return np.maximum(window, first[:, None])

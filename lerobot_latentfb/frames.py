"""A LeRobotDataset's frames as flat tables, for training in memory and for encoding episodes: the (episode,
frame) order, the columns in that order, and the observation windows of the `n_obs_steps` > 1 (LSTM) backbone and of
the PI controller's integral (`config.window_steps`)."""

from collections.abc import Callable

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.errors import LatentFBError


def history_indices(episode_index: np.ndarray, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, n_steps) row indices of each frame's last n_steps frames, oldest first, for rows sorted by
    (episode, frame), and where each is padding: before an episode's start the first frame repeats and is marked
    (as LeRobot pads delta-timestamp windows and marks them in `<key>_is_pad`)."""
    rows = np.arange(len(episode_index))
    first = np.searchsorted(episode_index, episode_index, side="left")[:, None]  # the row where each episode starts
    window = rows[:, None] - np.arange(n_steps - 1, -1, -1)[None, :]
    return np.maximum(window, first), window < first


def windowed(columns: dict, episode_index: np.ndarray, n_steps: int, take: Callable) -> dict:
    """Each observation column as its (N, n_steps, ...) windows (`take(column, indices)`), with its `<key>_is_pad`
    mask; the action (and any other column) stays per frame."""
    indices, pad = history_indices(episode_index, n_steps)
    out = {}
    for key, value in columns.items():
        if key.startswith("observation."):
            out[key], out[f"{key}_is_pad"] = take(value, indices), pad
        else:
            out[key] = value
    return out


def numpy_columns(dataset: LeRobotDataset, keys: list[str]) -> dict[str, np.ndarray]:
    """The non-image `keys` columns, in the dataset's row order, in one read of its Arrow table (a column read in
    torch format converts row by row: seconds for a few thousand frames)."""
    return dataset.hf_dataset.with_format("numpy", columns=keys)[:]


def frame_order(dataset: LeRobotDataset) -> tuple[np.ndarray, np.ndarray]:
    """(order, episode index per row): the permutation that sorts the frames by (episode, frame)."""
    index = numpy_columns(dataset, ["episode_index", "frame_index"])
    return np.lexsort((index["frame_index"], index["episode_index"])), index["episode_index"]


def frame_columns(dataset: LeRobotDataset, keys: list[str]) -> dict[str, torch.Tensor]:
    """The `keys` columns of every frame in (episode, frame) order, float: images decoded to (C, H, W) in [0, 1] as
    policies get them. Video features are refused (they are decoded per batch by lerobot-train, not held here)."""
    order = frame_order(dataset)[0]
    videos = [k for k in keys if dataset.meta.features[k]["dtype"] == "video"]
    if videos:
        raise LatentFBError(videos[0], "state or image features (frames held in memory)", "a video feature",
                            "train on this dataset with lerobot-train, which decodes videos per batch")  # fmt: skip
    images = [k for k in keys if dataset.meta.features[k]["dtype"] == "image"]
    vectors = numpy_columns(dataset, [k for k in keys if k not in images])
    out = {k: torch.from_numpy(np.asarray(v)[order]).float() for k, v in vectors.items()}
    if images:  # the torch format decodes images to uint8 (C, H, W); policies get [0, 1]
        columns = dataset.hf_dataset.with_format("torch")
        out |= {k: torch.stack(list(columns[k]))[order].float() / 255 for k in images}
    return {k: out[k] for k in keys}

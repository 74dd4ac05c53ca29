"""Write episodes of per-frame arrays as a local LeRobotDataset (offline, no videos).

The one writer behind expert collection, the switching system, the synthetic letters and the UCI loader.
"""

from collections.abc import Iterable
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from tqdm import tqdm

from lerobot_latentfb.errors import LatentFBError


def state_action_features(state_dim: int, action_dim: int) -> dict[str, dict]:
    return {
        "observation.state": {
            "dtype": "float32",
            "shape": (state_dim,),
            "names": [f"s{i}" for i in range(state_dim)],
        },
        "action": {"dtype": "float32", "shape": (action_dim,), "names": [f"a{i}" for i in range(action_dim)]},
    }


def check_new_root(root: str | Path) -> Path:
    """LeRobotDataset.create needs a folder that does not exist yet."""
    root = Path(root)
    if root.exists():
        raise LatentFBError("root", "a folder that does not exist yet", f"existing {root}", "pick a new --root")
    return root


def write_frames(
    root: str | Path,
    repo_id: str,
    fps: int,
    features: dict[str, dict],
    episodes: Iterable[tuple[dict[str, np.ndarray], str]],
    progress: bool = False,
) -> LeRobotDataset:
    """Each episode is ({feature key: (T, ...) array}, task text). `root` must not exist yet.

    Vectors are stored as float32; camera frames (dtype "image") stay uint8 HWC, as LeRobot's image writer wants.
    """
    root = check_new_root(root)
    images = {k for k, f in features.items() if f["dtype"] == "image"}
    dataset = None
    try:
        for frames, task in tqdm(episodes, desc="writing episodes", disable=not progress):
            if dataset is None:
                dataset = LeRobotDataset.create(repo_id, fps, features, root=root, use_videos=False)
            for t in range(len(next(iter(frames.values())))):
                row = {k: v[t] if k in images else v[t].astype(np.float32) for k, v in frames.items()}
                dataset.add_frame({**row, "task": task})
            dataset.save_episode()
    finally:
        if dataset is not None:
            dataset.finalize()
    if dataset is None:
        raise LatentFBError("episodes", "at least one episode", "none", "generate or collect episodes first")
    return dataset


def write_episodes(
    root: str | Path,
    repo_id: str,
    fps: int,
    episodes: Iterable[tuple[np.ndarray, np.ndarray, str]],
) -> LeRobotDataset:
    """Each episode is (states (T, D), actions (T, A), task text), under generic feature names."""
    episodes = list(episodes)
    if not episodes:
        raise LatentFBError("episodes", "at least one episode", "none", "generate or collect episodes first")
    features = state_action_features(episodes[0][0].shape[1], episodes[0][1].shape[1])
    frames = (({"observation.state": s, "action": a}, task) for s, a, task in episodes)
    return write_frames(root, repo_id, fps, features, frames)

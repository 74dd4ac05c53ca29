"""Write episodes of (state, action) arrays as a local LeRobotDataset (offline, no videos)."""

from collections.abc import Iterable
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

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


def write_episodes(
    root: str | Path,
    repo_id: str,
    fps: int,
    episodes: Iterable[tuple[np.ndarray, np.ndarray, str]],
) -> LeRobotDataset:
    """Each episode is (states (T, D), actions (T, A), task text). `root` must not exist yet."""
    root = Path(root)
    if root.exists():
        raise LatentFBError(
            "root",
            "a path that does not exist yet",
            f"existing {root}",
            "pass a new --root (LeRobotDataset.create refuses to overwrite)",
        )
    dataset = None
    for states, actions, task in episodes:
        if dataset is None:
            features = state_action_features(states.shape[1], actions.shape[1])
            dataset = LeRobotDataset.create(repo_id, fps, features, root=root, use_videos=False)
        for state, action in zip(states, actions, strict=True):
            dataset.add_frame(
                {
                    "observation.state": state.astype(np.float32),
                    "action": action.astype(np.float32),
                    "task": task,
                }
            )
        dataset.save_episode()
    if dataset is None:
        raise LatentFBError("episodes", "at least one episode", "none", "generate or collect episodes first")
    dataset.finalize()
    return dataset

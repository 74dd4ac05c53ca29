"""Run a saved skill policy over a LeRobotDataset: per episode, latent states z_t and active skills c_t.

Shared by `latentfb-skills` and `latentfb-stability`. Skills come from the posterior q(δ|z,u) (the
segmentation of a demonstration, §III-B.3) or the prior p(δ|z) (what Algorithm 1 would execute).
"""

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_STATE
from tqdm import tqdm

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.loading import LoadedPolicy
from lerobot_latentfb.evaluation.noise import load_normalizer_stats
from lerobot_latentfb.frames import frame_columns, frame_order, numpy_columns, windowed

SOURCES = ("posterior", "prior")


@dataclass
class EpisodeLatents:
    """One episode as the policy sees it."""

    episode_index: int
    task: str
    states: np.ndarray  # (T, D) raw observation vector (the policy's state keys, concatenated)
    actions: np.ndarray  # (T, A) normalised actions: the units the gains K_c act in
    z: np.ndarray  # (T, S) latent states (encoder mean unless the policy samples latents)
    skills: np.ndarray  # (T,) active skill per step (argmax of the chosen source)


def check_source(source: str) -> str:
    if source not in SOURCES:
        raise LatentFBError(
            "source", f"one of {SOURCES}", repr(source), "pass --source=posterior (demos) or --source=prior"
        )
    return source


def load_dataset(repo_id: str, root: str | Path | None, episodes: list[int] | None) -> LeRobotDataset:
    try:
        return LeRobotDataset(repo_id, root=root, episodes=episodes)
    except (FileNotFoundError, ValueError) as err:
        raise LatentFBError(
            "dataset", "a local LeRobotDataset", f"{repo_id} at {root}: {err}", "check --dataset.repo_id/root"
        ) from None


def check_features(config: LatentFBConfig, dataset: LeRobotDataset) -> None:
    """The dataset has the policy's inputs and action with the same shapes."""
    wanted = {k: tuple(config.input_features[k].shape) for k in config.state_keys}
    wanted[ACTION] = (config.action_dim,)
    found = {k: tuple(dataset.features[k]["shape"]) for k in wanted if k in dataset.features}
    cameras = [k for k in config.image_keys if k not in dataset.features]
    if found != wanted or cameras:
        raise LatentFBError(
            "dataset.features",
            f"the policy's features {wanted} and its cameras {config.image_keys}",
            f"{found} (dataset keys {sorted(dataset.features)})",
            "analyse the policy on the kind of dataset it was trained on",
        )


@dataclass
class DatasetFrames:
    """Every frame of a dataset in (episode, frame) order, as read for one policy."""

    columns: dict[str, np.ndarray]  # the policy's state keys, cameras and the action, raw
    episode_index: np.ndarray  # (N,)
    task_index: np.ndarray  # (N,)
    tasks: dict[int, str]  # task index → task string


def read_frames(config: LatentFBConfig, dataset: LeRobotDataset) -> DatasetFrames:
    """The frames `config`'s policy reads from `dataset` (checked against its features)."""
    check_features(config, dataset)
    keys = [*config.state_keys, *config.image_keys, ACTION]
    columns = {key: value.numpy() for key, value in frame_columns(dataset, keys).items()}
    order, episode_index = frame_order(dataset)
    task_index = numpy_columns(dataset, ["task_index"])["task_index"][order]
    tasks = {int(i): str(t) for t, i in zip(dataset.meta.tasks.index, dataset.meta.tasks["task_index"], strict=True)}
    return DatasetFrames(columns, episode_index[order], task_index, tasks)


def preprocessed_batches(
    checkpoint: LoadedPolicy, frames: DatasetFrames, batch_size: int = 1024, desc: str = "", progress: bool = False
) -> Iterator[dict]:
    """`frames` in batches as the policy gets them: through the checkpoint's own preprocessor (normalised), with each
    frame's window for a history (or PI) policy and each frame's task string for a task-conditioned one."""
    config = checkpoint.policy.config
    inputs = frames.columns
    if config.window_steps > 1:  # a history (or PI) policy reads each frame with its window's predecessors
        inputs = windowed(frames.columns, frames.episode_index, config.window_steps, lambda v, i: v[i])
    for start in tqdm(range(0, len(frames.episode_index), batch_size), desc=desc, disable=not progress):
        batch = {key: torch.from_numpy(value[start : start + batch_size]) for key, value in inputs.items()}
        if config.uses_task:
            batch["task"] = [frames.tasks[int(i)] for i in frames.task_index[start : start + batch_size]]
        yield checkpoint.preprocessor(batch)


def encode_episodes(
    checkpoint: LoadedPolicy,
    dataset: LeRobotDataset,
    source: str = "posterior",
    batch_size: int = 1024,
    progress: bool = True,
) -> list[EpisodeLatents]:
    """Preprocess every frame with the checkpoint's own normaliser and infer z and the skill."""
    source = check_source(source)
    policy, config = checkpoint.policy, checkpoint.policy.config
    frames = read_frames(config, dataset)
    z, skills, actions = [], [], []
    for batch in preprocessed_batches(checkpoint, frames, batch_size, f"inferring skills ({source})", progress):
        inference = policy.infer_skills(batch, use_actions=source == "posterior")
        z.append(inference.z.cpu().numpy())
        skills.append(inference.skill.cpu().numpy())
        actions.append(batch[ACTION].cpu().numpy())
    z, skills, actions = np.concatenate(z), np.concatenate(skills), np.concatenate(actions)

    states = np.concatenate([frames.columns[k] for k in config.state_keys], axis=1)
    episodes = []
    for e in np.unique(frames.episode_index):
        rows = np.flatnonzero(frames.episode_index == e)
        episodes.append(
            EpisodeLatents(
                episode_index=int(e),
                task=frames.tasks[int(frames.task_index[rows[0]])],
                states=states[rows],
                actions=actions[rows],
                z=z[rows],
                skills=skills[rows].astype(np.int64),
            )
        )
    return episodes


def state_names(config: LatentFBConfig, dataset: LeRobotDataset) -> list[str]:
    """Per-dimension names of the concatenated observation vector (dataset names, else key_i)."""
    names = []
    for key in config.state_keys:
        feature = dataset.features[key]
        given = feature.get("names")
        names += (
            list(given)
            if isinstance(given, list) and len(given) == feature["shape"][0]
            else [f"{key}_{i}" for i in range(feature["shape"][0])]
        )
    return names


@torch.no_grad()
def decoded_goals(loaded: LoadedPolicy, key: str = OBS_STATE) -> np.ndarray | None:
    """Every skill's goal g_c decoded to the observation `key`, (C, D): f_dec(g_c)'s first D dimensions (the state's
    come first in the decoded observation), unnormalised with the checkpoint's stats of `key`. None for the heads
    without goals and a decoder (mdn_fb, mdn)."""
    head = loaded.policy.acting.head
    if not (hasattr(head, "decoder") and hasattr(head, "goals")):
        return None
    stats = load_normalizer_stats(loaded.path)[key]
    return head.decoder(head.goals)[:, : len(stats["std"])].numpy() * stats["std"] + stats["mean"]

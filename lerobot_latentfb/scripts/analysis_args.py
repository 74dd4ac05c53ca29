"""Flags shared by the analysis commands (`latentfb-skills`, `latentfb-stability`)."""

from dataclasses import dataclass
from pathlib import Path


@dataclass
class PolicyArgs:
    """`--policy.path`: a pretrained_model folder or a lerobot-train output_dir (its last checkpoint)."""

    path: Path
    device: str | None = None  # override the checkpoint's device, e.g. cpu


@dataclass
class DatasetArgs:
    """`--dataset.repo_id`, `--dataset.root` (local folder), `--dataset.episodes='[0,1]'` (default: all)."""

    repo_id: str
    root: Path | None = None
    episodes: list[int] | None = None

"""`latentfb-writing-data`: a LeRobotDataset for the robot writing task (§IV-E).

    latentfb-writing-data --source=letters --root=data/letters --n_per_letter=50
    latentfb-writing-data --source=uci --mat_path=mixoutALL_shifted.mat --root=data/characters --stride=4

`letters`: synthetic single-stroke letters (datasets/letters.py); `uci`: the UCI Character Trajectories
file (datasets/character_trajectories.py). State = pen position (3-D), action = displacement, task = the
letter. Train on it with `lerobot-train --dataset.repo_id=<repo_id> --dataset.root=<root> ...`.
"""

import sys
from dataclasses import dataclass
from pathlib import Path

import datasets

from lerobot_latentfb.datasets.character_trajectories import write_character_dataset
from lerobot_latentfb.datasets.letters import write_letters_dataset
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.scripts.cli import guarded, parse

SOURCES = ("letters", "uci")


@dataclass
class WritingDataConfig:
    """Flags of `latentfb-writing-data`."""

    root: Path  # dataset folder to create (must not exist)
    source: str = "letters"  # letters (synthetic) | uci (needs --mat_path)
    repo_id: str = "local/letters"
    letters: list[str] | None = None  # default: all 20 single-stroke letters (letters) / all in the file (uci)
    # letters only
    n_per_letter: int = 50
    seed: int = 0
    # uci only
    mat_path: Path | None = None  # mixoutALL_shifted.mat
    stride: int = 1  # keep every stride-th pen position (200 Hz / stride)
    max_per_letter: int | None = None
    progress: bool = True

    def __post_init__(self):
        if self.source not in SOURCES:
            raise LatentFBError("source", f"one of {SOURCES}", repr(self.source), "pass --source=letters")
        if self.source == "uci" and self.mat_path is None:
            raise LatentFBError(
                "mat_path", "the UCI file for --source=uci", "none", "pass --mat_path=mixoutALL_shifted.mat"
            )


def run(cfg: WritingDataConfig) -> Path:
    if cfg.source == "letters":
        dataset = write_letters_dataset(
            cfg.root, cfg.repo_id, cfg.letters, cfg.n_per_letter, cfg.seed, progress=cfg.progress
        )
    else:
        dataset = write_character_dataset(
            cfg.mat_path, cfg.root, cfg.repo_id, cfg.letters, cfg.stride, cfg.max_per_letter, cfg.progress
        )
    print(f"wrote {dataset.num_episodes} episodes, {dataset.num_frames} frames, {dataset.fps} fps: {cfg.root}")
    return cfg.root


def main(argv: list[str] | None = None) -> None:
    datasets.disable_progress_bars()  # HF datasets prints one "Map" bar per saved episode
    guarded(lambda: run(parse(WritingDataConfig, sys.argv[1:] if argv is None else argv)))


if __name__ == "__main__":
    main()

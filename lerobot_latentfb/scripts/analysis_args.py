"""Flags shared by the analysis commands (`latentfb-skills`, `latentfb-stability`) and their parser."""

from dataclasses import dataclass
from pathlib import Path

import draccus

from lerobot_latentfb.errors import LatentFBError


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


def parse[T](config_class: type[T], args: list[str]) -> T:
    """draccus parse that re-raises a LatentFBError from a config's __post_init__ as it is (draccus would
    wrap it in a DecodingError and hide the fix)."""
    try:
        return draccus.parse(config_class, args=args)
    except draccus.utils.DecodingError as err:
        cause = err.__cause__ or err.__context__
        while cause is not None and not isinstance(cause, LatentFBError):
            cause = cause.__cause__ or cause.__context__
        if cause is None:
            raise
        raise cause from None

"""Closed-loop checkpoint selection: every saved checkpoint of one or more training runs scored in closed loop on
the same tuning episodes, the best one kept.

Why it exists: on FetchPush the held-out action error does not rank LatentFB checkpoints (a seed whose robustness
AUC collapsed had the action error of a good one), while the checkpoint with the best closed-loop AUC on separate
episodes has had the smallest training-seed spread of every option measured (README, issue 17). The benchmarks
(`benchmarks.jobs.closed_loop_selection`) and `latentfb-select` both list candidates and choose with this module.
"""

from pathlib import Path
from typing import Any

import numpy as np

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.loading import CONFIG_FILE  # what makes a folder a loadable pretrained_model

LEROBOT_CHECKPOINTS = "checkpoints"  # lerobot-train: <output_dir>/checkpoints/<step, zero-padded>/pretrained_model
SNAPSHOTS = "snapshots"  # training.train_in_memory(snapshot_every > 0): <output_dir>/snapshots/step_<n>


def run_checkpoints(run_dir: Path, flag: str = "policy_paths") -> list[tuple[int, Path]]:
    """(step, pretrained_model folder) of every checkpoint a training run saved, by step: lerobot-train's
    `checkpoints/<step>/pretrained_model` (its `last` link is the same checkpoint again and is skipped) or the
    project trainer's `snapshots/step_<n>`. `flag` names the option the run came from, for the error message."""
    run_dir = Path(run_dir)
    found = []
    if (run_dir / LEROBOT_CHECKPOINTS).is_dir():
        found = [(int(p.name), p / "pretrained_model") for p in (run_dir / LEROBOT_CHECKPOINTS).iterdir()
                 if p.name.isdigit() and (p / "pretrained_model" / CONFIG_FILE).is_file()]  # fmt: skip
    elif (run_dir / SNAPSHOTS).is_dir():
        found = [(int(p.name.removeprefix("step_")), p) for p in (run_dir / SNAPSHOTS).glob("step_*")
                 if (p / CONFIG_FILE).is_file()]  # fmt: skip
    if not found:
        raise LatentFBError(
            flag,
            f"a training run folder with saved checkpoints ({LEROBOT_CHECKPOINTS}/<step>/pretrained_model or "
            f"{SNAPSHOTS}/step_<n>)",
            f"{run_dir} (no checkpoint there)",
            "pass lerobot-train's --output_dir, trained with --save_freq below --steps so it saves several "
            "(e.g. --save_freq=2000); the project trainer saves them with snapshot_every > 0",
        )
    return sorted(found)


def best(sweep: dict[str, Any], names: list[str]) -> dict[str, Any]:
    """The best of `names` in one robustness sweep (`evaluation.robustness.evaluate_robustness`): the highest AUC,
    or with one severity (no AUC) the highest success there; a tie goes to the first in `names` (the earliest
    checkpoint, so more training must earn its place). Returns the criterion, each name's score and the index of the
    chosen one."""
    scales = sweep["noise_scales"]
    policies = [sweep["policies"][name] for name in names]
    if len(scales) > 1:
        key, criterion, scores = "auc", "auc", [p["auc"] for p in policies]
    else:
        kind = sweep.get("noise_kind", "gauss")
        at = f"σ={scales[0]:g}" if kind in ("gauss", "bias") else f"{kind} severity {scales[0]:g}"
        key, criterion, scores = "success", f"success at {at}", [p["success"][0] for p in policies]
    return {"key": key, "criterion": criterion, "scores": scores, "index": int(np.argmax(scores))}

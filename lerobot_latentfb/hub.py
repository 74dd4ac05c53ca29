"""Pushing a checkpoint to the hub; the model card it uploads is `model_card.py`'s.

`lerobot-train --policy.push_to_hub=true --policy.repo_id=<user>/<name>` pushes through LeRobot's own
`push_model_to_hub`, which asks the policy for its card (`LatentFBPolicy.generate_model_card` → `model_card`).
`latentfb-push` uploads a finished checkpoint folder (weights, config, processors and their stats, train config
when lerobot-train wrote one) with the same card, plus robustness results when given. No card validation call:
that is an HTTP request to the hub, and the card is built from a fixed template here.
"""

import json
import shutil
import tempfile
from pathlib import Path

from huggingface_hub import HfApi

from lerobot_latentfb.model_card import PLOT, model_card


def push_checkpoint(ckpt: Path, repo_id: str, robustness_path: Path | None = None, private: bool = False) -> str:
    """Upload a checkpoint folder with its card (and robustness table + plot) as one commit; returns the repo."""
    from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
    from lerobot_latentfb.reports.robustness_report import plot as plot_robustness

    config = LatentFBPolicy.config_class.from_pretrained(ckpt)
    train_config = ckpt / "train_config.json"
    saved = json.loads(train_config.read_text()) if train_config.is_file() else {}
    dataset = (saved.get("dataset") or {}).get("repo_id")
    command = "lerobot-train --config_path=train_config.json" if saved else None
    robustness = json.loads(robustness_path.read_text()) if robustness_path else None
    api = HfApi()
    repo = api.create_repo(repo_id=repo_id, private=private, exist_ok=True).repo_id
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "upload"
        shutil.copytree(ckpt, folder, ignore=shutil.ignore_patterns("*.tmp", "*.log", "README.md"))
        if robustness:
            plot_robustness(robustness, folder / PLOT)
        model_card(config, repo, dataset, command, robustness, plot=robustness is not None).save(folder / "README.md")
        api.upload_folder(repo_id=repo, repo_type="model", folder_path=folder,
                          commit_message="Upload latentfb policy, processors and model card")  # fmt: skip
    return repo

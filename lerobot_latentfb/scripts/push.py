"""`latentfb-push`: upload a finished checkpoint to the hub with its model card.

    latentfb-push --policy.path=outputs/train/run/checkpoints/last/pretrained_model --repo_id=<user>/<name> \\
        [--eval_path=outputs/robustness/robustness.json] [--private=true]

Uploads the weights, config, pre/post-processors with their normalisation stats, and train_config.json when
lerobot-train wrote one; the card (README.md) says what the model is, how it was trained and, with
--eval_path, its robustness table with the plot beside it.
"""

import sys
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.loading import resolve_checkpoint
from lerobot_latentfb.hub import push_checkpoint
from lerobot_latentfb.scripts.cli import guarded, parse


@dataclass
class PolicyPath:
    path: Path | None = None  # a pretrained_model folder, or a lerobot-train output_dir


@dataclass
class PushConfig:
    policy: PolicyPath = field(default_factory=PolicyPath)
    repo_id: str | None = None  # <user>/<name> on the hub
    eval_path: Path | None = None  # a latentfb-robustness robustness.json: its table and plot go on the card
    private: bool = False

    def __post_init__(self):
        if self.policy.path is None:
            raise LatentFBError("policy.path", "a checkpoint folder", "nothing", "pass --policy.path=<ckpt>")
        if not self.repo_id or "/" not in self.repo_id:
            raise LatentFBError("repo_id", "<user>/<name>", repr(self.repo_id), "pass --repo_id=<user>/<name>")
        if self.eval_path is not None and not Path(self.eval_path).is_file():
            raise LatentFBError("eval_path", "a robustness.json file", str(self.eval_path),
                                "pass the robustness.json written by latentfb-robustness")  # fmt: skip


def run(cfg: PushConfig) -> None:
    ckpt = resolve_checkpoint(cfg.policy.path, "policy.path")
    repo = push_checkpoint(ckpt, cfg.repo_id, cfg.eval_path, cfg.private)
    print(f"pushed {ckpt} to https://huggingface.co/{repo}")


def main(argv: list[str] | None = None) -> None:
    guarded(lambda: run(parse(PushConfig, sys.argv[1:] if argv is None else argv)))


if __name__ == "__main__":
    main()

"""`latentfb-select`: keep the checkpoint that does best in closed loop, from every checkpoint that one or more
training runs saved.

    lerobot-train --policy.type=latentfb ... --save_freq=2000 --output_dir=outputs/train/latentfb_s0  (and _s1, ...)
    latentfb-select --policy_paths='[outputs/train/latentfb_s0,outputs/train/latentfb_s1]' --env.type=fetch_push \\
        --n_episodes=30 --seed=100000 --output_dir=outputs/select/latentfb

Each run's `checkpoints/<step>/pretrained_model` (or the project trainer's `snapshots/step_<n>`) runs the same
episode seeds and noise draws (`latentfb-robustness`'s sweep, `--noise_kind` and `--noise_scales` as there); the
one with the highest AUC (one severity: the highest success) is copied to `<output_dir>/best_model`, a
pretrained_model folder for `lerobot-eval --policy.path=...` or `latentfb-push`. Writes selection.json,
selection.md and selection.png. Why: on FetchPush a LatentFB seed can learn the task and lose it later while its
held-out action error stays good, and the closed-loop choice had the smallest training-seed spread of every option
measured (README, "What the reliability tuning run found"). Choose on tuning episodes and report on others: the
default --seed keeps them apart from lerobot-eval's default (1000).
"""

import shutil
from dataclasses import dataclass
from pathlib import Path

from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig

import lerobot_latentfb  # noqa: F401  (registers the latentfb policy and the fetch_push env)
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.robustness import evaluate_robustness
from lerobot_latentfb.evaluation.rollouts import default_name
from lerobot_latentfb.evaluation.selection import best, run_checkpoints
from lerobot_latentfb.reports.selection_report import write_report
from lerobot_latentfb.scripts.analysis_args import RolloutFlags
from lerobot_latentfb.scripts.cli import lerobot_main, report

BEST_MODEL = "best_model"  # the chosen checkpoint's copy in --output_dir


@dataclass(kw_only=True)
class SelectConfig(RolloutFlags):
    """Flags of latentfb-select: --policy_paths are training runs' output dirs, --policy_names label the runs."""

    env: EnvConfig  # any LeRobot env type: --env.type=fetch_push | pusht | metaworld ...
    noise_scales: list[float] | None = None  # the severities the AUC is taken over (default: the kind's grid)
    noise_kind: str = "gauss"  # gauss | bias | ... | action_bias | action_drift (`evaluation.noise`)
    # pretrained_model folder or LeRobotDataset root whose std defines the noise (default: the first checkpoint)
    reference_stats: str | None = None
    seed: int = 100_000  # the tuning episodes seed, seed + 1, ...: apart from lerobot-eval's default (1000)
    output_dir: Path = Path("outputs/select")


def candidates(cfg: SelectConfig) -> list[dict]:
    """Every checkpoint of every run in --policy_paths, run by run and step by step, named `<run>_step<step>`."""
    runs = cfg.policy_names or [default_name(p) for p in cfg.policy_paths]
    if not cfg.policy_paths or len(runs) != len(cfg.policy_paths) or len(set(runs)) != len(runs):
        raise LatentFBError("policy_names", f"{len(cfg.policy_paths)} unique run names, one per policy path (≥ 1)",
                            repr(runs), "pass --policy_paths='[<run dir>,...]' and, for runs whose folders share a "
                            "name, --policy_names='[a,b]'")  # fmt: skip
    return [{"name": f"{run}_step{step}", "run": run, "step": step, "path": str(path)}
            for run, run_dir in zip(runs, cfg.policy_paths, strict=True)
            for step, path in run_checkpoints(Path(run_dir))]  # fmt: skip


@parser.wrap()
def run(cfg: SelectConfig) -> dict:
    listed = candidates(cfg)
    names = [c["name"] for c in listed]
    kwargs = {**cfg.rollout_kwargs(), "policy_names": names, "reference_stats": cfg.reference_stats}
    paths = [c["path"] for c in listed]
    result = evaluate_robustness(paths, cfg.env, cfg.noise_scales, noise_kind=cfg.noise_kind, **kwargs)
    chosen = best(result, names)
    for c, score in zip(listed, chosen["scores"], strict=True):
        c["score"] = score
    pick = listed[chosen["index"]]
    best_model = cfg.output_dir / BEST_MODEL
    shutil.rmtree(best_model, ignore_errors=True)  # no file of an earlier choice survives
    shutil.copytree(pick["path"], best_model)
    result["selection"] = {"criterion": chosen["criterion"], "runs": list(dict.fromkeys(c["run"] for c in listed)),
                           "candidates": listed, "chosen": pick["name"], "best_model": str(best_model)}  # fmt: skip
    return report(result, write_report, cfg.output_dir)


def main() -> None:
    lerobot_main(run)


if __name__ == "__main__":
    main()

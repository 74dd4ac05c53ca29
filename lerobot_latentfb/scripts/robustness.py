"""`latentfb-robustness`: success vs observation-noise scale for LeRobot policies on matched episode seeds.

    latentfb-robustness --policy_paths='[out/a/checkpoints/last/pretrained_model,out/b]' \\
        --policy_names='[latentfb,mdn]' --env.type=fetch_push \\
        --noise_scales='[0,0.05,0.1,0.15,0.2,0.25,0.3]' --n_episodes=50 --seed=1000 \\
        --output_dir=outputs/robustness/fetch_push [--reference_stats=<ckpt or dataset root>] [--include_expert=true]

Writes robustness.json, robustness.md and robustness.png into --output_dir.
"""

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig

import lerobot_latentfb  # noqa: F401  (registers the latentfb policy and the fetch_push env)
from lerobot_latentfb.evaluation.report import write_report
from lerobot_latentfb.evaluation.robustness import evaluate_robustness
from lerobot_latentfb.scripts.cli import lerobot_main

PAPER_SCALES = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3]  # the paper's FetchPush sweep (AUC over 0–0.3)


@dataclass(kw_only=True)
class RolloutFlags:
    """The flags every rollout-evaluation command shares (latentfb-robustness, latentfb-frechet)."""

    policy_paths: list[str] = field(default_factory=list)  # pretrained_model folders or train output dirs
    policy_names: list[str] | None = None  # report labels, one per path (default: run folder names)
    noise_keys: list[str] | None = None  # keys to perturb (default: state/env-state inputs but the env's tokens)
    n_episodes: int = 50  # per scale (and per task), the same seeds at every scale
    seed: int = 1000  # episode seeds are seed, seed + 1, ... (as lerobot-eval's --seed)
    batch_size: int = 10  # episodes run side by side in one vector env
    use_async_envs: bool = False  # subprocess envs; on 2 cores the policy dominates, so sync is faster
    device: str | None = None  # override the checkpoint's device, e.g. cpu
    output_dir: Path = Path("outputs/robustness")

    def rollout_kwargs(self) -> dict[str, Any]:
        """These flags as the evaluators' keyword arguments (all but the paths and the output folder)."""
        return {k: getattr(self, k) for k in ("policy_names", "noise_keys", "n_episodes", "seed", "batch_size",
                                              "use_async_envs", "device")}  # fmt: skip


def report(result: dict[str, Any], write: Callable[[dict[str, Any], Path], dict[str, Path]], output_dir: Path) -> dict:
    """Write a command's report files, log them, print the markdown; returns `result`."""
    paths = write(result, output_dir)
    logging.info("Wrote %s", ", ".join(str(p) for p in paths.values()))
    print(paths["md"].read_text())
    return result


@dataclass(kw_only=True)
class RobustnessConfig(RolloutFlags):
    """Flags of latentfb-robustness (LeRobot style: --env.type=..., lists as '[a,b]')."""

    env: EnvConfig  # any LeRobot env type: --env.type=fetch_push | pusht | metaworld ...
    noise_scales: list[float] = field(default_factory=lambda: list(PAPER_SCALES))  # σ, × reference std
    plant_noise_scale: float = 0.0  # σ of noise on the executed action (× action std), at every scale
    # pretrained_model folder or LeRobotDataset root whose std defines everyone's noise (default: 1st policy)
    reference_stats: str | None = None
    include_expert: bool = False  # add the env's scripted expert as row "expert", under the same noise


@parser.wrap()
def run(cfg: RobustnessConfig) -> dict:
    result = evaluate_robustness(
        cfg.policy_paths,
        cfg.env,
        cfg.noise_scales,
        plant_noise_scale=cfg.plant_noise_scale,
        reference_stats=cfg.reference_stats,
        include_expert=cfg.include_expert,
        **cfg.rollout_kwargs(),
    )
    return report(result, write_report, cfg.output_dir)


def main() -> None:
    lerobot_main(run)


if __name__ == "__main__":
    main()

"""`latentfb-collect`: record scripted-expert demonstrations as a LeRobotDataset.

    latentfb-collect --env.type=fetch_push --n_episodes=200 --seed=0 --root=data/fetch_push
    latentfb-collect --env.type=metaworld_state --env.task=mt10 --n_episodes=50 --repo_id=local/mt10
    latentfb-collect --env.type=metaworld --env.task=push-v3 --image_size=64 --n_episodes=20

`--n_episodes` is per task: an env config that yields several tasks (MetaWorld task lists and groups) gets
that many episodes of each, all in one dataset, each frame tagged with its task description (the string
lerobot-eval gives the policy). In every task episode i uses seed `seed + i`. `--execution_noise=0.3`
records DART demos (noisy execution, clean expert labels). Only successful episodes are kept unless
`--keep_failed=true`. Without `--root` the dataset goes to `$HF_LEROBOT_HOME/<repo_id>`, where
lerobot-train finds it.
"""

from __future__ import annotations

import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import datasets
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import HF_LEROBOT_HOME

from lerobot_latentfb.datasets.collect import Episode, collect_episodes, write_dataset
from lerobot_latentfb.datasets.writer import check_new_root
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.scripts.cli import guarded
from lerobot_latentfb.scripts.cli import parse as parse_config


@dataclass
class CollectConfig:
    """Flags of `latentfb-collect`."""

    # Env to roll out (`--env.type=fetch_push`, plus its `--env.*` options); needs an expert in EXPERTS.
    env: EnvConfig = field(default_factory=FetchPushEnvConfig)
    # Number of expert rollouts PER TASK (MetaWorld task lists and groups yield several tasks); in each task
    # episode i starts from seed `seed + i`.
    n_episodes: int = 200
    seed: int = 0
    # Dataset folder; must not exist. Default: $HF_LEROBOT_HOME/<repo_id>.
    root: Path | None = None
    repo_id: str = "local/fetch_push"
    # Also write the episodes where the expert failed (by default they are dropped).
    keep_failed: bool = False
    # DART: std of Gaussian noise added to the EXECUTED action (env action units); the clean expert action
    # is recorded. 0 = noiseless demos. FetchPush: 0.3 keeps ~83 percent of the episodes.
    execution_noise: float = 0.0
    # Camera envs (--env.type=metaworld): resize every frame to image_size² the way LeRobot's
    # ImageCropResizeProcessorStep resizes eval frames. Default: store frames as rendered (480² for MetaWorld:
    # 0.7 MB a frame, and all episodes are held in memory until they are written).
    image_size: int | None = None
    # --env.type=metaworld only: render without MuJoCo's shadows and anti-aliasing, ~9x faster on a CPU. The
    # frames then differ from what lerobot-eval renders by default (mean |Δ| ~8/255 at 480²: visible shadows).
    fast_render: bool = False
    # Show tqdm progress bars.
    progress: bool = True

    @property
    def dataset_root(self) -> Path:
        return Path(self.root) if self.root is not None else HF_LEROBOT_HOME / self.repo_id


def run(cfg: CollectConfig) -> Path:
    """Collect, filter and write; returns the dataset folder."""
    root = check_new_root(cfg.dataset_root)  # before the rollouts, not after them
    start = time.perf_counter()
    episodes = collect_episodes(
        cfg.env, cfg.n_episodes, cfg.seed, cfg.progress, cfg.execution_noise, cfg.image_size, cfg.fast_render
    )
    report_success(episodes, time.perf_counter() - start)
    n_collected = len(episodes)
    if not cfg.keep_failed:
        episodes = [e for e in episodes if e.success]
        print(f"dropped {n_collected - len(episodes)} failed episode(s) (keep them with --keep_failed=true)")
    if not episodes:
        raise LatentFBError(
            "episodes",
            "at least one successful episode",
            f"0 of {n_collected}",
            "check the env settings, collect more episodes or pass --keep_failed=true",
        )
    datasets.disable_progress_bars()  # HF datasets prints one "Map" bar per saved episode
    write_dataset(episodes, cfg.env, cfg.repo_id, root, progress=cfg.progress)
    n_frames = sum(len(e.actions) for e in episodes)
    print(f"wrote {len(episodes)} episodes, {n_frames} frames to {root}")
    return root


def report_success(episodes: list[Episode], seconds: float) -> None:
    """Print the expert's success overall and, with several tasks, per task (with mean episode length)."""
    by_task: dict[str, list[Episode]] = defaultdict(list)
    for episode in episodes:
        by_task[episode.task].append(episode)
    if len(by_task) > 1:
        for task, eps in by_task.items():
            mean_len = sum(len(e.actions) for e in eps) / len(eps)
            print(f"  {task}: {sum(e.success for e in eps)}/{len(eps)} success, mean length {mean_len:.0f} steps")
    n_success, n_steps = sum(e.success for e in episodes), sum(len(e.actions) for e in episodes)
    print(f"expert success: {n_success}/{len(episodes)} ({100 * n_success / len(episodes):.1f}%)")
    print(f"collected {n_steps} steps in {seconds:.1f} s ({n_steps / seconds:.0f} steps/s)")


def parse(args: list[str]) -> CollectConfig:
    """draccus parse; `--env.*` flags alone imply `--env.type=fetch_push` (draccus needs the type)."""
    if any(a.startswith("--env.") for a in args) and not any(a.startswith("--env.type") for a in args):
        args = ["--env.type=fetch_push", *args]
    return parse_config(CollectConfig, args)


def main(argv: list[str] | None = None) -> None:
    guarded(lambda: run(parse(sys.argv[1:] if argv is None else argv)))


if __name__ == "__main__":
    main()

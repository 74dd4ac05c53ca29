"""`latentfb-skills`: which skill a policy uses when, over a LeRobotDataset (§IV-A.3, Table III, App. C).

    latentfb-skills --policy.path=outputs/train/latentfb/checkpoints/last/pretrained_model \\
        --dataset.repo_id=local/fetch_push --dataset.root=data/fetch_push \\
        --source=posterior --output_dir=outputs/skills/fetch_push

Writes skills.json, skills.md and PNGs (skill timeline, latent PCA with the goals g_c, transition
matrix, trajectories coloured by skill for position-like states) into --output_dir.
"""

from dataclasses import dataclass
from pathlib import Path

from lerobot_latentfb.evaluation.latents import (
    check_source,
    encode_episodes,
    load_checkpoint,
    load_dataset,
    state_names,
)
from lerobot_latentfb.evaluation.skill_report import trajectory_views, write_skill_report
from lerobot_latentfb.scripts.analysis_args import DatasetArgs, PolicyArgs
from lerobot_latentfb.scripts.cli import report_main


@dataclass
class SkillsConfig:
    """Flags of `latentfb-skills`."""

    policy: PolicyArgs
    dataset: DatasetArgs
    # posterior: argmax q(δ|z,u), the segmentation of the demonstrations; prior: argmax p(δ|z), what
    # Algorithm 1 executes in each demonstrated state.
    source: str = "posterior"
    output_dir: Path = Path("outputs/skills")
    # Trajectory panels as flat (x dim, y dim) pairs of the observation vector, e.g. '[0,1,3,4]'.
    # Default: FetchPush gripper and block xy, or the xy of 2-D / 3-D position states.
    xy_dims: list[int] | None = None
    max_plot_episodes: int = 12  # episodes shown in the timeline and trajectory figures
    n_words: int = 5  # words per skill in the topic table
    batch_size: int = 1024
    progress: bool = True

    def __post_init__(self):
        check_source(self.source)


def run(cfg: SkillsConfig) -> dict[str, Path]:
    checkpoint = load_checkpoint(cfg.policy.path, cfg.policy.device)
    dataset = load_dataset(cfg.dataset.repo_id, cfg.dataset.root, cfg.dataset.episodes)
    episodes = encode_episodes(checkpoint, dataset, cfg.source, cfg.batch_size, cfg.progress)
    goals, _ = checkpoint.policy.model.head.goals_and_gains()
    header = {
        "policy": str(checkpoint.path),
        "head": checkpoint.policy.config.head,
        "dataset": f"{cfg.dataset.repo_id} ({cfg.dataset.root})",
        "source": cfg.source,
    }
    views = trajectory_views(state_names(checkpoint.policy.config, dataset), cfg.xy_dims)
    return write_skill_report(
        episodes,
        checkpoint.policy.config.n_skills,
        goals.detach().cpu().numpy(),
        cfg.output_dir,
        views,
        header,
        cfg.max_plot_episodes,
        cfg.n_words,
    )


def main(argv: list[str] | None = None) -> None:
    report_main(SkillsConfig, run, argv)


if __name__ == "__main__":
    main()

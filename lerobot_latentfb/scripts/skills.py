"""`latentfb-skills`: which skill a policy uses when, over a LeRobotDataset or over rollouts in any
LeRobot env (§IV-A.3, Table III, App. C).

    latentfb-skills --policy.path=outputs/train/latentfb/checkpoints/last/pretrained_model \\
        --dataset.repo_id=local/fetch_push --dataset.root=data/fetch_push \\
        --source=posterior --output_dir=outputs/skills/fetch_push
    latentfb-skills --policy.path=... --source=rollout --env.type=fetch_push --n_episodes=10

Writes skills.json, skills.md and PNGs (skill timeline, latent PCA with the goals g_c, transition
matrix, trajectories coloured by skill for position-like states) into --output_dir.
"""

from dataclasses import dataclass
from pathlib import Path

import lerobot_latentfb  # noqa: F401  (registers the env types)
from lerobot_latentfb.reports.skill_report import trajectory_views, write_skill_report
from lerobot_latentfb.scripts.analysis_args import EpisodeArgs, load_episodes
from lerobot_latentfb.scripts.cli import report_main


@dataclass
class SkillsConfig(EpisodeArgs):
    """Flags of `latentfb-skills` (plus the episode source flags of EpisodeArgs)."""

    output_dir: Path = Path("outputs/skills")
    # Trajectory panels as flat (x dim, y dim) pairs of the observation vector, e.g. '[0,1,3,4]'.
    # Default: FetchPush gripper and block xy, or the xy of 2-D / 3-D position states.
    xy_dims: list[int] | None = None
    max_plot_episodes: int = 12  # episodes shown in the timeline and trajectory figures
    n_words: int = 5  # words per skill in the topic table


def run(cfg: SkillsConfig) -> dict[str, Path]:
    policy, episodes, names, header = load_episodes(cfg)
    goals, _ = policy.goals_and_gains()
    return write_skill_report(
        episodes,
        policy.config.n_skills,
        goals.detach().cpu().numpy(),
        cfg.output_dir,
        trajectory_views(names, cfg.xy_dims),
        header,
        cfg.max_plot_episodes,
        cfg.n_words,
    )


def main(argv: list[str] | None = None) -> None:
    report_main(SkillsConfig, run, argv)


if __name__ == "__main__":
    main()

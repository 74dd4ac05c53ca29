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

from lerobot.envs.configs import EnvConfig

import lerobot_latentfb  # noqa: F401  (registers the env types)
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.latent_frechet import rollout_episodes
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

ROLLOUT = "rollout"


@dataclass
class SkillsConfig:
    """Flags of `latentfb-skills`."""

    policy: PolicyArgs
    dataset: DatasetArgs | None = None  # the demonstrations (sources posterior / prior)
    env: EnvConfig | None = None  # the env to roll out in (source rollout): --env.type=fetch_push ...
    # posterior: argmax q(δ|z,u), the segmentation of the demonstrations; prior: argmax p(δ|z), what
    # Algorithm 1 executes in each demonstrated state; rollout: the skills Algorithm 1 executes in the env.
    source: str = "posterior"
    n_episodes: int = 10  # rollouts (source rollout), on seeds seed, seed + 1, ...
    seed: int = 200_000
    output_dir: Path = Path("outputs/skills")
    # Trajectory panels as flat (x dim, y dim) pairs of the observation vector, e.g. '[0,1,3,4]'.
    # Default: FetchPush gripper and block xy, or the xy of 2-D / 3-D position states.
    xy_dims: list[int] | None = None
    max_plot_episodes: int = 12  # episodes shown in the timeline and trajectory figures
    n_words: int = 5  # words per skill in the topic table
    batch_size: int = 1024
    progress: bool = True

    def __post_init__(self):
        needs, given = ("env", self.env) if self.source == ROLLOUT else ("dataset", self.dataset)
        if self.source != ROLLOUT:
            check_source(self.source)
        if given is None:
            flag = "--env.type=fetch_push" if needs == "env" else "--dataset.repo_id=... --dataset.root=..."
            raise LatentFBError(needs, f"--{needs}.* flags for --source={self.source}", "none", f"pass {flag}")


def run(cfg: SkillsConfig) -> dict[str, Path]:
    if cfg.source == ROLLOUT:
        loaded, episodes = rollout_episodes(
            cfg.policy.path, cfg.env, cfg.n_episodes, cfg.seed, device=cfg.policy.device
        )
        policy, path = loaded.policy, loaded.path
        names = [f"s{i}" for i in range(policy.config.obs_dim)]
        data = {"env": f"rollouts in {cfg.env.type} (seeds {cfg.seed}…{cfg.seed + cfg.n_episodes - 1})"}
    else:
        checkpoint = load_checkpoint(cfg.policy.path, cfg.policy.device)
        dataset = load_dataset(cfg.dataset.repo_id, cfg.dataset.root, cfg.dataset.episodes)
        episodes = encode_episodes(checkpoint, dataset, cfg.source, cfg.batch_size, cfg.progress)
        policy, path, names = checkpoint.policy, checkpoint.path, state_names(checkpoint.policy.config, dataset)
        data = {"dataset": f"{cfg.dataset.repo_id} ({cfg.dataset.root})"}
    goals, _ = policy.model.head.goals_and_gains()
    header = {"policy": str(path), "head": policy.config.head, **data, "source": cfg.source}
    views = trajectory_views(names, cfg.xy_dims)
    return write_skill_report(
        episodes,
        policy.config.n_skills,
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

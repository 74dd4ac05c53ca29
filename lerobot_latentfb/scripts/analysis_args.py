"""Flags and episode loading shared by the analysis commands (`latentfb-skills`, `latentfb-stability`)."""

from dataclasses import dataclass
from pathlib import Path

from lerobot.envs.configs import EnvConfig

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.latent_frechet import rollout_episodes
from lerobot_latentfb.evaluation.latents import (
    EpisodeLatents,
    check_source,
    encode_episodes,
    load_dataset,
    state_names,
)
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy

ROLLOUT = "rollout"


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


@dataclass
class EpisodeArgs:
    """Where the episodes come from: a dataset (`--source=posterior|prior`) or rollouts (`--source=rollout`)."""

    policy: PolicyArgs
    dataset: DatasetArgs | None = None  # the demonstrations (sources posterior / prior)
    env: EnvConfig | None = None  # the env to roll out in (source rollout): --env.type=fetch_push ...
    # posterior: argmax q(δ|z,u), the segmentation of the demonstrations; prior: argmax p(δ|z), what
    # Algorithm 1 executes in each demonstrated state; rollout: the skills Algorithm 1 executes in the env.
    source: str = "posterior"
    n_episodes: int = 10  # rollouts (source rollout), on seeds seed, seed + 1, ...
    seed: int = 200_000
    batch_size: int = 1024
    progress: bool = True

    def __post_init__(self):
        needs, given = ("env", self.env) if self.source == ROLLOUT else ("dataset", self.dataset)
        if self.source != ROLLOUT:
            check_source(self.source)
        if given is None:
            flag = "--env.type=fetch_push" if needs == "env" else "--dataset.repo_id=... --dataset.root=..."
            raise LatentFBError(needs, f"--{needs}.* flags for --source={self.source}", "none", f"pass {flag}")


def load_episodes(args: EpisodeArgs) -> tuple[LatentFBPolicy, list[EpisodeLatents], list[str], dict[str, str]]:
    """The policy, its episodes (z, skills, states, normalised actions), state names and a report header."""
    if args.source == ROLLOUT:
        loaded, episodes = rollout_episodes(
            args.policy.path, args.env, args.n_episodes, args.seed, device=args.policy.device
        )
        policy, path = loaded.policy, loaded.path
        names = [f"s{i}" for i in range(policy.config.obs_dim)]
        data = {"env": f"rollouts in {args.env.type} (seeds {args.seed}…{args.seed + args.n_episodes - 1})"}
    else:
        checkpoint = load_policy("policy", args.policy.path, None, args.policy.device, skills=True)
        dataset = load_dataset(args.dataset.repo_id, args.dataset.root, args.dataset.episodes)
        episodes = encode_episodes(checkpoint, dataset, args.source, args.batch_size, args.progress)
        policy, path, names = checkpoint.policy, checkpoint.path, state_names(checkpoint.policy.config, dataset)
        data = {"dataset": f"{args.dataset.repo_id} ({args.dataset.root})"}
    header = {"policy": str(path), "head": policy.config.head, **data, "source": args.source}
    return policy, episodes, names, header

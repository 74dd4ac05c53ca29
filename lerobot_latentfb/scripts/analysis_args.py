"""Flags and episode loading shared by the evaluation commands: the rollout flags of `latentfb-robustness` and
`latentfb-frechet`, the policy, dataset and episode flags of `latentfb-skills` and `latentfb-stability`."""

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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

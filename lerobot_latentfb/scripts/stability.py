"""`latentfb-stability`: per-skill latent dynamics and closed-loop stability of a policy (§IV-F).

    latentfb-stability --policy.path=outputs/train/latentfb/checkpoints/last/pretrained_model \\
        --dataset.repo_id=local/fetch_push --dataset.root=data/fetch_push --output_dir=outputs/stability

Fits z_{t+1} = A_c z_t + B_c u_t on the transitions of a dataset or of rollouts (`--source=rollout
--env.type=...`) (z from the policy's encoder, u the
normalised demo action, c the active skill) and reports, per skill, the eigenvalues and spectral radius
of A_c − B_c K_c, the fit residual and the stable flag, in stability.json and stability.md.
"""

from dataclasses import dataclass
from pathlib import Path

import lerobot_latentfb  # noqa: F401  (registers the env types)
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.reports.stability_report import write_stability_report
from lerobot_latentfb.scripts.analysis_args import EpisodeArgs, load_episodes
from lerobot_latentfb.scripts.cli import report_main


@dataclass
class StabilityConfig(EpisodeArgs):
    """Flags of `latentfb-stability` (plus the episode source flags of EpisodeArgs: demos or rollouts)."""

    ridge: float = 1e-4  # λ of the ridge least-squares fit
    output_dir: Path = Path("outputs/stability")

    def __post_init__(self):
        super().__post_init__()
        if not self.ridge >= 0:
            raise LatentFBError("ridge", "a number ≥ 0", repr(self.ridge), "pass e.g. --ridge=1e-4")


def run(cfg: StabilityConfig) -> dict[str, Path]:
    policy, episodes, _, header = load_episodes(cfg)
    goals, gains = (t.detach().cpu().numpy() for t in policy.goals_and_gains())
    if policy.config.head == "mdn":
        header["gains"] = "read off the mdn mean layer with eq. 2 (exact only without tanh and for A ≤ S)"
    return write_stability_report(episodes, goals, gains, cfg.output_dir, header, cfg.ridge)


def main(argv: list[str] | None = None) -> None:
    report_main(StabilityConfig, run, argv)


if __name__ == "__main__":
    main()

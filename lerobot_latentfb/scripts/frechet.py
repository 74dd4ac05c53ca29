"""`latentfb-frechet`: Fig. 6 (§IV-F), latent Fréchet distance per time step of rollouts vs demos under noise.

    latentfb-frechet --policy_paths='[outputs/mdn,outputs/mdn_fb,outputs/latentfb]' \\
        --policy_names='[MDN,MDN+FB,MDN+FB+SW]' --env.type=writing --env.letter=a \\
        --dataset.repo_id=local/letters --dataset.root=data/letters --noise_keys='[observation.state]' \\
        --noise_scales='[0,0.1,0.2]' --plant_noise_scales='[0,0.1,0.2]' --n_episodes=20 --hold_demo_end=true \\
        --output_dir=outputs/frechet/a

Each policy's rollouts are compared with its own encoding of the demos (latent spaces differ per policy).
On the writing env, `--noise_keys='[observation.state]'` perturbs the pen position but not the letter
token. Writes frechet.json, frechet.md and frechet.png into --output_dir.
"""

from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig

import lerobot_latentfb  # noqa: F401  (registers the latentfb policy and the env types)
from lerobot_latentfb.evaluation.latent_frechet import evaluate_latent_frechet
from lerobot_latentfb.reports.frechet_report import write_frechet_report
from lerobot_latentfb.scripts.analysis_args import DatasetArgs, RolloutFlags
from lerobot_latentfb.scripts.cli import lerobot_main, report


@dataclass(kw_only=True)
class FrechetConfig(RolloutFlags):
    """Flags of latentfb-frechet (LeRobot style: --env.type=..., lists as '[a,b]'; the shared ones: RolloutFlags)."""

    env: EnvConfig  # any single-task LeRobot env type: --env.type=writing | fetch_push ...
    dataset: DatasetArgs  # the demos the policies were trained on
    noise_scales: list[float] = field(default_factory=lambda: [0.0, 0.1, 0.2])  # observation σ, × training std
    plant_noise_scales: list[float] = field(default_factory=lambda: [0.0, 0.1, 0.2])  # action σ, × action std
    demo_task: str | None = None  # default: the env's task if the dataset has it (writing: the letter), else all
    hold_demo_end: bool = False  # extend demos that end at rest to the rollout length
    n_episodes: int = 10  # per scale, the same seeds at every scale and for every policy
    output_dir: Path = Path("outputs/frechet")


@parser.wrap()
def run(cfg: FrechetConfig) -> dict:
    result = evaluate_latent_frechet(
        cfg.policy_paths,
        cfg.env,
        cfg.dataset.repo_id,
        cfg.dataset.root,
        cfg.noise_scales,
        cfg.plant_noise_scales,
        demo_task=cfg.demo_task,
        hold_demo_end=cfg.hold_demo_end,
        **cfg.rollout_kwargs(),
    )
    return report(result, write_frechet_report, cfg.output_dir)


def main() -> None:
    lerobot_main(run)


if __name__ == "__main__":
    main()

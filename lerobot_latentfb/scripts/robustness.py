"""`latentfb-robustness`: success vs perturbation severity for LeRobot policies on matched episode seeds.

    latentfb-robustness --policy_paths='[out/a/checkpoints/last/pretrained_model,out/b]' \\
        --policy_names='[latentfb,mdn]' --env.type=fetch_push \\
        --noise_scales='[0,0.05,0.1,0.15,0.2,0.25,0.3]' --n_episodes=50 --seed=1000 \\
        --output_dir=outputs/robustness/fetch_push [--reference_stats=<ckpt or dataset root>] [--include_expert=true]

Any LeRobot policy types side by side (`--policy_paths='[<act ckpt>,<diffusion ckpt>,<latentfb ckpt>]'`): every
policy runs the same episode seeds and the same noise draws. Writes robustness.json, robustness.md and
robustness.png into --output_dir. `--noise_kind` picks the perturbation (gauss, bias, hold, delay, dropout,
action_delay, action_bias, action_drift: `evaluation.noise`); without --noise_scales a kind sweeps its own default
grid (`SEVERITY_GRIDS`), so its AUC is defined. A comma-separated list (`--noise_kind=gauss,hold,delay`) runs one
sweep per kind on the same episode seeds: each kind's usual report goes into `<output_dir>/<kind>/`, and
`<output_dir>`'s robustness.json holds every sweep under `kinds[kind]` (robustness.md: AUC per policy and kind, then
the paired report across kinds).
`--policy_arms='[a,a,b,b]'` names each path's arm: an arm's policies are its training seeds, and the report
compares the arms at the training-seed level (`reports.robustness_report.arm_comparison`).
"""

from dataclasses import dataclass

from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig

import lerobot_latentfb  # noqa: F401  (registers the latentfb policy and the fetch_push env)
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.noise import parse_noise_kinds
from lerobot_latentfb.evaluation.robustness import evaluate_kinds
from lerobot_latentfb.reports.robustness_report import write_kinds_report, write_report
from lerobot_latentfb.scripts.analysis_args import RolloutFlags
from lerobot_latentfb.scripts.cli import lerobot_main, report


@dataclass(kw_only=True)
class RobustnessConfig(RolloutFlags):
    """Flags of latentfb-robustness (LeRobot style: --env.type=..., lists as '[a,b]')."""

    env: EnvConfig  # any LeRobot env type: --env.type=fetch_push | pusht | metaworld ...
    noise_scales: list[float] | None = None  # every kind's severities (σ × std, p or steps); default: kind's grid
    plant_noise_scale: float = 0.0  # σ of noise on the executed action (× action std), at every scale
    noise_kind: str = "gauss"  # gauss | bias | hold | delay | dropout | action_* (`evaluation.noise`), or a list
    # pretrained_model folder or LeRobotDataset root whose std defines everyone's noise (default: 1st policy)
    reference_stats: str | None = None
    include_expert: bool = False  # add the env's scripted expert as row "expert", under the same noise
    # the arm of each policy path, e.g. '[latentfb,latentfb,act,act]': an arm's policies are its training seeds, and
    # the report across kinds compares the arms at the training-seed level (default: every policy its own arm)
    policy_arms: list[str] | None = None


@parser.wrap()
def run(cfg: RobustnessConfig) -> dict:
    kinds = parse_noise_kinds(cfg.noise_kind)
    if cfg.policy_arms is not None and len(cfg.policy_arms) != len(cfg.policy_paths):
        raise LatentFBError("policy_arms", f"one arm per policy path ({len(cfg.policy_paths)})",
                            f"{len(cfg.policy_arms)}: {cfg.policy_arms}",
                            "pass e.g. --policy_arms='[latentfb,latentfb,act,act]' for four paths")  # fmt: skip
    result = evaluate_kinds(
        cfg.policy_paths,
        cfg.env,
        kinds,
        cfg.noise_scales,
        plant_noise_scale=cfg.plant_noise_scale,
        reference_stats=cfg.reference_stats,
        include_expert=cfg.include_expert,
        **cfg.rollout_kwargs(),
    )
    if len(kinds) == 1 and cfg.policy_arms is None:  # the single-sweep format every reader of robustness.json knows
        return report(result["kinds"][kinds[0]], write_report, cfg.output_dir)
    names = list(result["kinds"][kinds[0]]["policies"])[: len(cfg.policy_paths)]  # in path order; the expert last
    result["policy_arms"] = dict(zip(names, cfg.policy_arms or names, strict=True))
    return report(result, write_kinds_report, cfg.output_dir)


def main() -> None:
    lerobot_main(run)


if __name__ == "__main__":
    main()

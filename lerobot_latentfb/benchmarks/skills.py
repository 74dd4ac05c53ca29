"""`latentfb-bench --benchmark=skills`: FetchPush skill table (paper Table III direction) and latent stability,
MDN(20) vs LatentFB(20).

Collects scripted-expert demos and trains both heads for a fixed budget in two worker processes (`jobs.py`), then
on held-out demos segments every episode with each policy's skill posterior q(δ|z,u) and reports skills used per
episode, the paper's average skill duration and its stay fraction, the transition fraction, and the per-skill
closed-loop stability of a fitted linear latent model.
Writes RESULTS.md and results.json (default benchmarks/skills); the numbers come only from this run.
"""

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.benchmarks.core import DETERMINISTIC, EARLIER_LATENTFB, Benchmark, save
from lerobot_latentfb.benchmarks.jobs import TrainJob, collect_demos, train_all
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.latents import encode_episodes
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.provenance import header, provenance, started
from lerobot_latentfb.reports.skill_report import skill_summary
from lerobot_latentfb.reports.stability_report import stability_summary

# Preset settings, pinned because they reproduce the committed benchmarks/skills results, which were made before
# the shipped head defaults (HEAD_DEFAULTS) changed: the earlier LatentFB loss and Algorithm 1's deterministic
# execution for both heads. They are this benchmark's settings, not a recommendation: the shipped defaults are the
# FetchPush study's.
HEADS = {"MDN(20)": ("mdn", DETERMINISTIC), "LatentFB(20)": ("latentfb", {**EARLIER_LATENTFB, **DETERMINISTIC})}
MODEL = {"n_skills": 20, "optimizer_lr": 1e-3, "device": "cpu"}
REPO_ID = "local/fetch_push"


@dataclass(frozen=True)
class Preset:
    demos: int = 300  # training demos attempted (expert seeds 0 …); failures are dropped from the held-out end
    held_out: int = 50  # the last episodes: the statistics are computed on them
    steps: int = 8000  # fixed training budget (batch 256, seed 0)
    batch_size: int = 256
    workers: int = 2  # parallel training processes (one torch thread each)


PRESETS = {
    "default": Preset(),  # the committed benchmarks/skills results
    "tiny": Preset(demos=4, held_out=2, steps=10, batch_size=32, workers=1),  # the pipeline in seconds (tests)
}


def run(preset_name: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    preset, start = PRESETS[preset_name], started()
    n_demos = preset.demos + preset.held_out
    root = work_dir / f"fetch_push_{n_demos}"
    n_total = collect_demos(FetchPushEnvConfig(), root, n_demos, REPO_ID)
    n_train = n_total - preset.held_out
    if n_train < 1:
        raise LatentFBError("preset", f"more than {preset.held_out} successful demos", f"{n_total} of {n_demos}",
                            "collect more demos (a larger preset)")  # fmt: skip
    jobs = [TrainJob(head, {**MODEL, **over}, REPO_ID, root, work_dir / preset_name / head, 0, preset.batch_size,
                     preset.steps, list(range(n_train))) for head, over in HEADS.values()]  # fmt: skip
    ckpts = dict(zip(HEADS, train_all(jobs, preset.workers, launcher), strict=True))
    held_out = LeRobotDataset(REPO_ID, root=root, episodes=list(range(n_train, n_total)))
    results = {name: skill_statistics(ckpt, held_out) for name, ckpt in ckpts.items()}
    meta = provenance(command, start, ("lerobot_latentfb",))
    result = {"benchmark": "skills", "preset": preset_name, "preset_config": asdict(preset), **meta,
              "train_episodes": n_train, "held_out_episodes": n_total - n_train, "latentfb_overrides": EARLIER_LATENTFB,
              "results": results}  # fmt: skip
    return save(result, output_dir)


def skill_statistics(ckpt: Path, held_out: LeRobotDataset) -> dict[str, Any]:
    """Skill usage and per-skill stability of one checkpoint on the held-out demos (skills = argmax q(δ|z,u))."""
    checkpoint = load_policy("skills", ckpt, None, "cpu", skills=True)
    episodes = encode_episodes(checkpoint, held_out, source="posterior", progress=False)
    goals, gains = (t.detach().numpy() for t in checkpoint.policy.goals_and_gains())
    summary = skill_summary(episodes, n_skills=MODEL["n_skills"])
    stability = stability_summary(episodes, goals, gains)
    per_episode = summary["per_episode_mean_std"]
    return {
        **{k: per_episode[k] for k in ("skills_used", "skill_duration", "stay_fraction", "transition_fraction")},
        "skills_used_overall": len(summary["skills_used_overall"]),
        **{k: stability[k] for k in ("n_skills_fitted", "n_skills_stable", "stable_transition_fraction")},
        "spectral_radii": [s["spectral_radius"] for s in stability["skills"]],
    }


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    results, p = result["results"], result["preset_config"]
    pm = lambda pair: f"{pair[0]:.3f} ± {pair[1]:.3f}"  # noqa: E731
    lines = [
        "# FetchPush skills and stability: MDN(20) vs LatentFB(20) (paper Table III direction)",
        "",
        *header(result),
        f"- {result['train_episodes']} training demos, {p['steps']} steps (batch {p['batch_size']}, lr 1e-3, seed 0), "
        f"latentfb overrides {result['latentfb_overrides']}; statistics on {result['held_out_episodes']} held-out "
        "demos, skills = argmax q(δ|z,u)",
        "- duration = the paper's average fraction of time steps spent consecutively in one skill (mean run "
        "length / T); stay fraction = 1 − transition fraction (what Table III's 'duration' column sums to 1 with)",
        "- stability: per-skill ridge fit z_{t+1} = A_c z_t + B_c u_t on encoder means; closed loop "
        "e_{t+1} = (A_c − B_c K_c) e_t is stable iff its spectral radius < 1 (discrete time)",
        "",
        "| model | skills used / episode | skill duration | stay fraction | transition fraction | skills used "
        "overall | stable skills (fitted) | stable transition share |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        lines.append(
            f"| {name} | {pm(r['skills_used'])} | {pm(r['skill_duration'])} | {pm(r['stay_fraction'])} | "
            f"{pm(r['transition_fraction'])} | {r['skills_used_overall']} | {r['n_skills_stable']} "
            f"({r['n_skills_fitted']}) | {r['stable_transition_fraction']:.2f} |"
        )
    lfb, mdn = results["LatentFB(20)"], results["MDN(20)"]
    more = lfb["skills_used"][0] > mdn["skills_used"][0]
    shorter = lfb["skill_duration"][0] < mdn["skill_duration"][0]
    lines += [
        "",
        "## Goal: LatentFB uses more skills per task, and shorter ones, than MDN",
        f"- more skills per episode: {lfb['skills_used'][0]:.2f} vs {mdn['skills_used'][0]:.2f} → "
        f"{'met' if more else 'NOT met'}",
        f"- shorter average skill duration: {lfb['skill_duration'][0]:.3f} vs {mdn['skill_duration'][0]:.3f} → "
        f"{'met' if shorter else 'NOT met'}",
        "",
    ]
    path = output_dir / "RESULTS.md"
    path.write_text("\n".join(lines))
    return path


BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="default",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: Path("benchmarks/skills") if preset == "default" else Path("outputs/skills") / preset,
    work_dir=Path("outputs/bench/skills"),
)

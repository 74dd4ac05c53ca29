"""`latentfb-bench --benchmark=writing` (§IV-E, Fig. 4; §IV-F, Fig. 6): MDN vs LatentFB (MDN+FB+SW) on synthetic
letters.

synthetic letters (one-hot letter token) → train both heads for a fixed budget (`jobs.train_all`: same data,
seed, steps) → per letter, `evaluate_latent_frechet` on `--env.type=writing` with matched
episode seeds under observation noise (pen position only) and plant noise → skills per letter from the posterior
segmentation of the demos (`skill_stats.usage_by_task`) → RESULTS.md, results.json and results.png (default
benchmarks/writing).
"""

import shutil
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import datasets
import matplotlib
import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.benchmarks.core import DETERMINISTIC, EARLIER_LATENTFB, EVAL_SEED, Benchmark, save
from lerobot_latentfb.benchmarks.jobs import TrainJob, train_all
from lerobot_latentfb.datasets import letters
from lerobot_latentfb.envs.writing import WritingEnvConfig
from lerobot_latentfb.evaluation.latent_frechet import evaluate_latent_frechet
from lerobot_latentfb.evaluation.latents import encode_episodes
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.evaluation.skill_stats import usage_by_task
from lerobot_latentfb.provenance import header, provenance, started

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Preset settings, pinned because they reproduce the committed benchmarks/writing results, which were made before
# the shipped head defaults (HEAD_DEFAULTS) changed: the earlier LatentFB loss (the FetchPush benchmark's tuned
# loss weights of the time), and Algorithm 1's deterministic execution for both heads, so that at σ = 0 all
# episodes of a letter coincide.
POLICIES = {"MDN": ("mdn", DETERMINISTIC), "LatentFB": ("latentfb", {**EARLIER_LATENTFB, **DETERMINISTIC})}
# The latent PI controller (issue 18) and its matched P arm: the PI integral's window replaces the LSTM history
# (`controller=pi` needs n_obs_steps = 1), so both read one frame, and differ only in the controller.
PI_POLICIES = {
    f"LatentFB-{c.upper()} (1 frame)": ("latentfb", {**EARLIER_LATENTFB, **DETERMINISTIC, "n_obs_steps": 1,
                                                     "controller": c}) for c in ("p", "pi")
}  # fmt: skip
P1, PI1 = PI_POLICIES
# n_obs_steps 4: the paper encodes the writing history with an LSTM (both heads share the encoder).
MODEL = {
    "n_skills": 10, "latent_dim": 8, "hidden_dims": (128, 128), "n_obs_steps": 4, "optimizer_lr": 1e-3, "device": "cpu"
}  # fmt: skip
OBS_SCALES = (0.0, 0.05, 0.1)  # × pen-position std of the training data (≈ 0.5 x-heights)
PLANT_SCALES = (0.0, 0.5, 1.0)  # × displacement std of the training data
REPO_ID = "local/letters"


@dataclass(frozen=True)
class Preset:
    letters: tuple[str, ...] = ("a", "m", "o", "q")  # the letters of Fig. 6
    n_per_letter: int = 30  # synthetic samples per letter (seed 0)
    steps: int = 4000  # fixed training budget (batch 256, seed 0)
    n_episodes: int = 10  # per letter and noise scale
    batch_size: int = 256
    workers: int = 2  # parallel training processes (one torch thread each)


PRESETS = {
    "default": Preset(),  # the committed benchmarks/writing results
    # the pipeline in seconds (tests)
    "tiny": Preset(letters=("a", "o"), n_per_letter=2, steps=10, n_episodes=2, batch_size=32, workers=1),
}


def run(preset_name: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    preset, start = PRESETS[preset_name], started()
    datasets.disable_progress_bars()
    torch.set_num_threads(1)  # the machine is shared; one core for this job
    work = work_dir / preset_name
    shutil.rmtree(work, ignore_errors=True)
    data = work / "data"
    letters.write_letters_dataset(data, REPO_ID, preset.letters, preset.n_per_letter, seed=0, progress=False)
    jobs = [TrainJob(head, {**MODEL, **extra}, REPO_ID, data, work / name, 0, preset.batch_size, preset.steps)
            for name, (head, extra) in {**POLICIES, **PI_POLICIES}.items()]  # fmt: skip
    paths = dict(zip({**POLICIES, **PI_POLICIES}, train_all(jobs, preset.workers, launcher), strict=True))
    results = {
        letter: evaluate_latent_frechet(
            list(paths.values()),
            WritingEnvConfig(letter=letter),
            REPO_ID,
            data,
            OBS_SCALES,
            PLANT_SCALES,
            policy_names=list(paths),
            n_episodes=preset.n_episodes,
            seed=EVAL_SEED,
            noise_keys=["observation.state"],  # the pen position; the letter token stays clean
            hold_demo_end=True,  # the letters end at rest (HOLD_STEPS), so holding their last latent is exact
            batch_size=preset.n_episodes,
            command=command,
            progress=False,
        )
        for letter in preset.letters
    }
    dataset = LeRobotDataset(REPO_ID, root=data)
    skills = {name: skills_per_letter(path, dataset) for name, path in paths.items()}
    meta = provenance(command, start, ("lerobot_latentfb",))
    result = {"benchmark": "writing", "preset": preset_name, "preset_config": asdict(preset), **meta,
              "latentfb_overrides": EARLIER_LATENTFB, "model": MODEL, "results": results, "skills": skills}  # fmt: skip
    return save(result, output_dir)


def skills_per_letter(path: Path, dataset: LeRobotDataset) -> dict[str, int]:
    """Distinct skills of the posterior segmentation q(δ|z,u) over all demos of each letter."""
    checkpoint = load_policy("writing", path, None, "cpu", skills=True)
    episodes = encode_episodes(checkpoint, dataset, "posterior", progress=False)
    names, usage = usage_by_task([e.skills for e in episodes], [e.task for e in episodes], MODEL["n_skills"])
    return {task: int((row > 0).sum()) for task, row in zip(names, usage, strict=True)}


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    p = result["preset_config"]
    lines = [
        "# Writing benchmark: MDN vs LatentFB on synthetic letters (§IV-E, §IV-F)",
        "",
        *header(result),
        "",
        f"Data: synthetic letters {', '.join(p['letters'])} ({p['n_per_letter']} samples each, seed 0; "
        "`datasets/letters.py`, not the UCI recordings), state = pen position ⊕ one-hot letter. Models: "
        f"{MODEL['n_skills']} skills, latent {MODEL['latent_dim']}, MLP {MODEL['hidden_dims']} + LSTM over the last "
        f"{MODEL['n_obs_steps']} frames, {p['steps']} "
        f"steps of batch {p['batch_size']}, lr {MODEL['optimizer_lr']}, training seed 0 (one model per head). "
        f"LatentFB loss weights {result['latentfb_overrides']}. Eval: `--env.type=writing` (episode = template "
        f"length + 25 steps), {p['n_episodes']} episodes per letter and scale, seeds {EVAL_SEED}+, deterministic "
        "execution (mean latent, argmax skill, mean action), so at σ = 0 all episodes of a letter coincide.",
        "",
    ]
    results = result["results"]
    lines += tables(results, result["skills"]) + comparison(results)
    if PI1 in next(iter(results.values()))["policies"]:  # results.json files from before the PI arms have none
        lines += pi_lines(results, p["n_episodes"])
    lines += ["![relative latent Fréchet per time step](results.png)", ""]
    plot(results, output_dir / "results.png")
    path = output_dir / "RESULTS.md"
    path.write_text("\n".join(lines))
    return path


def tables(results: dict[str, dict], skills: dict[str, dict[str, int]]) -> list[str]:
    o, p = OBS_SCALES[-1], PLANT_SCALES[-1]
    lines = [
        "## Task completion",
        "",
        "Success: the pen ends within 0.6 of the template's end point (coarse: an `o` ends where it starts). "
        "Final displacement: mean ‖u‖ over the last 10 steps (demos: 0, they end at rest; the paper's 'stops "
        "appropriately').",
        "",
        f"| letter | policy | success σ=0 | final displ. σ=0 | success obs σ={o:g} | final displ. obs σ={o:g} "
        f"| success plant σ={p:g} | final displ. plant σ={p:g} |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for letter, result in results.items():
        for name, r in result["policies"].items():
            ob, pl = r["observation"], r["plant"]
            lines.append(
                f"| {letter} | {name} | {100 * ob['success'][0]:.0f}% | {ob['final_displacement'][0]:.4f} | "
                f"{100 * ob['success'][-1]:.0f}% | {ob['final_displacement'][-1]:.4f} | "
                f"{100 * pl['success'][-1]:.0f}% | {pl['final_displacement'][-1]:.4f} |"
            )
    lines += [
        "",
        "## Latent Fréchet distance (Fig. 6)",
        "",
        "Per time step, squared Fréchet distance between Gaussians of the rollout latents and of the policy's "
        "OWN encoding of the letter's demos (held at their final, resting latent after they end); mean over "
        "steps ÷ tr Σ of that policy's demo latents (latent spaces differ per policy, so raw values are not "
        "comparable across policies; raw means in brackets).",
        "",
        f"| letter | policy | σ=0 | obs σ={o:g} | plant σ={p:g} |",
        "|---|---|---|---|---|",
    ]
    for letter, result in results.items():
        for name, r in result["policies"].items():
            cells = [
                f"{s['frechet_mean_relative'][i]:.3g} [{s['frechet_mean'][i]:.3g}]"
                for s, i in ((r["observation"], 0), (r["observation"], -1), (r["plant"], -1))
            ]
            lines.append(f"| {letter} | {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Skills",
        "",
        "Posterior segmentation q(δ|z,u) of the demos (`skill_stats`): distinct skills over all demos of the "
        "letter, and per demo episode (mean); executed skills (argmax p(δ|z)) per rollout episode at σ = 0.",
        "",
        "| letter | policy | skills over the letter's demos | per demo | executed per rollout σ=0 |",
        "|---|---|---|---|---|",
    ]
    for letter, result in results.items():
        for name, r in result["policies"].items():
            executed = r["observation"]["skills_used"][0]
            lines.append(
                f"| {letter} | {name} | {skills[name][letter]} | {r['demo_skills_used']:.1f} | {executed:.1f} |"
            )
    return lines


def targets(results: dict[str, dict]) -> list[str]:
    """Mean over letters: final displacement ratio at σ=0, and the last-step relative Fréchet distance
    (÷ each policy's demo latent variance) under the largest observation noise."""

    def mean(policy: str, metric) -> float:
        return float(np.mean([metric(r["policies"][policy]) for r in results.values()]))

    disp = {p: mean(p, lambda r: r["observation"]["final_displacement"][0]) for p in ("LatentFB", "MDN")}
    last = {
        p: mean(p, lambda r: r["observation"]["frechet_final"][-1] / r["demo_latent_variance"])
        for p in ("LatentFB", "MDN")
    }
    ratio = disp["LatentFB"] / disp["MDN"]
    return [
        f"- LatentFB final displacement ≤ 1/3 of MDN's: {disp['LatentFB']:.4f} vs {disp['MDN']:.4f} (ratio "
        f"{ratio:.2f}) → {'met' if ratio <= 1 / 3 else 'NOT met'}",
        f"- last-step relative latent Fréchet under the largest observation noise, LatentFB below MDN: "
        f"{last['LatentFB']:.3f} vs {last['MDN']:.3f} → {'met' if last['LatentFB'] < last['MDN'] else 'NOT met'}",
    ]


def comparison(results: dict[str, dict]) -> list[str]:
    """How often LatentFB beats MDN, per metric, over the letters (computed, not written by hand)."""

    def count(metric) -> str:
        wins = sum(metric(r["policies"]["LatentFB"]) < metric(r["policies"]["MDN"]) for r in results.values())
        return f"{wins}/{len(results)}"

    return [
        "",
        "## LatentFB vs MDN (letters where LatentFB is lower)",
        "",
        f"- final displacement at σ=0: {count(lambda r: r['observation']['final_displacement'][0])}",
        f"- relative latent Fréchet at the largest observation noise: "
        f"{count(lambda r: r['observation']['frechet_mean_relative'][-1])}",
        f"- relative latent Fréchet at the largest plant noise: "
        f"{count(lambda r: r['plant']['frechet_mean_relative'][-1])}",
        f"- failures at σ=0 (1 − success): {count(lambda r: 1 - r['observation']['success'][0])}",
        "",
        "## Targets (from the issue; computed)",
        "",
        *targets(results),
        "",
        "## Shortfalls",
        "",
        "- Synthetic letters from a switching P-controller (not the UCI human recordings), one training seed, "
        "short training on a shared 2-core CPU: differences between single models are anecdotal.",
        f"- Both heads share the encoder: MLP {MODEL['hidden_dims']} + LSTM over {MODEL['n_obs_steps']} frames "
        "(the paper's MDN baseline uses an MLP + LSTM too, with a longer history).",
        "- Success is a coarse end-point test; it does not score the letter's shape.",
        "- Fréchet distances are squared distances of Gaussian fits with few rollout episodes; at σ = 0 the "
        "deterministic rollouts coincide, so the rollout covariance there is zero.",
        "",
    ]


def pi_lines(results: dict[str, dict], n_episodes: int) -> list[str]:
    """Issue 18's writing target: PI's last-step relative latent Fréchet ≤ P's, under the largest observation and
    the largest plant noise (mean over letters, and per letter), both read one frame."""

    def last(r: dict[str, Any], sweep: str) -> float:
        return r[sweep]["frechet_final"][-1] / r["demo_latent_variance"]

    o, p = OBS_SCALES[-1], PLANT_SCALES[-1]
    lines = ["## The latent PI controller vs the P law (issue 18)", "",
             "Both LatentFB, one frame per step (no LSTM: `controller=pi` takes its window from the integral), "
             "otherwise as LatentFB above. Last-step latent Fréchet ÷ tr Σ_demo (the follow-up's claim: PI keeps the "
             "deployment trajectory closer to the training trajectory).", "",
             f"| letter | success σ=0 P / PI | final displ. σ=0 P / PI | last-step Fréchet obs σ={o:g} P / PI | "
             f"last-step Fréchet plant σ={p:g} P / PI |", "|---|---|---|---|---|"]  # fmt: skip
    for letter, result in results.items():
        a, b = result["policies"][P1], result["policies"][PI1]
        lines.append(f"| {letter} | {100 * a['observation']['success'][0]:.0f}% / "
                     f"{100 * b['observation']['success'][0]:.0f}% | {a['observation']['final_displacement'][0]:.4f}"
                     f" / {b['observation']['final_displacement'][0]:.4f} | {last(a, 'observation'):.3g} / "
                     f"{last(b, 'observation'):.3g} | {last(a, 'plant'):.3g} / {last(b, 'plant'):.3g} |")  # fmt: skip
    lines.append("")
    for sweep, sigma in (("observation", o), ("plant", p)):
        mp = float(np.mean([last(r["policies"][P1], sweep) for r in results.values()]))
        mpi = float(np.mean([last(r["policies"][PI1], sweep) for r in results.values()]))
        wins = sum(last(r["policies"][PI1], sweep) <= last(r["policies"][P1], sweep) for r in results.values())
        lines.append(f"- target, {sweep} noise σ={sigma:g}: PI's last-step relative latent Fréchet ≤ P's (mean over "
                     f"letters): {mpi:.3f} vs {mp:.3f} → {'met' if mpi <= mp else 'NOT met'} (PI ≤ P on {wins}/"
                     f"{len(results)} letters)")  # fmt: skip
    return [*lines, f"- one training seed per arm and {n_episodes} episodes per letter and σ: a difference between two "
            "single models is anecdotal, not a seed-level verdict", ""]  # fmt: skip


def plot(results: dict[str, dict], path: Path) -> None:
    """Relative latent Fréchet per time step at σ = 0 (dashed) and the largest σ, per letter and sweep."""
    fig, axes = plt.subplots(2, len(results), figsize=(3.2 * len(results), 5.5), sharex="col", squeeze=False)
    for col, (letter, result) in enumerate(results.items()):
        for row, sweep in enumerate(("observation", "plant")):
            ax = axes[row][col]
            for k, (name, r) in enumerate(result["policies"].items()):
                s, colour = r[sweep], f"C{k}"
                for i, style in ((0, "--"), (-1, "-")):
                    curve = np.maximum(np.asarray(s["frechet"][i]) / r["demo_latent_variance"], 1e-6)
                    ax.plot(curve, style, color=colour, label=f"{name} σ={s['scales'][i]:g}")
            ax.set(yscale="log", title=f"'{letter}', {sweep} noise", xlabel="time step" if row else None)
            ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("Fréchet / tr Σ_demo")
    axes[1][0].set_ylabel("Fréchet / tr Σ_demo")
    axes[0][-1].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="default",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: Path("benchmarks/writing") if preset == "default" else Path("outputs/writing") / preset,
    work_dir=Path("outputs/bench/writing"),
)

"""`latentfb-bench --benchmark=writing` (§IV-E, Fig. 4; §IV-F, Fig. 6): MDN vs LatentFB (MDN+FB+SW) on synthetic
letters.

synthetic letters (one-hot letter token) → train both heads for a fixed budget (`jobs.train_all`: same data,
seed, steps) → per letter, `evaluate_latent_frechet` on `--env.type=writing` with matched
episode seeds under observation noise (pen position only) and plant noise → skills per letter from the posterior
segmentation of the demos (`skill_stats.usage_by_task`) → RESULTS.md, results.json and results.png (default
benchmarks/writing).

`--preset=pi_seeds` (issue 18's writing target at the training-seed level): only the LatentFB-P / LatentFB-PI pair,
8 training seeds each, every model trained to its held-out plateau on letters of another generator seed; its report
(benchmarks/writing/pi_seeds) gives each model's scores and seed-level intervals of PI − P.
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
from lerobot_latentfb.benchmarks.jobs import TrainJob, run_jobs, train_all, training_summary
from lerobot_latentfb.datasets import letters
from lerobot_latentfb.envs.writing import WritingEnvConfig
from lerobot_latentfb.evaluation.latent_frechet import evaluate_latent_frechet
from lerobot_latentfb.evaluation.latents import encode_episodes
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.evaluation.paired import crossed_interval, verdict
from lerobot_latentfb.evaluation.skill_stats import usage_by_task
from lerobot_latentfb.provenance import header, provenance, started
from lerobot_latentfb.reports.intervals import target_verdict, verdict_of
from lerobot_latentfb.training import Plateau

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
    seeds: tuple[int, ...] = (0,)  # training seeds per arm
    pi_only: bool = False  # only the P / PI pair (PI_POLICIES): issue 18's seed-level comparison
    plateau: Plateau | None = None  # train to the held-out plateau (instead of `steps`) on the validation letters
    n_val_per_letter: int = 0  # held-out letters for the plateau (generator seed VAL_SEED, not the training seed 0)


VAL_SEED = 1  # the held-out letters' generator seed: other samples of the same templates
PRESETS = {
    "default": Preset(),  # the committed benchmarks/writing results
    # the pipeline in seconds (tests)
    "tiny": Preset(letters=("a", "o"), n_per_letter=2, steps=10, n_episodes=2, batch_size=32, workers=1),
    # Issue 18's writing target at the training-seed level: 8 seeds per arm (the seed-level issue's headline count),
    # each model at its held-out plateau (the default preset's fixed 4000 steps would favour the faster learner).
    "pi_seeds": Preset(seeds=tuple(range(8)), pi_only=True, n_val_per_letter=10,
                       plateau=Plateau(eval_every=500, patience=4, min_steps=2000, max_steps=40000)),
    "pi_tiny": Preset(letters=("a", "o"), n_per_letter=2, n_episodes=2, batch_size=32, workers=1, seeds=(0, 1),
                      pi_only=True, n_val_per_letter=1, plateau=Plateau(eval_every=5, patience=1, min_steps=5,
                                                                        max_steps=10)),
}  # fmt: skip


def models(preset: Preset) -> dict[str, tuple[str, int]]:
    """The preset's models by name → (policy, training seed); with several seeds a name ends with " s<seed>" (one
    seed keeps the policy's name: the default preset's committed results.json)."""
    policies = PI_POLICIES if preset.pi_only else {**POLICIES, **PI_POLICIES}
    if preset.seeds == (0,):
        return {name: (name, 0) for name in policies}
    return {f"{name} s{seed}": (name, seed) for name in policies for seed in preset.seeds}


def run(preset_name: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    preset, start = PRESETS[preset_name], started()
    datasets.disable_progress_bars()
    torch.set_num_threads(1)  # the machine is shared; one core for this job
    work = work_dir / preset_name
    # The letters are rewritten (the writer needs a fresh folder; generation is seeded, so they are the same letters);
    # finished models are kept, and a rerun reuses those trained from the same job (`jobs.reusable`).
    data, val = work / "data", None
    shutil.rmtree(data, ignore_errors=True)
    letters.write_letters_dataset(data, REPO_ID, preset.letters, preset.n_per_letter, seed=0, progress=False)
    if preset.n_val_per_letter:
        val = work / "val"
        shutil.rmtree(val, ignore_errors=True)
        letters.write_letters_dataset(val, REPO_ID, preset.letters, preset.n_val_per_letter, VAL_SEED, progress=False)
    named, policies = models(preset), {**POLICIES, **PI_POLICIES}
    jobs = [TrainJob(policies[policy][0], {**MODEL, **policies[policy][1]}, REPO_ID, data, work / name, seed,
                     preset.batch_size, preset.steps, plateau=preset.plateau, val_root=val)
            for name, (policy, seed) in named.items()]  # fmt: skip
    paths = dict(zip(named, train_all(jobs, preset.workers, launcher), strict=True))
    calls = [(letter, list(paths.values()), list(paths), data, preset.n_episodes, command) for letter in preset.letters]
    results = dict(
        zip(preset.letters, run_jobs(letter_frechet, calls, preset.workers, launcher, "letters"), strict=True)
    )
    dataset = LeRobotDataset(REPO_ID, root=data)
    skills = {name: skills_per_letter(path, dataset) for name, path in paths.items()}
    meta = provenance(command, start, ("lerobot_latentfb",))
    result = {"benchmark": "writing", "preset": preset_name, "preset_config": asdict(preset), **meta,
              "latentfb_overrides": EARLIER_LATENTFB, "model": MODEL, "results": results, "skills": skills}  # fmt: skip
    if preset.plateau is not None:
        result["training"] = {name: training_summary(path.parent) for name, path in paths.items()}
        result["policy_of"] = {name: policy for name, (policy, _) in named.items()}
    return save(result, output_dir)


def letter_frechet(letter: str, paths: list[Path], names: list[str], data: Path, n_episodes: int,
                   command: str) -> dict[str, Any]:  # fmt: skip
    """Every policy's latent Fréchet curves on one letter (`evaluate_latent_frechet`): one job of `run_jobs`."""
    torch.set_num_threads(1)
    return evaluate_latent_frechet(
        paths,
        WritingEnvConfig(letter=letter),
        REPO_ID,
        data,
        OBS_SCALES,
        PLANT_SCALES,
        policy_names=names,
        n_episodes=n_episodes,
        seed=EVAL_SEED,
        noise_keys=["observation.state"],  # the pen position; the letter token stays clean
        hold_demo_end=True,  # the letters end at rest (HOLD_STEPS), so holding their last latent is exact
        batch_size=n_episodes,
        command=command,
        progress=False,
    )


def skills_per_letter(path: Path, dataset: LeRobotDataset) -> dict[str, int]:
    """Distinct skills of the posterior segmentation q(δ|z,u) over all demos of each letter."""
    checkpoint = load_policy("writing", path, None, "cpu", skills=True)
    episodes = encode_episodes(checkpoint, dataset, "posterior", progress=False)
    names, usage = usage_by_task([e.skills for e in episodes], [e.task for e in episodes], MODEL["n_skills"])
    return {task: int((row > 0).sum()) for task, row in zip(names, usage, strict=True)}


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    p = result["preset_config"]
    if p.get("pi_only"):  # results.json files from before the field have all four policies
        return write_pi_seeds_report(result, output_dir)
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
        "## Goals (each computed from the results above)",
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
    lines = ["## The latent PI controller vs the P law", "",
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
        lines.append(f"- goal, {sweep} noise σ={sigma:g}: PI's last-step relative latent Fréchet ≤ P's (mean over "
                     f"letters): {mpi:.3f} vs {mp:.3f} → {'met' if mpi <= mp else 'NOT met'} (PI ≤ P on {wins}/"
                     f"{len(results)} letters)")  # fmt: skip
    return [*lines, f"- one training seed per arm and {n_episodes} episodes per letter and σ: a difference between two "
            "single models is anecdotal, not a seed-level verdict", ""]  # fmt: skip


# The seed-level scores of `--preset=pi_seeds`: (name, per-letter score of one model, higher is better, bounds of a
# difference). The Fréchet rows are issue 18's writing target; success at σ = 0 says whether either arm writes.
PI_METRICS = (
    ("success σ=0", lambda r: r["observation"]["success"][0], True, (-1.0, 1.0)),
    (f"last-step Fréchet obs σ={OBS_SCALES[-1]:g}", lambda r: r["observation"]["frechet_final"][-1]
     / r["demo_latent_variance"], False, (-np.inf, np.inf)),
    (f"last-step Fréchet plant σ={PLANT_SCALES[-1]:g}", lambda r: r["plant"]["frechet_final"][-1]
     / r["demo_latent_variance"], False, (-np.inf, np.inf)),
)  # fmt: skip


def seed_scores(result: dict[str, Any], policy: str, metric) -> np.ndarray:
    """(training seeds, letters): `metric` of each of `policy`'s models on each letter."""
    names = [name for name, p in result["policy_of"].items() if p == policy]
    return np.array([[metric(r["policies"][n]) for r in result["results"].values()] for n in names], dtype=np.float64)


def write_pi_seeds_report(result: dict[str, Any], output_dir: Path) -> Path:
    """`--preset=pi_seeds`: each model's scores, then PI − P at the training-seed level (`paired.crossed_interval`
    over the seeds × letters table, the letters in place of episode seeds) and issue 18's writing targets."""
    p, results, training = result["preset_config"], result["results"], result["training"]
    capped = [name for name, t in training.items() if t["plateau_step"] is None]
    plateau = p["plateau"]
    lines = [
        "# Writing benchmark: the latent PI controller vs the P law, at the training-seed level", "",
        *header(result), "",
        f"Data: synthetic letters {', '.join(p['letters'])} ({p['n_per_letter']} samples each, generator seed 0; "
        f"`datasets/letters.py`). Held-out letters for the plateau: {p['n_val_per_letter']} per letter, generator "
        f"seed {VAL_SEED}. Arms: LatentFB with the P law and with the PI controller, both reading one frame per step "
        f"(`controller=pi` takes its window from the integral), otherwise as the default preset's LatentFB "
        f"({MODEL['n_skills']} skills, latent {MODEL['latent_dim']}, loss weights {result['latentfb_overrides']}, "
        f"deterministic execution). Training seeds {list(p['seeds'])} per arm, batch {p['batch_size']}, each to its "
        f"held-out plateau (a check every {plateau['eval_every']} steps, patience {plateau['patience']}, at least "
        f"{plateau['min_steps']}, cap {plateau['max_steps']}). Eval: `--env.type=writing`, {p['n_episodes']} episodes "
        f"per letter and σ, seeds {EVAL_SEED}+, the same for every model. Fréchet: the last step's latent Fréchet "
        "distance ÷ tr Σ of the model's own demo latents (the default preset's report says how it is computed).", "",
        "## Training", "",
        f"{len(training) - len(capped)} of {len(training)} models stopped at their held-out plateau"
        + (f"; at the cap: {', '.join(capped)}." if capped else "."), "",
        "| model | plateau step | kept step | steps trained |", "|---|---|---|---|",
        *[f"| {n} | {t['plateau_step'] if t['plateau_step'] is not None else 'cap'} | {t['kept_step']} | {t['steps']} |"
          for n, t in training.items()], "",
        "## Each model (mean over letters)", "",
        "| model | " + " | ".join(name for name, *_ in PI_METRICS) + " |", "|---|" + "---|" * len(PI_METRICS),
    ]  # fmt: skip
    for name in result["policy_of"]:
        cells = [np.mean([metric(r["policies"][name]) for r in results.values()]) for _, metric, *_ in PI_METRICS]
        lines.append(f"| {name} | {100 * cells[0]:.0f}% | " + " | ".join(f"{c:.3g}" for c in cells[1:]) + " |")
    lines += ["", "## PI − P at the training-seed level", "",
              "95% intervals of the mean difference over the seeds × letters table (`paired.crossed_interval`: the "
              "two arms' seed spreads add, the letters are shared), so the seed-to-seed spread sets the width.", "",
              "The medians over models (each model's mean over letters) say whether a mean is one model's: a pen "
              "that runs away under plant noise gives a Fréchet distance orders of magnitude above the others.", "",
              "| score | P | PI | PI − P | verdict (PI against P) | median P / PI |",
              "|---|---|---|---|---|---|"]  # fmt: skip
    found = {}
    for name, metric, higher, bounds in PI_METRICS:
        a, b = seed_scores(result, P1, metric), seed_scores(result, PI1, metric)
        d = crossed_interval(b, a, bounds=bounds)
        found[name] = {**d, "verdict": verdict(d["low"], d["high"], higher)}
        low, high = ("—", "—") if d["low"] is None else (f"{d['low']:+.3g}", f"{d['high']:+.3g}")
        median = f"{np.median(a.mean(axis=1)):.3g} / {np.median(b.mean(axis=1)):.3g}"
        lines.append(
            f"| {name} | {a.mean():.3g} | {b.mean():.3g} | {d['mean']:+.3g} [{low}, {high}] | "
            f"{verdict_of(found[name], bool(capped))} | {median} |"
        )
    lines += ["", "## Goals (each computed from the tables above)", ""]
    for name, *_ in PI_METRICS[1:]:
        d = found[name]
        ok = d["mean"] <= 0 and d["verdict"] != "worse"
        lines.append(
            f"- PI's {name} ≤ P's (read as: the difference is ≤ 0 and not detectably positive): "
            f"{d['mean']:+.3g} → {target_verdict(ok, capped)}"
        )
    lines += ["", "![each model's last-step Fréchet](results.png)", ""]
    plot_pi_seeds(result, output_dir / "results.png")
    path = output_dir / "RESULTS.md"
    path.write_text("\n".join(lines))
    return path


def plot_pi_seeds(result: dict[str, Any], path: Path) -> None:
    """Each model's last-step relative Fréchet (mean over letters) per arm, one panel per noise sweep."""
    fig, axes = plt.subplots(1, 2, figsize=(7, 3.4))
    for ax, (name, metric, *_) in zip(axes, PI_METRICS[1:], strict=True):
        for k, arm in enumerate((P1, PI1)):
            values = seed_scores(result, arm, metric).mean(axis=1)
            ax.scatter(np.full(len(values), k) + np.linspace(-0.1, 0.1, len(values)), values, color=f"C{k}")
        ax.set(xticks=[0, 1], xticklabels=["P", "PI"], yscale="log", title=name, ylabel="Fréchet / tr Σ_demo")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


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


COMMITTED = {"default": Path("benchmarks/writing"), "pi_seeds": Path("benchmarks/writing/pi_seeds")}  # the reports
BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="default",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: COMMITTED.get(preset, Path("outputs/writing") / preset),
    work_dir=Path("outputs/bench/writing"),
)

"""`latentfb-bench --benchmark=fetchpush` (the default): the paper's FetchPush experiments (§IV-D, Tables IV–VI,
Fig. 5) as one reproducible pipeline (presets demo, quick, full), and the powered study (`study.py`: study,
study_tiny).

collect clean and DART expert demos → train every variant at its head's shipped defaults (HEAD_DEFAULTS, chosen
by the study) to its held-out plateau → evaluate all of them with `evaluate_robustness` on the same episode seeds
at every noise scale, the noise std being the clean demos' → aggregate over training seeds → RESULTS.md + PNGs.
The models, arms and their cache are `fetchpush_arms`'s, shared with the study: quick and study use the same
protocol, so they share their models.
"""

import json
import shutil
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.utils.constants import OBS_STATE

from lerobot_latentfb.benchmarks import fetchpush_options, study
from lerobot_latentfb.benchmarks.core import EVAL_SEED, Benchmark, save
from lerobot_latentfb.benchmarks.fetchpush_arms import (
    REPO_ID,
    Arm,
    Protocol,
    collect_both,
    evaluate_all,
    open_cache,
    shipped,
    train_job,
    train_models,
    variant,
)  # fmt: skip
from lerobot_latentfb.benchmarks.jobs import (
    collect_demos,
    held_out_action_error,
    robustness,
    run_jobs,
    train,
    training_summary,
)
from lerobot_latentfb.configuration_latentfb import HEAD_DEFAULTS
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig, push_failure
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.robustness import PAPER_SCALES
from lerobot_latentfb.provenance import provenance, started
from lerobot_latentfb.reports.fetchpush_report import write_results
from lerobot_latentfb.reports.options_report import write_options_report
from lerobot_latentfb.reports.study_report import write_study
from lerobot_latentfb.training import Plateau


@dataclass(frozen=True)
class Run:
    """One trained model: a head, its number of skills, a data fraction and a training seed."""

    head: str
    n_skills: int
    fraction: float
    seed: int

    @property
    def name(self) -> str:
        return f"{self.head}_C{self.n_skills}_f{int(self.fraction * 100)}_s{self.seed}"

    @property
    def arm(self) -> Arm:
        """The pipeline's arm: this head at its shipped defaults with `n_skills`, trained on the DART demos."""
        return shipped(self.head, "dart", self.fraction, **({"n_skills": self.n_skills} if self.head != "bc" else {}))


@dataclass
class Preset:
    """Sizes of one benchmark run (`demo`, `quick`, `full`)."""

    n_demos: int  # expert episodes attempted (training seeds 0 … n_demos − 1); failures are dropped
    skills_grid: tuple[int, ...]  # (a) number of skills for mdn and latentfb
    fractions: tuple[float, ...]  # (b) training-set fractions for bc, mdn(10), latentfb(20)
    seeds: tuple[int, ...]  # training seeds (the paper: 5 models per setting)
    noise_scales: tuple[float, ...]
    n_eval_episodes: int  # per scale; the same seeds for every model and scale
    experiments: tuple[str, ...] = ("skills", "fractions", "ablation")
    workers: int = 2  # parallel training / evaluation processes (one torch thread each)
    execution_noise: float = 0.3  # DART demos: execution-noise std while collecting (the study's coverage finding)
    val_fraction: float = 0.1  # last episodes held out for the plateau criterion
    batch_size: int = 256
    plateau: Plateau = Plateau()  # train until held-out loss and action error stop improving
    export_checkpoints: bool = False  # also copy every evaluated model into output_dir/checkpoints (the demo's)

    @property
    def protocol(self) -> Protocol:
        return Protocol(self.n_demos, self.execution_noise, self.val_fraction, self.batch_size, self.plateau)


QUICK_SCALES = (0.0, 0.1, 0.2, 0.3)
# The demo's live model (a fresh clone, minutes): 300 demos and a shorter plateau window, capped at 8000 steps.
DEMO_PLATEAU = Plateau(eval_every=500, patience=4, min_steps=2000, max_steps=8000)
# The committed models `make demo` evaluates: written by `--preset=demo_models` (checkpoints/, results.json).
DEMO_MODELS = Path("benchmarks/fetchpush/demo_models")
HEADLINE_PLATEAU = Plateau(max_steps=80000)  # the reliability runs' cap (40000 stopped a third of quick's models)
PRESETS = {
    # `make demo`: the committed demo_models evaluated exactly as the headline evaluates its models (its episode
    # seeds, σ grid and noise reference: quick's), and one LatentFB(20) trained live on `n_demos` fresh DART demos to
    # `plateau`, so the user sees training work; the live model enters no comparison.
    "demo": Preset(300, (), (), (0, 1, 2), QUICK_SCALES, 100, ("demo",), plateau=DEMO_PLATEAU),
    # The headline's LatentFB(20) and MDN(20) of training seeds 0-2, trained under its protocol (so the same models:
    # training is deterministic; run it with the headline's --work_dir and it trains nothing) and committed as small
    # checkpoints for the demo.
    "demo_models": Preset(1000, (), (), (0, 1, 2), QUICK_SCALES, 100, ("demo",), plateau=HEADLINE_PLATEAU,
                          export_checkpoints=True),
    "quick": Preset(1000, (10, 20), (0.25, 1.0), (0, 1, 2), QUICK_SCALES, 100),
    # Issue 17 §4's headline: every head at its shipped defaults (C = 20; BC), 8 training seeds each (the seed-level
    # issue's count for a headline claim), to the held-out plateau under the reliability runs' 80000-step cap (40000
    # stopped a third of quick's models), on quick's eval episodes. Its protocol is the reliability presets', so it
    # shares their cache root (their DART demos; their models are tuning seeds 10-17, these are 0-7).
    "headline": Preset(1000, (), (), tuple(range(8)), QUICK_SCALES, 100, ("headline",), plateau=HEADLINE_PLATEAU),
    "full": Preset(2000, (5, 10, 20, 100), (0.25, 0.5, 0.75, 1.0), (0, 1, 2, 3, 4), PAPER_SCALES, 100),
}  # fmt: skip


def plan(preset: Preset) -> dict[str, list[Run]]:
    """Which runs each experiment needs; identical runs are shared between experiments."""
    runs: dict[str, list[Run]] = {}
    for seed in preset.seeds:
        if "demo" in preset.experiments:
            runs.setdefault("demo", []).extend([Run("latentfb", 20, 1.0, seed), Run("mdn", 20, 1.0, seed)])
        if "skills" in preset.experiments:
            runs.setdefault("skills", []).extend(
                Run(head, c, 1.0, seed) for head in ("mdn", "latentfb") for c in preset.skills_grid
            )
        if "fractions" in preset.experiments:
            variants = (("bc", 1), ("mdn", 10), ("latentfb", 20))
            runs.setdefault("fractions", []).extend(
                Run(head, c, f, seed) for f in preset.fractions for head, c in variants
            )
        if "ablation" in preset.experiments:
            runs.setdefault("ablation", []).extend(Run(h, 20, 1.0, seed) for h in ("mdn", "mdn_fb", "latentfb"))
        if "headline" in preset.experiments:
            heads = [Run(h, 20, 1.0, seed) for h in ("latentfb", "mdn_fb", "mdn")]
            runs.setdefault("headline", []).extend([*heads, Run("bc", 1, 1.0, seed)])
    return runs


def unique_runs(experiments: dict[str, list[Run]]) -> list[Run]:
    """Every run the experiments need, once each, by name."""
    return sorted({r for runs in experiments.values() for r in runs}, key=lambda r: r.name)


def mean_std(values: list[float]) -> tuple[float, float | None]:
    """Mean and sample SD (ddof = 1) over training seeds; no SD for one seed."""
    return float(np.mean(values)), float(np.std(values, ddof=1)) if len(values) > 1 else None


def aggregate(runs: list[Run], per_run: dict[str, dict[str, Any]], key) -> dict[Any, dict[str, Any]]:
    """Group runs by `key(run)` and give mean ± std over training seeds of success@0 and AUC."""
    groups: dict[Any, list[Run]] = {}
    for run in runs:
        groups.setdefault(key(run), []).append(run)
    table = {}
    for group, members in groups.items():
        res = [per_run[r.name] for r in members]
        table[group] = {
            "success0": mean_std([r["success"][0] for r in res]),
            "auc": mean_std([r["auc"] for r in res]),
            "curve": np.mean([r["success"] for r in res], axis=0).tolist(),
            "n_models": len(members),
        }
    return table


def run_benchmark(
    preset_name: str,
    output_dir: Path,
    work_dir: Path,
    command: str,
    preset: Preset | None = None,
    launcher: str = "local",
) -> dict[str, Any]:
    """Everything: collect, train, evaluate, aggregate; writes results.json into `output_dir`. `launcher`: where
    the train and evaluate jobs run (`jobs.run_jobs`: a local process pool, or Ray)."""
    preset = preset or PRESETS[preset_name]
    start = started()
    root = open_cache(work_dir, preset.protocol)
    data = collect_both(root, preset.protocol)
    experiments = plan(preset)
    unique = unique_runs(experiments)
    models = list({r.arm.model.with_seed(r.seed) for r in unique})
    train_models(models, preset.protocol, data, root, preset.workers, "training models", launcher)
    train_seconds = time.time() - start["start"]
    arms = list({r.arm.label: r.arm for r in unique}.values())
    evaluated = evaluate_all(arms, preset.noise_scales, root, EVAL_SEED, preset.n_eval_episodes, data["clean"][0],
                             True, preset.seeds, preset.workers, "robustness sweeps", launcher)  # fmt: skip
    per_run = {r.name: evaluated[r.arm.label][r.seed]["policies"][f"{r.arm.label}_s{r.seed}"] for r in unique}
    training = {r.name: training_summary(root / "train" / r.arm.model.with_seed(r.seed).name) for r in unique}
    # the headline's diagnostics, before assemble, which reads the wall time
    diagnostics = (
        {
            "failures": failure_modes(unique, arms, preset, root, data["clean"][0], launcher),
            "action_error": action_errors(unique, preset, root, data),
        }
        if "headline" in experiments
        else {}
    )
    result = {**assemble(preset_name, preset, command, start, experiments, per_run, evaluated["expert"][0], training,
                         data["dart"][1], train_seconds), **diagnostics}  # fmt: skip
    if preset.export_checkpoints:
        export_checkpoints(unique, root, data["clean"][0], output_dir / "checkpoints")
    return save(result, output_dir)


def failure_modes(runs: list[Run], arms: list[Arm], preset: Preset, root: Path, reference: Path,
                  launcher: str) -> dict[str, list[dict[str, Any]]]:  # fmt: skip
    """Per run, per σ: how its failed episodes failed (`fetch_push.push_failure`: the block came to the goal and
    left it, or never got there; the median last distance to the goal). The same episode seeds and noise draws as
    the robustness sweeps, swept again with each episode's states kept (the sweeps' own cache keeps outcomes only).
    Why: a collapsed LatentFB seed and a good one have the same held-out action error; this says where they part."""
    swept = evaluate_all(arms, preset.noise_scales, root, EVAL_SEED, preset.n_eval_episodes, reference, False,
                         preset.seeds, preset.workers, "failure sweeps", launcher,
                         trajectory_key=OBS_STATE)  # fmt: skip
    failures = {}
    for r in runs:
        policy = swept[r.arm.label][r.seed]["policies"][f"{r.arm.label}_s{r.seed}"]
        rows = []
        for outcomes, episodes in zip(policy["episode_success"], policy["episode_trajectories"], strict=True):
            failed = [push_failure(np.asarray(e["observation"])) for ok, e in zip(outcomes, episodes, strict=True)
                      if not ok]  # fmt: skip
            rows.append({"episodes": len(outcomes), "failed": len(failed),
                         "left_goal": sum(f["left_goal"] for f in failed),
                         "median_final_distance": float(np.median([f["final_distance"] for f in failed]))
                         if failed else None})  # fmt: skip
        failures[r.name] = rows
    return failures


def action_errors(runs: list[Run], preset: Preset, root: Path, data: dict[str, tuple[Path, int]],
                  ) -> dict[str, dict[str, float]]:  # fmt: skip
    """Per run, where its held-out action error comes from (`evaluation.action_error`), on the held-out demos its
    plateau read. Why: the held-out action error does not tell a collapsed LatentFB seed from a good one; this says
    whether the switcher's choices do (seconds per model, offline)."""
    errors = {}
    for r in runs:
        model = r.arm.model.with_seed(r.seed)
        job = train_job(model, preset.protocol, *data[model.data], root / "train" / model.name)
        errors[r.name] = held_out_action_error(job.out / "pretrained_model", REPO_ID, job.val_root or job.root,
                                               job.val_episodes)  # fmt: skip
    return errors


def assemble(preset_name: str, preset: Preset, command: str, start: dict[str, Any], experiments: dict[str, list[Run]],
             per_run: dict[str, dict[str, Any]], expert: dict[str, Any], training: dict[str, dict[str, Any]],
             n_train_episodes: int, train_seconds: float) -> dict[str, Any]:  # fmt: skip
    """results.json's content: per run its outcomes and training summary, the tables over training seeds."""
    unique = unique_runs(experiments)
    label = {"skills": lambda r: (r.head, r.n_skills), "fractions": lambda r: (r.head, r.fraction),
             "ablation": lambda r: r.head, "demo": lambda r: r.head, "headline": lambda r: r.head}  # fmt: skip
    tables = {exp: aggregate(runs, per_run, label[exp]) for exp, runs in experiments.items()}
    return {
        "preset": preset_name, "preset_config": asdict(preset), **provenance(command, start),
        "n_train_episodes": n_train_episodes, "train_seconds": train_seconds,
        "noise_scales": list(preset.noise_scales), "episode_seeds": expert["episode_seeds"],
        "head_defaults": {h: HEAD_DEFAULTS[h] for h in sorted({r.head for r in unique})},
        "runs": {r.name: {**asdict(r), "arm": r.arm.label, **{k: per_run[r.name][k] for k in RUN_KEYS},
                          **{k: v for k, v in training[r.name].items() if k != "curve"}} for r in unique},
        "expert": {k: expert["policies"]["expert"][k] for k in RUN_KEYS}, "noise_reference": expert["noise_reference"],
        "tables": {exp: {_key(k): v for k, v in t.items()} for exp, t in tables.items()}, "std_ddof": 1,
    }  # fmt: skip


def export_checkpoints(runs: list[Run], root: Path, clean: Path, out: Path) -> None:
    """Each run's evaluated checkpoint (its execution settings in config.json) as out/<run name>, and the clean
    demos' stats, the noise reference, as out/noise_reference/meta/stats.json."""
    for r in runs:
        model = r.arm.model.with_seed(r.seed)
        ckpt = variant(root / "train" / model.name / "pretrained_model", r.arm.execution,
                       root / "variants" / f"{r.arm.label}_s{r.seed}" / "pretrained_model")  # fmt: skip
        shutil.rmtree(out / r.name, ignore_errors=True)
        shutil.copytree(ckpt, out / r.name)  # symlinks of an execution variant are copied as files
    (out / "noise_reference" / "meta").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(clean / "meta" / "stats.json", out / "noise_reference" / "meta" / "stats.json")


def run_demo(preset_name: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local",
             preset: Preset | None = None, models: Path = DEMO_MODELS) -> dict[str, Any]:  # fmt: skip
    """`make demo`: the committed demo_models (`models`) and the scripted expert on the headline's episode
    seeds, σ grid and noise reference, plus one LatentFB(20) trained live (reported apart). Writes results.json."""
    preset, start = preset or PRESETS[preset_name], started()
    made_file = models / "results.json"
    if not made_file.is_file():
        raise LatentFBError(str(made_file), "the committed demo models (results.json and checkpoints/)", "no file",
                            "run from the repository's root, or make them with --preset=demo_models")  # fmt: skip
    made = json.loads(made_file.read_text())
    ckpts, reference = models / "checkpoints", models / "checkpoints" / "noise_reference"
    experiments = plan(preset)
    unique = unique_runs(experiments)
    # The live model: this head at its shipped defaults, on fresh DART demos, with a progress bar.
    live_run = Run("latentfb", 20, 1.0, 0)
    live_root = work_dir / "demo_live"
    data = live_root / f"dart{preset.execution_noise}"
    n_live = collect_demos(FetchPushEnvConfig(), data, preset.n_demos, REPO_ID, 0, preset.execution_noise)
    job = train_job(live_run.arm.model, preset.protocol, data, n_live, live_root / "train" / live_run.name)
    print(f"training {live_run.name} live on {n_live} DART demos (to its held-out plateau, cap "
          f"{preset.plateau.max_steps} steps)")  # fmt: skip
    live_ckpt = variant(train(replace(job, progress=True)), live_run.arm.execution,
                        live_root / "variants" / live_run.name / "pretrained_model")  # fmt: skip
    train_seconds = time.time() - start["start"]
    # Cached evaluations: the committed models' under the commit that made them, the live model's in its run folder
    # (a retrained live model replaces that folder, and its evaluation with it).
    grid = f"{EVAL_SEED}_{preset.n_eval_episodes}x{'-'.join(map(str, preset.noise_scales))}"
    env, cache = FetchPushEnvConfig(render_mode=None), work_dir / "demo_eval" / f"{made['commit']}_{grid}"
    rows = [(r.name, ckpts / r.name, cache / f"{r.name}.json") for r in unique]
    rows.append(("live_" + live_run.name, live_ckpt, job.out / f"robustness_{grid}.json"))
    calls = [([path], [name], env, preset.noise_scales, EVAL_SEED, preset.n_eval_episodes, reference, out)
             for name, path, out in rows]  # fmt: skip
    calls.append(([], [], env, preset.noise_scales, EVAL_SEED, preset.n_eval_episodes, reference,
                  cache / "expert.json", True))  # fmt: skip
    evaluated = run_jobs(robustness, calls, preset.workers, launcher, "robustness sweeps")
    per_run = {name: result["policies"][name] for (name, *_), result in zip(rows, evaluated[:-1], strict=True)}
    training = {r.name: {k: made["runs"][r.name][k] for k in TRAINING_KEYS} for r in unique}
    result = assemble(preset_name, preset, command, start, experiments, per_run, evaluated[-1], training,
                      made["n_train_episodes"], train_seconds)  # fmt: skip
    live = per_run["live_" + live_run.name]
    # The committed models' settings, not today's HEAD_DEFAULTS: the defaults may have changed since they were made,
    # and a row must say what its model was trained and executed with.
    today = json.loads(json.dumps(result["head_defaults"]))  # tuples as results.json writes them
    result["head_defaults"] = made["head_defaults"]
    for name in made["runs"]:
        result["runs"][name]["arm"] = made["runs"][name]["arm"]
    result.update({
        # the committed models were trained under demo_models' settings: the report's data and training lines
        "preset_config": made["preset_config"], "live_preset_config": asdict(preset),
        "models_made_by": {k: made[k] for k in ("command", "commit", "machine")},
        "defaults_changed_since": {h: sorted(k for k, v in d.items() if today[h].get(k) != v)
                                   for h, d in made["head_defaults"].items() if d != today[h]},
        "live": {"name": live_run.name, "arm": live_run.arm.label, "n_train_episodes": n_live,
                 **{k: live[k] for k in RUN_KEYS}, **training_summary(live_root / "train" / live_run.name)},
    })  # fmt: skip
    return save(result, output_dir)


RUN_KEYS = ("success", "ci_low", "ci_high", "auc", "episode_success")
TRAINING_KEYS = ("steps", "plateau_step", "kept_step", "episodes")  # training_summary's, but the curve


def _key(group: Any) -> str:
    return "/".join(str(g) for g in group) if isinstance(group, tuple) else str(group)


def run(preset: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    options = fetchpush_options.run_options
    pipeline = (study.run_study if preset in study.PRESETS else options if preset in fetchpush_options.PRESETS
                else run_demo if preset == "demo" else run_benchmark)  # fmt: skip
    return pipeline(preset, output_dir, work_dir, command, launcher=launcher)


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    preset = result["preset"]
    writer = write_study if preset in study.PRESETS else write_options_report \
        if preset in fetchpush_options.PRESETS else write_results  # fmt: skip
    return writer(result, output_dir)


def output_dir(preset: str) -> Path:
    """Where a preset's results go by default; pi_two_seeds, pi's first run, superseded by pi, is kept in the archive
    at the path it had beside pi's report (`results_index`: benchmarks/archive/ holds superseded runs)."""
    if preset == "demo":
        return Path("outputs/demo")
    if preset == "pi_two_seeds":
        return Path("benchmarks/archive/fetchpush/pi/superseded_two_seeds_cap20k")
    return Path("benchmarks/fetchpush") / preset


BENCHMARK = Benchmark(
    presets={**PRESETS, **study.PRESETS, **fetchpush_options.PRESETS},
    default_preset="quick",
    run=run,
    write_report=write_report,
    output_dir=output_dir,
    work_dir=Path("outputs/bench/fetchpush"),
    results_file=lambda preset: "study.json" if preset in study.PRESETS else "results.json",
)

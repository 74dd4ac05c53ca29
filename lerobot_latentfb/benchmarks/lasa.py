"""`latentfb-bench --benchmark=lasa`: the paper's claim on human demonstrations, LASA handwriting (issue 19).

One task-conditioned policy per head (latentfb, mdn_fb, mdn, bc at their shipped defaults, `task_encoder=table`)
learns all 26 single-shape patterns from their training demos (0–4), with several training seeds: a fixed budget of
steps with snapshots, the held-out demos' (5–6) action error logged, and the snapshot with the best success from the
training demos' starts evaluated (closed-loop selection, `Preset.steps`). Each model is evaluated on
`--env.type=lasa --env.task=all`, on the same episode seeds and noise draws for every head:
  - from the held-out demos' starts under Gaussian observation noise, σ × the training demos' per-dimension std of
    the pen position (`OBS_SCALES`): success per σ and its robustness AUC;
  - from the held-out starts under a constant sensor bias per episode (σ × the same std, `noise_kind=bias`, the
    same grid): a slowly varying disturbance, which a feedback policy should reject better than a gauss one;
  - from perturbed starts (a ring of 10% of the shape's extent around each held-out start), noise-free: the
    stable-DS anchors' test of "feedback keeps trajectories bounded";
  - under plant noise (σ × the action std on the executed displacement, `PLANT_SCALES`), noise-free observations.
    Plant noise moves a pen that wants to stop, so the env's "stopped" test fails by construction: this sweep is
    scored by the final error, not by success.
Per episode it keeps the final error (mm), the final displacement (mean ‖u‖ over the last 10 steps) and, against
the matched held-out demo, DTW and SEA (`envs/trajectory_metrics.py`), computed from the raw trajectories
(`evaluate_robustness(trajectory_key=...)`), which are not saved. Only the snapshot is chosen, on the training starts.

An execution diagnosis (`MEAN_EXECUTION`): the evaluated snapshots of the heads whose shipped execution samples, with
the mean execution instead, from the training starts at σ=0 (tuning episodes; it decides nothing).

Beside the heads: the env's reference policy (`envs.experts.LasaNearestDemos`, 5 nearest training frames) on every
sweep, the row that says whether the success test can be met by imitating these demos; Table III's skill statistics
of each skill model on the held-out demos (`jobs.skill_table`); and, for the figure runs on `FIELD_PATTERNS`, the
learned field on a grid (streamlines) with the skill executed at each point and LatentFB's skill goals decoded to pen
positions.
"""

import shutil
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import datasets
import numpy as np
import torch

from lerobot_latentfb.benchmarks.core import EVAL_SEED, SELECTION_SEED, Benchmark, save
from lerobot_latentfb.benchmarks.jobs import (
    TrainJob,
    cached_sweep,
    closed_loop_selection,
    reusable,
    robustness,
    run_jobs,
    skill_table,
    train_all,
    training_log,
    training_summary,
    variant,
)
from lerobot_latentfb.datasets.lasa import write_lasa_dataset
from lerobot_latentfb.envs.lasa import LasaEnvConfig, check_split
from lerobot_latentfb.envs.lasa_data import DEFAULT_SUBSAMPLE, HELD_OUT_DEMOS, PATTERNS, demo_positions
from lerobot_latentfb.envs.pen import FINAL_WINDOW
from lerobot_latentfb.envs.trajectory_metrics import dtw_distance, hold_last, swept_error_area
from lerobot_latentfb.evaluation.latents import decoded_goals
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.evaluation.robustness import EXPERT_NAME
from lerobot_latentfb.provenance import provenance, started
from lerobot_latentfb.reports.lasa_report import picked_last, write_report

REPO_ID = "local/lasa"
HEADS = ("latentfb", "mdn_fb", "mdn", "bc")
OBS_SCALES = (0.0, 0.02, 0.05, 0.1, 0.2)  # × the pen position's std in the training demos (≈ 15–20 mm)
PLANT_SCALES = (0.5, 1.0)  # × the displacement's std in the training demos (≈ 1 mm per step)
STATE_KEY = "observation.state"
FIGURE_RUNS = ("latentfb_s0", "mdn_s0")  # whose σ = 0 rollouts (and executed skills) the figure draws
FIELD_PATTERNS = PATTERNS[::7]  # the streamline panels: spread over the alphabetical list, not picked by results
FIELD_GRID = 25  # grid points per axis of a streamline panel
REFERENCE = "5 nearest training frames (envs.experts.LasaNearestDemos)"  # the expert row's policy, in the report
# The heads whose shipped execution samples (latentfb: z ~ q(z|o), Algorithm 1; mdn: u ~ its component): each model's
# evaluated snapshot runs again with the mean instead, from the training starts on the selection's episodes at σ=0
# (tuning episodes), beside its shipped execution on the same episodes. Issue 19 asks of a head under 90% whether it is
# undertrained or broken; most of the misses of the 40000-step run reached the target but kept moving, and this says
# whether that is the execution's noise. It decides nothing: every other table evaluates the shipped execution.
MEAN_EXECUTION = {"latentfb": (("sample_latent", False),), "mdn": (("sample_action", False),)}


@dataclass(frozen=True)
class Preset:
    patterns: tuple[str, ...] = PATTERNS  # every single-shape pattern
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)  # training seeds per head (issue: ≥ 5)
    # The held-out action error is flat (within ±5%) from ≈ 8000 steps while the closed loop still improves. Measured
    # on the σ=0 held-out starts of two earlier evaluations (the 90% check of issue 19 sends a head that misses it
    # back to training):
    #   - benchmarks/archive/lasa/superseded_min3000 (plateau floor 3000): every head stopped at 3000–9500 steps and
    #     success rose with the kept step (LatentFB 19% at 4500, 64% at 7500);
    #   - benchmarks/archive/lasa/superseded_min12000 and superseded_plateau20000 (floors 12000 and 20000, the
    #     latter 3 seeds per head): every head below 90%, while the env's 5-NN reference policy reaches it.
    # The held-out error cannot pick the step, so every head now trains a fixed budget and the snapshot with the best
    # success from the TRAINING demos' starts (`env.start=train`, episodes `SELECTION_SEED` …: tuning episodes, never
    # scored) is the model evaluated, the same rule for every head. A model whose pick is its last snapshot was still
    # improving: the report marks it as at the cap.
    # At a 40000-step budget (benchmarks/archive/lasa/superseded_budget40000) 9 of 20 models were picked at their
    # last snapshot, every head had one, and no comparison had a verdict: the budget doubled, with as many candidates.
    # At 80000 (benchmarks/archive/lasa/superseded_budget80000) every LatentFB and BC model was picked earlier, but
    # two MDN models and one MDN+FB model at 80000: a single budget for all heads either leaves the slow learner at the
    # cap or pays the slow learner's budget for every head. So a head with a model picked at its last snapshot trains
    # again (every seed, from scratch: deterministic, so its first `steps` are the same run) at twice its budget, until
    # none is or the next doubling passes `max_steps`; the report says each head's budget and who stayed at the cap.
    steps: int = 80000  # the first budget of every model
    max_steps: int = 160000  # the largest budget a head's models are raised to
    snapshot_every: int = 8000  # the closed-loop selection's candidates: a snapshot every this many steps
    selection_episodes: int = 5  # per pattern, from the training demos' starts (each of the 5 training demos once)
    batch_size: int = 256
    held_out_episodes: int = 2  # per pattern: the two held-out demos' starts (noise draws differ beyond 2)
    perturbed_episodes: int = 4  # per pattern: points on the ring around the held-out starts
    workers: int = 2  # parallel processes (one torch thread each)
    field_patterns: tuple[str, ...] = FIELD_PATTERNS  # the streamline panels (patterns of `patterns`)
    obs_scales: tuple[float, ...] = OBS_SCALES  # the observation-noise σ grid of the held-out and bias sweeps


PRESETS = {
    "default": Preset(),  # the design: 5 training seeds per head
    # the pipeline in seconds (tests): 1 pattern, 2 seeds (the seed-level intervals need 2), tiny cap
    "tiny": Preset(
        patterns=("Angle",),
        seeds=(0, 1),
        workers=1,
        held_out_episodes=2,
        perturbed_episodes=2,
        steps=20,
        max_steps=40,
        snapshot_every=10,
        selection_episodes=1,
        batch_size=32,
        field_patterns=("Angle",),
        obs_scales=(0.0, 0.1),  # two σ: an AUC, at 2 of the 5 sweeps' cost
    ),  # fmt: skip
}


def run(preset_name: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    preset, start = PRESETS[preset_name], started()
    datasets.disable_progress_bars()  # HF datasets prints one "Map" bar per written episode
    work = work_dir / preset_name
    data = {split: work / "data" / split for split in ("train", "held_out")}
    for split, root in data.items():  # written once (deterministic); a half-written one is redone
        if not (root / "meta" / "lasa_split.json").is_file():
            shutil.rmtree(root, ignore_errors=True)
            write_lasa_dataset(root, REPO_ID, preset.patterns, DEFAULT_SUBSAMPLE, demos=split)
    env = LasaEnvConfig(task=",".join(preset.patterns))
    check_split(data["train"], env)
    names = [f"{head}_s{seed}" for head in HEADS for seed in preset.seeds]
    selection_env = LasaEnvConfig(task=env.task, start="train")
    budgets = dict.fromkeys(HEADS, preset.steps)
    while True:  # train and select; a head left at the cap trains again at twice its budget (`Preset.steps`)
        jobs = [TrainJob(head, {"task_encoder": "table", "device": "cpu", "push_to_hub": False}, REPO_ID,
                         data["train"], work / "train" / run_folder(head, seed, budgets[head], preset.steps), seed,
                         preset.batch_size, steps=budgets[head], val_root=data["held_out"],
                         snapshot_every=preset.snapshot_every)
                for head in HEADS for seed in preset.seeds]  # fmt: skip
        # What an earlier run of this command left (deterministic training, cached evaluations): the report says it.
        reused = {"trained": [name for name, job in zip(names, jobs, strict=True) if reusable(job)], "evaluated": []}
        run_dirs = [Path(ckpt).parent for ckpt in train_all(jobs, preset.workers, launcher, "training")]
        # Cached in the run folder, which a retraining replaces, so a selection never outlives its model.
        selection = dict(zip(names, run_jobs(
            closed_loop_selection,
            [(run, selection_env, (0.0,), SELECTION_SEED, preset.selection_episodes, data["train"],
              run / f"selection_{SELECTION_SEED}_{preset.selection_episodes}.json") for run in run_dirs],
            preset.workers, launcher, "closed-loop selection"), strict=True))  # fmt: skip
        raised = raised_budgets(selection, budgets, preset.max_steps)
        if raised == budgets:
            break
        budgets = raised
    ckpts = [Path(selection[name]["checkpoint"]) for name in names]
    sweeps = {  # name → (env, σ grid, plant σ, episodes per pattern, observation noise kind)
        "held_out": (env, preset.obs_scales, 0.0, preset.held_out_episodes, "gauss"),
        "bias": (env, preset.obs_scales, 0.0, preset.held_out_episodes, "bias"),
        "perturbed": (LasaEnvConfig(task=env.task, start="perturbed"), (0.0,), 0.0, preset.perturbed_episodes, "gauss"),
        **{f"plant_{p:g}": (env, (0.0,), p, preset.held_out_episodes, "gauss") for p in PLANT_SCALES},
    }
    # Cache names carry the training steps and chosen snapshot (readable); `cached_sweep` checks the checkpoint itself.
    logs = {name: training_log(run) for name, run in zip(names, run_dirs, strict=True)}
    cache = {name: f"{name}_{logs[name]['steps']}steps_step{selection[name]['chosen_step']}.json" for name in names}
    cache[EXPERT_NAME] = f"{EXPERT_NAME}.json"
    runs = [(ckpt, name) for ckpt, name in zip(ckpts, names, strict=True)] + [(None, EXPERT_NAME)]
    reused["evaluated"] = [f"{sweep}/{name}" for sweep in sweeps for ckpt, name in runs
                           if cached_sweep(work / "eval" / sweep / cache[name], [ckpt] if ckpt else [])]  # fmt: skip
    evaluations = run_jobs(
        robustness,
        [([ckpt] if ckpt else [], [name] if ckpt else [], sweep_env, scales, EVAL_SEED, n, data["train"],
          work / "eval" / sweep / cache[name], ckpt is None, (STATE_KEY,), plant, STATE_KEY, kind)
         for sweep, (sweep_env, scales, plant, n, kind) in sweeps.items() for ckpt, name in runs],
        preset.workers, launcher, "evaluating",
    )  # fmt: skip
    executions = []  # (model, execution, checkpoint, cache): each diagnosed model's snapshot, shipped and mean
    for name, run in zip(names, run_dirs, strict=True):
        if head_of(name) in MEAN_EXECUTION:
            step = selection[name]["chosen_step"]
            snapshot, tag = run / "snapshots" / f"step_{step}", f"{SELECTION_SEED}_{preset.selection_episodes}"
            mean = variant(snapshot, MEAN_EXECUTION[head_of(name)], run / "variants" / f"step_{step}_mean")
            executions += [(name, "shipped", snapshot, run / f"diagnosis_step{step}_shipped_{tag}.json"),
                           (name, "mean", mean, run / f"diagnosis_step{step}_mean_{tag}.json")]  # fmt: skip
    diagnosis_runs = run_jobs(
        robustness,
        [([ckpt], [label], selection_env, (0.0,), SELECTION_SEED, preset.selection_episodes, data["train"], out, False,
          (STATE_KEY,), 0.0, STATE_KEY) for _, label, ckpt, out in executions],
        preset.workers, launcher, "execution diagnosis",
    )  # fmt: skip
    diagnosis: dict[str, dict[str, Any]] = {}
    for (name, label, _, _), evaluation in zip(executions, diagnosis_runs, strict=True):
        episodes = evaluation["policies"][label]["episode_trajectories"][0]  # σ = 0
        ends = np.asarray([pen_end(e) for e in episodes])
        diagnosis.setdefault(name, {})[label] = {"success": evaluation["policies"][label]["episode_success"][0],
                                                 "final_error": ends[:, 0].tolist(),
                                                 "final_displacement": ends[:, 1].tolist()}  # fmt: skip
    demos = {pattern: demo_positions(pattern, DEFAULT_SUBSAMPLE) for pattern in preset.patterns}
    results: dict[str, dict[str, Any]] = {name: {} for name in [*names, EXPERT_NAME]}
    figure: dict[str, dict[str, Any]] = {}
    for (sweep, _), evaluation in zip([(s, n) for s in sweeps for _, n in runs], evaluations, strict=True):
        name = next(iter(evaluation["policies"]))
        results[name][sweep] = outcomes(evaluation, name, preset.patterns, demos)
        if name in FIGURE_RUNS and sweep in ("held_out", "perturbed"):
            episodes = evaluation["policies"][name]["episode_trajectories"][0]  # σ = 0
            figure.setdefault(name, {})[sweep] = [{"path": np.round(pen_path(e), 2).tolist(), "skill": e.get("skill")}
                                                  for e in episodes]  # fmt: skip
    reference = results.pop(EXPERT_NAME)
    by_name = dict(zip(names, ckpts, strict=True))
    fields = {name: {p: learned_field(by_name[name], p, demos[p]) for p in preset.field_patterns}
              for name in FIGURE_RUNS if name in by_name}  # fmt: skip
    skills = {name: skill_table(ckpt, REPO_ID, data["held_out"]) for name, ckpt in by_name.items()
              if head_of(name) != "bc"}  # fmt: skip
    result = {
        "benchmark": "lasa",
        "preset": preset_name,
        "preset_config": asdict(preset),
        "heads": list(HEADS),
        "obs_scales": list(preset.obs_scales),
        "plant_scales": list(PLANT_SCALES),
        "episode_seed": EVAL_SEED,
        "selection_seed": SELECTION_SEED,
        "env": {
            k: getattr(env, k)
            for k in ("subsample", "margin_steps", "success_tolerance", "stop_threshold", "perturbation_radius")
        },  # fmt: skip
        "noise_reference": evaluations[0]["noise_reference"],
        "results": results,
        "reference": {"policy": REFERENCE, "results": reference},
        "skills": skills,
        "figure": {
            "demos": {p: [np.round(d, 2).tolist() for d in ds] for p, ds in demos.items()},
            "rollouts": figure,
            "fields": fields,
        },  # fmt: skip
        "reused": reused,
        "budgets": budgets,
        "training": logs,
        "selection": {name: {k: v for k, v in c.items() if k != "checkpoint"} for name, c in selection.items()},
        "diagnosis": {"executions": {head: dict(e) for head, e in MEAN_EXECUTION.items()}, "runs": diagnosis},
        "curves": {name: training_summary(run)["curve"] for name, run in zip(names, run_dirs, strict=True)},
        **provenance(command, start, ("lerobot_latentfb",)),
    }
    return save(result, output_dir)


def outcomes(evaluation: dict[str, Any], name: str, patterns: tuple[str, ...], demos: dict) -> dict[str, Any]:
    """Per σ of one sweep: per-episode success and the trajectory metrics, episodes in (pattern, episode seed)
    order. The pen's final position is the last observation plus the last executed displacement (x + u)."""
    policy = evaluation["policies"][name]
    n = evaluation["n_episodes_per_task"]
    out: dict[str, Any] = {"scales": evaluation["noise_scales"], "plant": evaluation["plant_noise_scale"],
                           "patterns": [p for p in patterns for _ in range(n)], "success": policy["episode_success"],
                           "final_error": [], "final_displacement": [], "dtw": [], "sea": []}  # fmt: skip
    for per_scale in policy["episode_trajectories"]:
        rows = {key: [] for key in ("final_error", "final_displacement", "dtw", "sea")}
        for i, episode in enumerate(per_scale):
            path = pen_path(episode)
            demo = demos[patterns[i // n]][(EVAL_SEED + i % n) % len(HELD_OUT_DEMOS)]  # the env's matched demo
            length = max(len(path), len(demo))
            final_error, final_displacement = pen_end(episode)
            rows["final_error"].append(final_error)
            rows["final_displacement"].append(final_displacement)
            rows["dtw"].append(dtw_distance(path, demo))
            rows["sea"].append(swept_error_area(hold_last(path, length), hold_last(demo, length)))
        for key, values in rows.items():
            out[key].append(values)
    return out


def pen_path(episode: dict[str, list]) -> np.ndarray:
    """x_0 … x_T of one episode: the observed positions, then the last one plus the last executed displacement
    (the pen plant x + u; the vector env's autoreset drops the final observation)."""
    x, u = np.asarray(episode["observation"])[:, :2], np.asarray(episode["action"])
    return np.concatenate([x, x[-1:] + u[-1:]])


def pen_end(episode: dict[str, list]) -> tuple[float, float]:
    """How an episode ended: the final error (mm from the target, the origin) and the final displacement (mean ‖u‖
    over the last FINAL_WINDOW steps, the env's stop test)."""
    path, u = pen_path(episode), np.asarray(episode["action"])
    return float(np.linalg.norm(path[-1])), float(np.linalg.norm(u[-FINAL_WINDOW:], axis=1).mean())


def raised_budgets(selection: dict[str, dict[str, Any]], budgets: dict[str, int], max_steps: int) -> dict[str, int]:
    """Each head's next budget: twice its budget where one of its models was picked at its last snapshot (still
    improving), unless that passes `max_steps`; the same budget otherwise."""
    capped = {head_of(name) for name, c in selection.items() if picked_last(c)}
    return {head: 2 * n if head in capped and 2 * n <= max_steps else n for head, n in budgets.items()}


def run_folder(head: str, seed: int, steps: int, first_budget: int) -> str:
    """A model's run folder under train/: a raised budget has its own, so the first budget's models stay cached."""
    return f"{head}_s{seed}" if steps == first_budget else f"{head}_s{seed}_steps{steps}"


def head_of(name: str) -> str:
    """`latentfb_s3` → `latentfb`."""
    return name.rsplit("_s", 1)[0]


def learned_field(ckpt: Path, pattern: str, demos: list[np.ndarray]) -> dict[str, Any]:
    """The displacement a model executes on a FIELD_GRID² grid over `pattern`'s held-out demos (padded by 15% of their
    extent), with z = μ(o) and the component mean (no sampling: the noise-free field a streamline follows), and the
    skill executed at each point (skill heads). For latentfb, each skill's goal g_c decoded to a pen position
    (f_dec(g_c), unnormalised with the checkpoint's stats); mdn_fb and mdn have no decoder."""
    loaded = load_policy("field", ckpt, None, "cpu")
    policy, cfg = loaded.policy, loaded.policy.config
    cfg.sample_latent = cfg.sample_action = False
    points = np.concatenate(demos)
    low, high = points.min(0), points.max(0)
    pad = 0.15 * (high - low).max()
    xs, ys = (np.linspace(low[i] - pad, high[i] + pad, FIELD_GRID) for i in (0, 1))
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2).astype(np.float32)
    policy.reset()
    with torch.no_grad():
        batch = loaded.preprocessor({STATE_KEY: torch.from_numpy(grid), "task": [pattern] * len(grid)})
        action = loaded.postprocessor(policy.select_action(batch)).numpy()
    skill = None if cfg.head == "bc" else policy.last_skill.view(FIELD_GRID, FIELD_GRID).tolist()
    field: dict[str, Any] = {
        "x": np.round(xs, 2).tolist(),
        "y": np.round(ys, 2).tolist(),
        "skill": skill,
        "u": np.round(action.reshape(FIELD_GRID, FIELD_GRID, 2), 4).tolist(),
        "goals": None,
    }
    decoded = decoded_goals(loaded, STATE_KEY)
    if decoded is not None:
        field["goals"] = np.round(decoded, 2).tolist()
    return field


BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="default",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: Path("benchmarks/lasa") if preset == "default" else Path("outputs/lasa") / preset,
    work_dir=Path("outputs/bench/lasa"),
)

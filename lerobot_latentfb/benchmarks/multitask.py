"""`latentfb-bench --benchmark=multitask`: the paper's multi-task experiment (LIBERO-GOAL, Tables I–III) on CPU.

MetaWorld MT10 stands in for LIBERO-GOAL's 10 tasks: ONE multi-task policy per head (LatentFB vs MDN on the same
backbone, BC as a reference row), conditioned on each frame's task string through the task-embedding table, on
the full 39-d MetaWorld state (`--env.type=metaworld_state`: the state + language variant, `--preset=default`), or
on LeRobot's metaworld observation at 64² (the smaller image variant, `--preset=image`: 3 tasks, because MuJoCo
renders ~35 frames/s on this CPU). Per head and training seed it reports:
  - per-task success with Wilson CIs and the average over tasks (Table I);
  - robustness AUC under Gaussian observation noise, σ × the clean demos' per-dimension std on the whole state
    (the project's one noise definition), per task and averaged (Table II), with paired-bootstrap CIs of
    LatentFB − MDN on the same episode seeds;
  - the skill summary of Table III (skills used, average duration, transition fraction) from the skill posterior
    on held-out demos, and skill usage per task: which skills are shared across tasks.

Nothing is tuned here: every head runs its shipped defaults (HEAD_DEFAULTS, chosen by the FetchPush study) with
C = 20 and the task table, trained to its held-out plateau. Episode seeds 300000 … are used for nothing else.
"""

import json
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import datasets
import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.benchmarks.core import Benchmark, header, provenance, save, started
from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.envs.metaworld import MetaworldStateEnvConfig, resolve_tasks
from lerobot_latentfb.evaluation.latents import encode_episodes
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.evaluation.paired import NO_DIFFERENCE, compare
from lerobot_latentfb.evaluation.pipeline import run_jobs
from lerobot_latentfb.evaluation.robustness import evaluate_robustness
from lerobot_latentfb.evaluation.skill_report import skill_summary
from lerobot_latentfb.evaluation.stats import robustness_auc, wilson_interval
from lerobot_latentfb.scripts.collect import CollectConfig
from lerobot_latentfb.scripts.collect import run as collect
from lerobot_latentfb.training import Plateau, train_in_memory

HEADS = {"LatentFB": "latentfb", "MDN": "mdn", "BC": "bc"}  # row label → head; MDN is the comparison's reference
MODEL = {"n_skills": 20, "task_encoder": "table", "device": "cpu"}  # shipped head defaults otherwise
REPO_ID = "local/metaworld"
TRAIN_SEED, VAL_SEED, EVAL_SEED = 0, 100_000, 300_000  # demo seeds, held-out demo seeds, evaluation episode seeds
SHARED_USAGE = 0.05  # a skill is "used by a task" when it covers ≥ 5% of that task's held-out steps


@dataclass(frozen=True)
class Preset:
    tasks: str = "mt10"  # --env.task of metaworld_state
    demos: int = 50  # training demos attempted per task (LIBERO-GOAL has 50 per task); failures are dropped
    held_out: int = 5  # held-out demos per task: the plateau and the skill statistics
    seeds: tuple[int, ...] = (0, 1, 2)  # training seeds of LatentFB and MDN (BC, the reference row: the first)
    # Evaluation episodes per task, training seed and σ: one vector-env batch. MetaWorld episodes run to LeRobot's
    # 500-step limit unless solved, and a batch runs until its slowest episode ends; 10 × 3 seeds gives 30 per
    # (head, task) and 300 per head pooled over the tasks, which is what the comparisons are made on.
    episodes: int = 10
    scales: tuple[float, ...] = (0.0, 0.15, 0.3)  # observation-noise σ grid
    episode_length: int = 500  # evaluation step limit (LeRobot's metaworld env runs 500)
    batch_size: int = 256
    # A cap high enough for every head to reach its held-out plateau. At 20k (the first run) and at 40k (the
    # FetchPush cap, the second) every MDN model stopped while its held-out action error still fell, by ~3% and ~2%
    # per 1000 steps: a cap that low favours the faster learner (LatentFB at lr 1e-3 against MDN's 3e-4).
    plateau: Plateau = field(default_factory=lambda: Plateau(min_steps=3000, max_steps=100000))
    workers: int = 2
    image_size: int = 0  # metaworld_state --env.image_size: 0 = the state + language variant, N = an N² camera
    state: str = "full"  # metaworld_state --env.state: full (39-d) | agent_pos (LeRobot's 4-d, with the camera)
    model: dict[str, Any] = field(default_factory=dict)  # policy config on top of MODEL (the image encoder)
    noise_keys: tuple[str, ...] | None = None  # what the observation noise perturbs; None = the whole state

    def env(self) -> MetaworldStateEnvConfig:
        return MetaworldStateEnvConfig(task=self.tasks, episode_length=self.episode_length,
                                       image_size=self.image_size, state=self.state)  # fmt: skip


PRESETS = {
    "default": Preset(),  # the committed benchmarks/multitask results
    # The smaller image variant: LeRobot's metaworld observation (4-d agent_pos + the corner2 camera) at 64², with
    # the camera as the noisy sensor. Three tasks whose object positions vary per episode (the camera must see
    # them), 20 demos each, 150-step episodes (their experts finish in 66–89 on average, 93 at most) and a 20k cap
    # at batch 64: MuJoCo renders ~35 frames/s here and a small-CNN step takes ~50 ms, which sizes the rest.
    "image": Preset(tasks="button-press-topdown-v3,drawer-open-v3,drawer-close-v3", demos=20, held_out=3,
                    episode_length=150, batch_size=64, image_size=64, state="agent_pos",
                    model={"vision_backbone": "small_cnn", "crop_shape": (56, 56)},
                    noise_keys=("observation.image",),
                    plateau=Plateau(eval_every=500, min_steps=2000, max_steps=20000)),
    # The pipeline in about a minute (tests): two tasks, a few training steps, 30-step episodes.
    "tiny": Preset(tasks="reach-v3,button-press-topdown-v3", demos=2, held_out=1, seeds=(0,), episodes=2,
                   scales=(0.0, 0.2), episode_length=30, batch_size=32, workers=1,
                   plateau=Plateau(eval_every=5, patience=1, min_steps=5, max_steps=10)),
    "tiny_image": Preset(tasks="reach-v3,button-press-topdown-v3", demos=2, held_out=1, seeds=(0,), episodes=2,
                         scales=(0.0, 0.2), episode_length=20, batch_size=8, workers=1, image_size=16,
                         state="agent_pos", model={"vision_backbone": "small_cnn", "crop_shape": (12, 12)},
                         noise_keys=("observation.image",),
                         plateau=Plateau(eval_every=5, patience=1, min_steps=5, max_steps=10)),
}  # fmt: skip


# Where the presets with committed results write them (the others: outputs/multitask/<preset>).
COMMITTED = {"default": Path("benchmarks/multitask"), "image": Path("benchmarks/multitask/image")}


def collect_demos(root: Path, preset: Preset, n: int, seed: int) -> Path:
    """Expert demos of every task into one dataset (kept when it exists: collection is deterministic)."""
    if not (root / "meta" / "info.json").is_file():
        shutil.rmtree(root, ignore_errors=True)
        collect(CollectConfig(env=preset.env(), n_episodes=n, seed=seed, root=root, repo_id=REPO_ID,
                              progress=False))  # fmt: skip
    return root


def train_job(head: str, seed: int, train_root: Path, val_root: Path, preset: Preset, out: Path) -> Path:
    """One model to its held-out plateau in a worker; skipped when its checkpoint exists (reruns resume)."""
    ckpt = out / "pretrained_model"
    if reusable(out, preset.plateau):
        return ckpt
    torch.set_num_threads(1)
    datasets.disable_progress_bars()
    train, val = LeRobotDataset(REPO_ID, root=train_root), LeRobotDataset(REPO_ID, root=val_root)
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    train_in_memory(LatentFBConfig(head=head, **MODEL, **preset.model), train, 0, preset.batch_size, seed, tmp,
                    False, val, preset.plateau)  # fmt: skip
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    return ckpt


def reusable(out: Path, plateau: Plateau) -> bool:
    """A finished model counts for this plateau rule: trained under it, or stopped at its plateau under a rule that
    differs only in the step cap (training is deterministic, so the higher cap would stop at the same step)."""
    log = out / "training_log.json"
    if not (out / "pretrained_model" / "model.safetensors").is_file() or not log.is_file():
        return False
    settings = json.loads(log.read_text())["settings"]
    same_rule = {**settings["plateau"], "max_steps": plateau.max_steps} == asdict(plateau)
    return settings["plateau"] == asdict(plateau) or (same_rule and settings["plateau_step"] is not None
                                                      and settings["plateau_step"] <= plateau.max_steps)  # fmt: skip


def eval_job(ckpt: Path, name: str, preset: Preset, reference: Path, out: Path) -> dict[str, Any]:
    """Robustness of one model on every task (cached in `out`)."""
    if out.is_file():
        return json.loads(out.read_text())
    torch.set_num_threads(1)
    noise_keys = list(preset.noise_keys) if preset.noise_keys else None
    result = evaluate_robustness([ckpt], preset.env(), list(preset.scales), policy_names=[name],
                                 n_episodes=preset.episodes, seed=EVAL_SEED, batch_size=10, device="cpu",
                                 progress=False, reference_stats=reference, noise_keys=noise_keys)  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".tmp").write_text(json.dumps(result))
    out.with_suffix(".tmp").rename(out)
    return result


def skills_of(ckpt: Path, val_root: Path) -> dict[str, Any]:
    """Table III statistics and per-task usage on the held-out demos, from the skill posterior q(δ|z,u)."""
    loaded = load_policy("model", ckpt, None, "cpu", skills=True)
    # LatentFB infers with z ~ q(z|o) (its shipped execution): seeded, so a rerun gives the same statistics (they
    # moved in the third decimal between runs before).
    torch.manual_seed(0)
    episodes = encode_episodes(loaded, LeRobotDataset(REPO_ID, root=val_root), "posterior", progress=False)
    summary = skill_summary(episodes, loaded.policy.config.n_skills)
    usage = np.array([t["usage"] for t in summary["per_task"].values()], dtype=np.float64)
    used = usage / usage.sum(1, keepdims=True) >= SHARED_USAGE  # (tasks, C): skill c is used by task k
    keep = ("n_episodes", "skills_used_overall", "per_episode_mean_std", "per_task_mean_std")
    return {
        **{k: summary[k] for k in keep},
        "tasks": list(summary["per_task"]),
        "usage": usage.tolist(),
        "tasks_per_used_skill": used.sum(0)[used.any(0)].tolist(),
        # per held-out episode (the same episodes for every model, in dataset order): for paired comparisons
        "per_episode": {k: [r[k] for r in summary["per_episode"]] for k in ("skills_used", "transition_fraction")},
        "shared_skills": int((used.sum(0) >= 2).sum()),
    }


def per_task_outcomes(result: dict[str, Any], name: str, n_episodes: int) -> tuple[list[str], np.ndarray]:
    """(task labels, success[task, σ, episode]) from a pooled robustness result (tasks in order, then seeds)."""
    per_scale = np.array(result["policies"][name]["episode_success"], dtype=bool)  # (σ, tasks · episodes)
    groups = resolve_tasks(result["env_task"])  # "group/task_id" labels → MetaWorld task names
    tasks = [groups[label.rsplit("/", 1)[0]][int(label.rsplit("/", 1)[1])] for label in result["tasks"]]
    return tasks, per_scale.reshape(len(per_scale), len(tasks), n_episodes).transpose(1, 0, 2)


def run(preset_name: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    preset, start = PRESETS[preset_name], started()
    camera = f"_cam{preset.image_size}_{preset.state}" if preset.image_size else ""
    data = work_dir / f"{preset.tasks.replace(',', '+')}_{preset.demos}x{preset.held_out}{camera}"
    train_root = collect_demos(data / "train", preset, preset.demos, TRAIN_SEED)
    val_root = collect_demos(data / "val", preset, preset.held_out, VAL_SEED)
    # BC is a reference row: one training seed (the comparison the targets ask about is LatentFB vs MDN)
    models = [
        (label, head, seed) for label, head in HEADS.items() for seed in preset.seeds[: 1 if head == "bc" else None]
    ]
    runs = [data / "train_runs" / f"{label}_s{seed}" for label, _, seed in models]
    # What an earlier run of this command left (deterministic training, cached evaluations): the report says it, so
    # its wall time is read as this run's share only.
    reused = [f"{label}_s{seed}" for (label, _, seed), out in zip(models, runs, strict=True)
              if reusable(out, preset.plateau)]  # fmt: skip
    ckpts = run_jobs(train_job, [(head, seed, train_root, val_root, preset, out)
                                 for (_, head, seed), out in zip(models, runs, strict=True)],
                     preset.workers, launcher, "train")  # fmt: skip
    cache = data / "eval" / f"{EVAL_SEED}_{preset.episodes}x{'-'.join(map(str, preset.scales))}"
    # one evaluation per trained model: the file names the steps it was trained for, so a retrained model is new
    steps = [json.loads((Path(c).parent / "training_log.json").read_text())["settings"]["steps"] for c in ckpts]
    eval_files = [cache / f"{label}_s{seed}_{n}steps.json" for (label, _, seed), n in zip(models, steps, strict=True)]
    cached = [f"{label}_s{seed}" for (label, _, seed), f in zip(models, eval_files, strict=True) if f.is_file()]
    evals = run_jobs(eval_job, [(ckpt, f"{label}_s{seed}", preset, train_root, f)
                                for (label, _, seed), ckpt, f in zip(models, ckpts, eval_files, strict=True)],
                     preset.workers, launcher, "evaluate")  # fmt: skip
    outcomes: dict[str, list[np.ndarray]] = {}
    for (label, _, seed), result in zip(models, evals, strict=True):
        tasks, success = per_task_outcomes(result, f"{label}_s{seed}", preset.episodes)
        outcomes.setdefault(label, []).append(success)
    arms = {label: np.stack(runs) for label, runs in outcomes.items()}  # (seeds, tasks, σ, episodes)
    pooled = {label: a.transpose(0, 2, 1, 3).reshape(a.shape[0], a.shape[2], -1) for label, a in arms.items()}
    result = {
        "benchmark": "multitask",
        "preset": preset_name,
        "settings": {**asdict(preset), "heads": HEADS, "model": {**MODEL, **preset.model}, "eval_seed": EVAL_SEED},
        "tasks": tasks,
        "demos": {
            "train": LeRobotDataset(REPO_ID, root=train_root).num_episodes,
            "held_out": LeRobotDataset(REPO_ID, root=val_root).num_episodes,
        },  # fmt: skip
        "success": {label: a.tolist() for label, a in arms.items()},  # [seed][task][σ][episode]
        "comparison": compare(pooled, preset.scales, "MDN", seed=0) if len(preset.scales) > 1 else None,
        "per_task_comparison": {
            task: compare({label: a[:, k] for label, a in arms.items()}, preset.scales, "MDN", seed=0)["comparisons"]
            for k, task in enumerate(tasks)
        },
        "skills": {
            f"{label}_s{seed}": skills_of(ckpt, val_root)
            for (label, head, seed), ckpt in zip(models, ckpts, strict=True)
            if head != "bc"
        },  # fmt: skip
        "reused": {"trained": reused, "evaluated": cached},
        "training": {
            f"{label}_s{seed}": json.loads((Path(ckpt).parent / "training_log.json").read_text())["settings"]
            for (label, _, seed), ckpt in zip(models, ckpts, strict=True)
        },  # fmt: skip
        **provenance(command, start, ("lerobot_latentfb",)),
    }
    return save(result, output_dir)


def pct(x: float) -> str:
    return f"{100 * x:.1f}"


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    """RESULTS.md and skill_usage.png from results.json alone."""
    settings, tasks = result["settings"], result["tasks"]
    scales = list(settings["scales"])  # a tuple in a fresh run, a list from results.json: one way in the report
    arms = {label: np.array(s, dtype=bool) for label, s in result["success"].items()}  # (seeds, tasks, σ, ep)
    n_ep = next(iter(arms.values())).shape[-1]
    camera, noise_keys = settings.get("image_size", 0), settings.get("noise_keys")  # absent: the state variant
    title = (f"{camera}² camera + 4-d agent_pos + task string (the smaller image variant)" if camera
             else "state + task string")  # fmt: skip
    noise = (
        "Gaussian on " + ", ".join(noise_keys) + ", σ × the training frames' per-channel std, clamped to [0, 1]"
        if noise_keys
        else "Gaussian on the whole 39-d state, σ × the clean training demos' per-dimension std"
    )
    lines = [f"# Multi-task MetaWorld ({settings['tasks']}): one policy per head, {title}", "", *header(result), "",
             f"- tasks: {len(tasks)} ({settings['tasks']}); demos: {result['demos']['train']} training, "
             f"{result['demos']['held_out']} held-out (successful expert episodes); training seeds "
             f"{', '.join(f'{label} {len(a)}' for label, a in arms.items())}; {n_ep} episodes per task, seed and σ "
             f"(episode seeds {settings['eval_seed']}…, the same for every head)",
             f"- noise: {noise}",
             *training_lines(result["training"], settings["plateau"]["max_steps"]), *reuse_lines(result),
             "", "## Table I: success at σ = 0, per task (pooled over seeds; Wilson 95% CI)", "",
             "| task | " + " | ".join(arms) + " |", "|---|" + "---:|" * len(arms)]  # fmt: skip
    for k, task in enumerate(tasks):
        cells = []
        for a in arms.values():
            wins, n = int(a[:, k, 0].sum()), a[:, k, 0].size
            low, high = wilson_interval(wins, n)
            cells.append(f"{pct(wins / n)} [{pct(low)}, {pct(high)}]")
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    means = {label: a[:, :, 0].mean() for label, a in arms.items()}
    lines.append("| **average** | " + " | ".join(f"**{pct(m)}**" for m in means.values()) + " |")
    aucs = {label: np.mean([[robustness_auc(scales, a[s, k].mean(-1)) for k in range(len(tasks))]
                            for s in range(len(a))], axis=0) for label, a in arms.items()}  # fmt: skip
    lines += [
        "",
        f"## Table II: robustness AUC over σ ∈ {scales} (percent; mean over seeds)",
        "",
        "| task | " + " | ".join(arms) + " | LatentFB − MDN [95% CI] |",
        "|---|" + "---:|" * (len(arms) + 1),
    ]
    for k, task in enumerate(tasks):
        d = result["per_task_comparison"][task]["LatentFB"]["auc"]
        lines.append(f"| {task} | " + " | ".join(pct(aucs[label][k]) for label in arms) +
                     f" | {pct(d['difference'])} [{pct(d['low'])}, {pct(d['high'])}] |")  # fmt: skip
    comparison = result["comparison"]
    lines.append("| **average** | " + " | ".join(f"**{pct(comparison['arms'][label]['auc']['mean'])}**"
                                               for label in arms) + " | |")  # fmt: skip
    lines += [
        "",
        "## Paired comparisons with MDN (all tasks pooled; same episode seeds)",
        "",
        "| arm | ΔAUC [95% CI] | verdict | Δ success at σ=0 [95% CI] | verdict |",
        "|---|---:|---|---:|---|",
    ]
    for label, c in comparison["comparisons"].items():
        auc, s0 = c["auc"], c["success"][0]
        lines.append(f"| {label} | {pct(auc['difference'])} [{pct(auc['low'])}, {pct(auc['high'])}] | "
                     f"{auc['verdict']} | {pct(s0['difference'])} [{pct(s0['low'])}, {pct(s0['high'])}] | "
                     f"{s0['verdict']} |")  # fmt: skip
    lines += ["", "## Table III: skills on the held-out demos (skill posterior q(δ|z,u))", "",
              "Skill duration is the mean run length over the episode length (1/R, §IV-A.3); Table III's numbers fit "
              "the stay fraction (1 − transition fraction), so both are given.", "",
              "| model | skills used per episode | skill duration (1/R) | stay fraction | transition fraction | "
              "skills used overall | skills shared by ≥ 2 tasks |", "|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for name, s in result["skills"].items():
        e = s["per_episode_mean_std"]
        lines.append(f"| {name} | {e['skills_used'][0]:.2f} ± {e['skills_used'][1]:.2f} | "
                     f"{e['skill_duration'][0]:.3f} ± {e['skill_duration'][1]:.3f} | "
                     f"{e['stay_fraction'][0]:.3f} ± {e['stay_fraction'][1]:.3f} | "
                     f"{e['transition_fraction'][0]:.3f} ± {e['transition_fraction'][1]:.3f} | "
                     f"{len(s['skills_used_overall'])} | {s['shared_skills']} |")  # fmt: skip
    lines += ["", "## Targets (computed from the tables above)", *targets(means, comparison, result["skills"]), "",
              "![skill usage per task](skill_usage.png)", ""]  # fmt: skip
    plot_usage(result["skills"], output_dir / "skill_usage.png")
    path = output_dir / "RESULTS.md"
    path.write_text("\n".join(lines))
    return path


def training_lines(training: dict[str, Any], cap: int) -> list[str]:
    """Where each model stopped: a model at the step cap was still improving on the held-out demos, and a
    comparison among capped models favours the faster learner, so the report says which they are, in bold."""
    capped = [name for name, t in training.items() if t["plateau_step"] is None]
    steps = ", ".join(f"{name} {t['steps']} (kept {t['kept_step']})" for name, t in training.items())
    line = f"- training steps (the held-out plateau, cap {cap}): {steps}"
    if not capped:
        return [line]
    return [line, f"- **{len(capped)} of {len(training)} models stopped at the {cap}-step cap while still improving on "
                  f"the held-out demos: {', '.join(capped)}.**"]  # fmt: skip


def reuse_lines(result: dict[str, Any]) -> list[str]:
    """Which models and evaluations came from an earlier run of the command (none: no line)."""
    reused = result.get("reused") or {"trained": [], "evaluated": []}
    pairs = (("models", reused["trained"]), ("evaluations", reused["evaluated"]))
    parts = [f"{what}: {', '.join(names)}" for what, names in pairs if names]
    if not parts:
        return []
    return [f"- read from an earlier run of this command (training is deterministic; the wall time above is this "
            f"run's share): {'; '.join(parts)}"]  # fmt: skip


def episode_difference(skills: dict[str, Any], stat: str, n_boot: int = 2000) -> tuple[float, float, float] | None:
    """LatentFB − MDN of a per-episode skill statistic (each head's mean over its seeds, per held-out episode: the
    same episodes for both), with a 95% bootstrap interval over the episodes; None without per-episode data."""
    per_head = {}
    for head in ("LatentFB", "MDN"):
        runs = [s["per_episode"][stat] for n, s in skills.items() if n.startswith(head + "_") and "per_episode" in s]
        if not runs:
            return None
        per_head[head] = np.mean(runs, axis=0)
    d = per_head["LatentFB"] - per_head["MDN"]
    rng = np.random.default_rng(0)
    boot = d[rng.integers(0, len(d), (n_boot, len(d)))].mean(1)
    return float(d.mean()), float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))


def targets(means: dict[str, float], comparison: dict, skills: dict[str, Any]) -> list[str]:
    """The issue's targets, each with its measured value, its paired 95% interval and met / NOT met (on the point
    estimate; the interval says whether the run could tell)."""
    auc, s0 = comparison["comparisons"]["LatentFB"]["auc"], comparison["comparisons"]["LatentFB"]["success"][0]
    gap = means["LatentFB"] - means["MDN"]
    verdict = {True: "met", False: "NOT met"}
    lines = [
        "",
        "Met / NOT met is judged on the point estimate; the paired 95% interval says whether the run could tell the "
        "difference from 0.",
        "",
        f"- LatentFB average success ≥ MDN + 10 points: {pct(gap)} points, paired [{pct(s0['low'])}, "
        f"{pct(s0['high'])}] → {verdict[gap >= 0.10]}",
        f"- LatentFB average success ≥ 90%: {pct(means['LatentFB'])}% → {verdict[means['LatentFB'] >= 0.90]}",
        f"- AUC gain ≥ 8 points: {pct(auc['difference'])} [{pct(auc['low'])}, {pct(auc['high'])}] → "
        f"{verdict[auc['difference'] >= 0.08]}",
    ]
    for stat, what in (("skills_used", "more skills used per episode"), ("transition_fraction", "more transitions")):
        diff = episode_difference(skills, stat)
        if diff is None:
            continue
        d, low, high = diff
        told = "higher: the interval excludes 0" if low > 0 else "lower: the interval excludes 0" if high < 0 \
            else NO_DIFFERENCE  # fmt: skip
        lines.append(f"- Table III direction, {what} than MDN: LatentFB − MDN {d:+.3f} [{low:+.3f}, {high:+.3f}] over "
                     f"the held-out episodes → {verdict[d > 0]} on the point estimate ({told})")  # fmt: skip
    return lines


def plot_usage(skills: dict[str, Any], path: Path) -> None:
    """Skill usage per task (fraction of each task's held-out steps), one panel per model of seed 0."""
    from matplotlib.figure import Figure

    panels = {n: s for n, s in skills.items() if n.endswith("_s0")} or skills
    n_tasks = len(next(iter(panels.values()))["tasks"])
    fig = Figure(figsize=(8 * len(panels), 1.5 + 0.4 * n_tasks))
    fig.subplots_adjust(wspace=0.6)  # room for the next panel's task names
    for i, (name, s) in enumerate(panels.items()):
        usage = np.array(s["usage"])
        ax = fig.add_subplot(1, len(panels), i + 1)
        image = ax.imshow(usage / usage.sum(1, keepdims=True), aspect="auto", cmap="viridis", vmin=0, vmax=1)
        ax.set_yticks(range(len(s["tasks"])), [t[:40] for t in s["tasks"]], fontsize="small")
        ax.set_xticks(range(usage.shape[1]))
        ax.tick_params(axis="x", labelsize="x-small")
        ax.set_xlabel("skill")
        ax.set_title(f"{name}: {s['shared_skills']} skills shared by ≥ 2 tasks")
        fig.colorbar(image, ax=ax, label="fraction of the task's steps")
    fig.savefig(path, dpi=110, bbox_inches="tight")


BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="default",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: COMMITTED.get(preset, Path("outputs/multitask") / preset),
    work_dir=Path("outputs/bench/multitask"),
)

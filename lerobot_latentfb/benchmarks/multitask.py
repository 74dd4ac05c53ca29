"""`latentfb-bench --benchmark=multitask`: the paper's multi-task experiment (LIBERO-GOAL, Tables I–III) on CPU.

MetaWorld MT10 stands in for LIBERO-GOAL's 10 tasks: ONE multi-task policy per head (LatentFB vs MDN on the same
backbone, BC as a reference row), conditioned on each frame's task string through the task-embedding table, on
the full 39-d MetaWorld state (`--env.type=metaworld_state`: the state + language variant, `--preset=default`), or
on LeRobot's metaworld observation at 64² (the smaller image variant, `--preset=image`: 3 tasks, because MuJoCo
renders ~35 frames/s on this CPU). Per head and training seed it reports:
  - per-task success with Wilson CIs and the average over tasks (Table I);
  - robustness AUC under Gaussian observation noise, σ × the clean demos' per-dimension std on the whole state
    (the project's one noise definition), per task and averaged (Table II), with seed-level CIs of
    LatentFB − MDN on the same episode seeds (computed by the report from the per-episode outcomes);
  - the skill summary of Table III (skills used, average duration, transition fraction) from the skill posterior
    on held-out demos, and skill usage per task: which skills are shared across tasks.

Nothing is tuned here: every head runs its shipped defaults (HEAD_DEFAULTS, chosen by the FetchPush study) with
C = 20 and the task table, trained to its held-out plateau. Episode seeds 300000 … are used for nothing else.
"""

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.benchmarks.core import HELD_OUT_SEED, TUNING_SEED, Benchmark, save
from lerobot_latentfb.benchmarks.jobs import (
    TrainJob,
    cached_sweep,
    collect_demos,
    held_out_action_error,
    reusable,
    robustness,
    run_jobs,
    skill_table,
    train_all,
    variant,
)
from lerobot_latentfb.envs.metaworld import MetaworldStateEnvConfig, resolve_tasks
from lerobot_latentfb.provenance import provenance, started
from lerobot_latentfb.reports.multitask_report import write_report
from lerobot_latentfb.training import Plateau

Overrides = tuple[tuple[str, Any], ...]  # (policy config field, value) pairs
Row = tuple[str, str, Overrides]  # one trained row: (label, head, its policy config overrides)
ROWS: tuple[Row, ...] = (("LatentFB", "latentfb", ()), ("MDN", "mdn", ()), ("BC", "bc", ()))  # the benchmark's rows
HEADS = {label: head for label, head, _ in ROWS}  # their label → head; MDN is their comparisons' reference
MODEL = {"n_skills": 20, "task_encoder": "table", "device": "cpu"}  # shipped head defaults otherwise
REPO_ID = "local/metaworld"
TRAIN_SEED, VAL_SEED, EVAL_SEED = 0, TUNING_SEED, HELD_OUT_SEED  # demo seeds, held-out demo seeds, evaluation episodes
# The tuning presets' episodes, where a decision is made (TUNING_SEED holds this benchmark's held-out demos, EVAL_SEED
# its evaluation episodes, which decide nothing).
TUNING_EPISODES = 400_000


@dataclass(frozen=True)
class Preset:
    tasks: str = "mt10"  # --env.task of metaworld_state
    demos: int = 50  # training demos attempted per task (LIBERO-GOAL has 50 per task); failures are dropped
    held_out: int = 5  # held-out demos per task: the plateau and the skill statistics
    seeds: tuple[int, ...] = (0, 1, 2)  # training seeds of LatentFB and MDN
    reference_seeds: int = 1  # BC's training seeds: the first this many of `seeds` (1: BC is a reference row)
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
    # Execution variants of trained rows, evaluated as rows of their own on the same episodes (no retraining):
    # (row label, the trained row's label, config overrides). Diagnostics on the evaluation models: the tables show
    # them, and no default is chosen from them (that takes tuning seeds).
    variants: tuple[tuple[str, str, Overrides], ...] = ()
    rows: tuple[Row, ...] = ROWS  # the trained rows, in report order
    reference: str = "MDN"  # the row every comparison is against (a tuning preset: the shipped default)
    episode_seed: int = EVAL_SEED  # the evaluation episodes' first seed; TUNING_EPISODES where the run decides

    def env(self) -> MetaworldStateEnvConfig:
        return MetaworldStateEnvConfig(task=self.tasks, episode_length=self.episode_length,
                                       image_size=self.image_size, state=self.state)  # fmt: skip


# LatentFB with the decoder reconstructing the camera features too: recon_cameras' default until image_recon decided it.
CAMERA_RECON: Row = ("LatentFB-camera-recon", "latentfb", (("recon_cameras", True),))
# The smaller image variant: LeRobot's metaworld observation (4-d agent_pos + the corner2 camera) at 64², with
# the camera as the noisy sensor. Three tasks whose object positions vary per episode (the camera must see
# them), 20 demos each, 150-step episodes (their experts finish in 66–89 on average, 93 at most) and a 20k cap
# at batch 64: MuJoCo renders ~35 frames/s here and a small-CNN step takes ~50 ms, which sizes the rest.
IMAGE = Preset(tasks="button-press-topdown-v3,drawer-open-v3,drawer-close-v3", demos=20, held_out=3, episode_length=150,
               batch_size=64, image_size=64, state="agent_pos",
               model={"vision_backbone": "small_cnn", "crop_shape": (56, 56)}, noise_keys=("observation.image",),
               plateau=Plateau(eval_every=500, min_steps=2000, max_steps=20000))  # fmt: skip
# The cap of the image presets that decide or report LatentFB at recon_cameras=False: its models and two MDN models
# stopped at the image cap of 20k while still improving (image_recon's first run, image_seeds).
IMAGE_CAP_40K = replace(IMAGE.plateau, max_steps=40000)
PRESETS = {
    "default": Preset(),  # the committed benchmarks/multitask results
    "image": IMAGE,
    # Issue 17 §3's baseline: the image variant with BC at 3 training seeds too, so that LatentFB − BC has a
    # seed-level interval (its target: success at σ=0 ≥ BC − 5 points and AUC ≥ BC's). Run it with the image
    # preset's --work_dir: its LatentFB, MDN and BC_s0 models are the same jobs.
    # Its variant: LatentFB on the encoder mean z = μ(o), the paper's "maximum likelihood estimate" beside Algorithm 1's
    # sample (§III-B, Skill Execution): the shipped sample_latent=True was a tie on FetchPush's state (−4.0).
    # Its LatentFB-camera-recon row is LatentFB before image_recon decided recon_cameras (the decoder also reconstructs
    # the camera features): the tuned default checked against the old one on the evaluation seeds. A 40k cap, as
    # image_recon's: at the image cap of 20k two MDN models and a LatentFB model at the new default stopped at it.
    "image_seeds": replace(IMAGE, reference_seeds=3, rows=(*ROWS, CAMERA_RECON),
                           plateau=IMAGE_CAP_40K,
                           variants=(("LatentFB-mean-z", "LatentFB", (("sample_latent", False),)),)),
    # Issue 17 §3's decoder-target candidate, decided here: LatentFB at the default it had (p(o|z) reconstructs the
    # state and the camera features; the committed results call it LatentFB, the row is explicit since the default
    # changed) against recon_cameras=False, on tuning training seeds (10 …; the image preset's are 0–2) and the tuning
    # episodes, the image variant otherwise. The candidate replaces the default only with a seed-level win larger than
    # the run detects (the report's decision); MDN and BC have no decoder, so no row here.
    # 8 tuning seeds (10–17) and a 40k cap: the first run (seeds 10–13, the image cap of 20k) had two candidate
    # models stop at the cap still improving, and 4 seeds detect only ~34 points at these seed SDs. The default's
    # models that plateaued below 20k are the same models under the higher cap (`jobs.reusable`).
    "image_recon": replace(IMAGE, seeds=tuple(range(10, 18)), reference=CAMERA_RECON[0], episode_seed=TUNING_EPISODES,
                           plateau=IMAGE_CAP_40K,
                           rows=(CAMERA_RECON, ("LatentFB-state-recon", "latentfb", (("recon_cameras", False),)))),
    # The pipeline in about a minute (tests): two tasks, a few training steps, 30-step episodes.
    "tiny": Preset(tasks="reach-v3,button-press-topdown-v3", demos=2, held_out=1, seeds=(0,), episodes=2,
                   scales=(0.0, 0.2), episode_length=30, batch_size=32, workers=1,
                   plateau=Plateau(eval_every=5, patience=1, min_steps=5, max_steps=10),
                   variants=(("LatentFB-mean-z", "LatentFB", (("sample_latent", False),)),)),
    "tiny_image": Preset(tasks="reach-v3,button-press-topdown-v3", demos=2, held_out=1, seeds=(0,), episodes=2,
                         scales=(0.0, 0.2), episode_length=20, batch_size=8, workers=1, image_size=16,
                         state="agent_pos", model={"vision_backbone": "small_cnn", "crop_shape": (12, 12)},
                         noise_keys=("observation.image",),
                         plateau=Plateau(eval_every=5, patience=1, min_steps=5, max_steps=10)),
}  # fmt: skip
# The tuning path at the tiny camera size (tests): image_recon's rows, reference and tuning episodes on two seeds.
PRESETS["tiny_recon"] = replace(PRESETS["tiny_image"], seeds=(0, 1), rows=PRESETS["image_recon"].rows,
                                reference=CAMERA_RECON[0], episode_seed=TUNING_EPISODES)  # fmt: skip


# Where the presets with committed results write them (the others: outputs/multitask/<preset>).
COMMITTED = {
    "default": Path("benchmarks/multitask"),
    "image": Path("benchmarks/multitask/image"),
    "image_seeds": Path("benchmarks/multitask/image_seeds"),
    "image_recon": Path("benchmarks/multitask/image_recon"),
}


def trained_models(preset: Preset) -> list[tuple[str, str, int]]:
    """(row label, head, training seed) of every model, in report order; BC on its first `reference_seeds`."""
    return [(label, head, seed) for label, head, _ in preset.rows
            for seed in preset.seeds[: preset.reference_seeds if head == "bc" else None]]  # fmt: skip


def train_job(label: str, seed: int, train_root: Path, val_root: Path, preset: Preset, out: Path) -> TrainJob:
    """One model of row `label` to its held-out plateau on every task's demos."""
    head, overrides = next((head, dict(settings)) for row, head, settings in preset.rows if row == label)
    return TrainJob(head, {**MODEL, **preset.model, **overrides}, REPO_ID, train_root, out, seed, preset.batch_size,
                    plateau=preset.plateau, val_root=val_root)  # fmt: skip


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
    train_root, val_root = data / "train", data / "val"
    collect_demos(preset.env(), train_root, preset.demos, REPO_ID, TRAIN_SEED)
    collect_demos(preset.env(), val_root, preset.held_out, REPO_ID, VAL_SEED)
    models = trained_models(preset)
    jobs = [train_job(label, seed, train_root, val_root, preset, data / "train_runs" / f"{label}_s{seed}")
            for label, _, seed in models]  # fmt: skip
    # What an earlier run of this command left (deterministic training, cached evaluations): the report says it, so
    # its wall time is read as this run's share only.
    reused = [f"{label}_s{seed}" for (label, _, seed), job in zip(models, jobs, strict=True) if reusable(job)]
    ckpts = train_all(jobs, preset.workers, launcher, "train")
    logs = [json.loads((Path(c).parent / "training_log.json").read_text()) for c in ckpts]
    steps = [log["settings"]["steps"] for log in logs]
    # every trained model, then each variant's: its row's models with the overrides (same weights, same steps)
    evaluated = [(label, seed, ckpt, n) for (label, _, seed), ckpt, n in zip(models, ckpts, steps, strict=True)]
    evaluated += [(name, seed, variant(ckpt, overrides, data / "variants" / f"{name}_s{seed}"), n)
                  for name, row, overrides in preset.variants
                  for label, seed, ckpt, n in evaluated if label == row]  # fmt: skip
    cache = data / "eval" / f"{preset.episode_seed}_{preset.episodes}x{'-'.join(map(str, preset.scales))}"
    # one evaluation per model: the file names the steps it was trained for, so a retrained model is new
    eval_files = [cache / f"{label}_s{seed}_{n}steps.json" for label, seed, _, n in evaluated]
    cached = [f"{label}_s{seed}" for (label, seed, ckpt, _), f in zip(evaluated, eval_files, strict=True)
              if cached_sweep(f, [ckpt])]  # fmt: skip
    evals = run_jobs(robustness, [([ckpt], [f"{label}_s{seed}"], preset.env(), preset.scales, preset.episode_seed,
                                   preset.episodes, train_root, f, False, preset.noise_keys)
                                  for (label, seed, ckpt, _), f in zip(evaluated, eval_files, strict=True)],
                     preset.workers, launcher, "evaluate")  # fmt: skip
    outcomes: dict[str, list[np.ndarray]] = {}
    for (label, seed, _, _), result in zip(evaluated, evals, strict=True):
        tasks, success = per_task_outcomes(result, f"{label}_s{seed}", preset.episodes)
        outcomes.setdefault(label, []).append(success)
    arms = {label: np.stack(runs) for label, runs in outcomes.items()}  # (seeds, tasks, σ, episodes)
    result = {
        "benchmark": "multitask",
        "preset": preset_name,
        "settings": {
            **asdict(preset),
            "heads": {label: head for label, head, _ in preset.rows},
            "model": {**MODEL, **preset.model},
            "eval_seed": preset.episode_seed,
        },
        "decides": preset.episode_seed == TUNING_EPISODES,  # a tuning run: its report states the decision
        "tasks": tasks,
        "demos": {
            "train": LeRobotDataset(REPO_ID, root=train_root).num_episodes,
            "held_out": LeRobotDataset(REPO_ID, root=val_root).num_episodes,
        },  # fmt: skip
        "success": {label: a.tolist() for label, a in arms.items()},  # [seed][task][σ][episode]
        "skills": {
            f"{label}_s{seed}": skill_table(ckpt, REPO_ID, val_root)
            for (label, head, seed), ckpt in zip(models, ckpts, strict=True)
            if head != "bc"
        },  # fmt: skip
        # where each model's held-out action error comes from (the switcher, the means, z's noise): offline, seconds
        "action_error": {
            f"{label}_s{seed}": held_out_action_error(ckpt, REPO_ID, val_root)
            for (label, _, seed), ckpt in zip(models, ckpts, strict=True)
        },  # fmt: skip
        "reused": {"trained": reused, "evaluated": cached},
        "training": {f"{label}_s{seed}": log["settings"] for (label, _, seed), log in zip(models, logs, strict=True)},
        # every held-out evaluation of every model: its learning curve, with the loss terms of that step's batch
        "curves": {f"{label}_s{seed}": log["log"] for (label, _, seed), log in zip(models, logs, strict=True)},
        **provenance(command, start, ("lerobot_latentfb",)),
    }
    return save(result, output_dir)


BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="default",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: COMMITTED.get(preset, Path("outputs/multitask") / preset),
    work_dir=Path("outputs/bench/multitask"),
)

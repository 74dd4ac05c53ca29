"""The jobs every benchmark runs, and where they run.

- `collect_demos`: scripted-expert demos of an env into a LeRobotDataset, kept once written;
- `train`: one model (`TrainJob`) trained in memory, to a fixed budget or to its held-out plateau; `train_all` trains
  the jobs of one configuration that differ only in seed as one seed-batched run (`seed_batched`);
- `robustness`: one cached robustness sweep (`evaluate_robustness`), reused only for the checkpoints it was made
  from (`cached_sweep`);
- `skill_table`: one skill model's Table III statistics on held-out demos;
- `run_jobs`: a list of jobs in this process, a local process pool or on Ray.

Each job writes its output atomically (a `.tmp` name renamed when it is complete) and a rerun reuses what a
finished job left, so a killed benchmark resumes without redoing work and a half-written file never counts.
"""

import hashlib
import json
import math
import multiprocessing as mp
import os
import shutil
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import datasets
import draccus
import numpy as np
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.policies.factory import make_policy_config
from lerobot.utils.constants import ACTION, OBS_STATE
from tqdm import tqdm

from lerobot_latentfb.configuration_latentfb import NOT_TRAINING_FIELDS, PRE_FIELD_VALUES, LatentFBConfig
from lerobot_latentfb.datasets.collect import collect_episodes, write_dataset
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.action_error import action_error_sources
from lerobot_latentfb.evaluation.collapse import ExpertFrames, diagnose, switch_signals, switcher_and_posterior
from lerobot_latentfb.evaluation.latents import encode_episodes
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.evaluation.robustness import evaluate_robustness
from lerobot_latentfb.evaluation.selection import best, run_checkpoints
from lerobot_latentfb.frames import frame_order, numpy_columns
from lerobot_latentfb.reports.skill_report import skill_summary
from lerobot_latentfb.seed_batched import seed_batched, why_not_batched
from lerobot_latentfb.training import Plateau

LAUNCHERS = ("local", "ray")
JOB_FILE = "job.json"  # what a finished model was trained from: a rerun reuses it only for the same job
DIGEST_SUFFIX = ".sha256"  # beside a cached sweep: `checkpoint_digest` of what it evaluated (no file: not reused)
# A checkpoint's files that do not change what executes: lerobot-train's record of its run (paths, the hub card).
NOT_EXECUTED = frozenset({"train_config.json", "README.md"})
SHARED_USAGE = 0.05  # a skill is "used by a task" when it covers ≥ 5% of that task's held-out steps


def run_jobs(fn: Callable, jobs: list[tuple], workers: int, launcher: str, desc: str) -> list[Any]:
    """`fn(*job)` for every job, results in job order: in this process when one local worker is asked for (a
    tiny preset: no process start-up), else a local process pool, or Ray tasks of one CPU each (`ray.init()`
    starts a local cluster, or joins the one RAY_ADDRESS names) for grids past one machine."""
    if launcher not in LAUNCHERS:
        raise LatentFBError("launcher", f"one of {LAUNCHERS}", repr(launcher), "pass --launcher=local")
    if launcher == "local" and workers == 1:
        return [fn(*job) for job in jobs]
    if launcher == "ray":
        import ray  # the `scale` extra

        if not ray.is_initialized():
            ray.init(num_cpus=workers if "RAY_ADDRESS" not in os.environ else None, include_dashboard=False,
                     log_to_driver=False, configure_logging=False)  # fmt: skip
        task = ray.remote(num_cpus=1)(fn)
        refs = [task.remote(*job) for job in jobs]
        pending, bar = list(refs), tqdm(total=len(refs), desc=desc)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            bar.update(len(done))
        bar.close()
        return ray.get(refs)
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(fn, *job): i for i, job in enumerate(jobs)}
        results: list[Any] = [None] * len(jobs)
        for f in tqdm(as_completed(futures), total=len(futures), desc=desc):
            results[futures[f]] = f.result()
    return results


def collect_demos(env: EnvConfig, root: Path, n_episodes: int, repo_id: str, seed: int = 0,
                  execution_noise: float = 0.0) -> int:  # fmt: skip
    """The expert's successful episodes of `n_episodes` per task (seeds `seed` …; DART when `execution_noise` > 0)
    as a dataset at `root`, kept if it exists (collection is deterministic); returns its number of episodes."""
    if not (root / "meta" / "info.json").is_file():
        datasets.disable_progress_bars()  # HF datasets prints one "Map" bar per saved episode
        episodes = [e for e in collect_episodes(env, n_episodes, seed, True, execution_noise) if e.success]
        if not episodes:
            raise LatentFBError("episodes", "at least one successful expert episode", f"0 of {n_episodes}",
                                "collect more episodes (a larger preset)")  # fmt: skip
        tmp = root.with_name(root.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        write_dataset(episodes, env, repo_id, tmp)
        tmp.rename(root)
    return json.loads((root / "meta" / "info.json").read_text())["total_episodes"]


@dataclass(frozen=True)
class TrainJob:
    """One model to train: picklable, so it runs in a worker process or a Ray task."""

    head: str  # latentfb's head (ignored for another policy_type)
    settings: dict[str, Any]  # the config's fields: LatentFBConfig's on top of the head's shipped defaults
    repo_id: str
    root: Path  # the training dataset
    out: Path  # the run folder: out/pretrained_model and out/training_log.json
    seed: int
    batch_size: int
    steps: int = 0  # a fixed budget (ignored with a plateau)
    episodes: list[int] | None = None  # which episodes of `root` train; None: all
    plateau: Plateau | None = None  # train until the held-out demos stop improving instead
    val_root: Path | None = None  # the held-out demos of the plateau (None: `root`)
    val_episodes: list[int] | None = None  # which episodes of the held-out dataset; None: all
    keep_from_min_steps: bool = False  # the plateau's floor binds the kept model too (`train_in_memory`)
    progress: bool = False  # a tqdm bar over the steps (the demo's live model)
    policy_type: str = "latentfb"  # or any LeRobot policy type (act, diffusion: the peers benchmark)
    snapshot_every: int = 0  # > 0: also save the weights every this many steps (out/snapshots/step_<n>)

    @property
    def checkpoint(self) -> Path:
        return self.out / "pretrained_model"

    def describe(self) -> dict[str, Any]:
        """Everything that decides the model (not where it goes), as JSON gives it back."""
        fields = {k: v for k, v in asdict(self).items() if k not in ("out", "progress")}
        if fields["policy_type"] == "latentfb":  # a latentfb job reads as it did before the field (its cache holds)
            del fields["policy_type"]
        if not fields["snapshot_every"]:  # likewise a job without snapshots
            del fields["snapshot_every"]
        return json.loads(json.dumps(fields, default=str))


def job_config(job: TrainJob) -> PreTrainedConfig:
    """The policy config `job` trains: LatentFBConfig's head and settings, or another LeRobot policy type's."""
    if job.policy_type == "latentfb":
        return LatentFBConfig(head=job.head, **job.settings)
    return make_policy_config(job.policy_type, **job.settings)


# Config fields that training fills in from the dataset, so a fresh config cannot know them.
DATA_FIELDS = ("input_features", "output_features", "task_names")


def same_config(job: TrainJob) -> bool:
    """The saved model's config.json agrees with the config `job` resolves to today on every field. A job names only
    its settings, so a default changed since it was trained (recon_cameras, say) would otherwise reuse a model trained
    under the old one. A field the saved config lacks (added since) counts as the value the model was trained with
    (`PRE_FIELD_VALUES`); a field missing from that table is a mismatch: which value reproduces the old model is not
    known here, so the model is trained again. Fields that never change the weights (`NOT_TRAINING_FIELDS`) are not
    compared."""
    fresh = json.loads(json.dumps(draccus.encode(job_config(job), PreTrainedConfig)))
    saved = {**PRE_FIELD_VALUES, **json.loads((job.checkpoint / "config.json").read_text())}
    return all(k in saved and fresh[k] == saved[k] for k in fresh if k not in (*DATA_FIELDS, *NOT_TRAINING_FIELDS))


def reusable(job: TrainJob) -> bool:
    """A finished model counts for `job`: trained from the same job under today's config defaults (`same_config`),
    or from one that differs only in the plateau's step cap while it stopped at its plateau below this cap (training
    is deterministic, so it is the same model)."""
    saved = job.out / JOB_FILE
    if not (job.checkpoint / "model.safetensors").is_file() or not saved.is_file() or not same_config(job):
        return False
    was, now = json.loads(saved.read_text()), job.describe()
    if was == now:
        return True
    if job.plateau is None or was.get("plateau") is None:
        return False
    same_but_cap = {**was, "plateau": {**was["plateau"], "max_steps": job.plateau.max_steps}} == now
    stopped = json.loads((job.out / "training_log.json").read_text())["settings"]["plateau_step"]
    return same_but_cap and stopped is not None and stopped <= job.plateau.max_steps


def train(job: TrainJob) -> Path:
    """Train one model (`training.train_in_memory`, one torch thread) unless `reusable`; returns its
    pretrained_model folder."""
    return train_group([job])[0]


def train_group(jobs: list[TrainJob]) -> list[Path]:
    """Train every job of `jobs` (one configuration, differing only in seed and out: `group_key`) that is not
    `reusable`, as one seed-batched run (`seed_batched`: alone when one is left), one torch thread; returns their
    pretrained_model folders. Each member's folder, training_log.json and job.json are those `train` writes."""
    todo = [job for job in jobs if not reusable(job)]
    if todo:
        torch.set_num_threads(1)
        datasets.disable_progress_bars()
        job = todo[0]
        train_set = LeRobotDataset(job.repo_id, root=job.root, episodes=job.episodes)
        val_set = None
        if job.plateau is not None or job.val_root is not None:  # a fixed budget with held-out demos logs their error
            val_set = LeRobotDataset(job.repo_id, root=job.val_root or job.root, episodes=job.val_episodes)
        tmps = [j.out.with_name(j.out.name + ".tmp") for j in todo]
        for tmp in tmps:
            shutil.rmtree(tmp, ignore_errors=True)
        settings = {"val_dataset": val_set, "plateau": job.plateau, "keep_from_min_steps": job.keep_from_min_steps,
                    "snapshot_every": job.snapshot_every}  # fmt: skip

        def done(member: int) -> None:  # as soon as a member is written: a killed group keeps its finished members
            (tmps[member] / JOB_FILE).write_text(json.dumps(todo[member].describe(), indent=1))
            shutil.rmtree(todo[member].out, ignore_errors=True)
            tmps[member].rename(todo[member].out)

        seed_batched(job_config(job), train_set, job.steps, job.batch_size, [j.seed for j in todo], tmps, job.progress,
                     **settings, on_done=done)  # fmt: skip
    return [job.checkpoint for job in jobs]


# Seeds per seed-batched run (benchmarks/throughput/training, float32, one core): 2 members ran at 0.89× one model's
# model-steps per second, 4 at 1.05×, 8 at 1.14×, 16 at 1.06×; so at most 8, and groups under 4 train alone.
SEED_GROUP, MIN_SEED_GROUP = 8, 4


def group_key(job: TrainJob) -> str | None:
    """Jobs with the same key differ only in seed (and where they go): one seed-batched run trains them. None: this
    job trains alone (LeRobot's policy types, a live progress bar, or a config `why_not_batched` refuses)."""
    if job.policy_type != "latentfb" or job.progress or why_not_batched(job_config(job)) is not None:
        return None
    return json.dumps({k: v for k, v in job.describe().items() if k != "seed"}, sort_keys=True)


def seed_groups(jobs: list[TrainJob], workers: int) -> list[list[int]]:
    """The jobs' indices in groups: those of one `group_key` in ⌈n / SEED_GROUP⌉ groups of near-equal size, or in as
    many as there are workers (and jobs), so no worker idles while another trains a large group; groups that would
    hold fewer than MIN_SEED_GROUP seeds train one seed each."""
    keys: dict[str | None, list[int]] = {}
    for i, job in enumerate(jobs):
        keys.setdefault(group_key(job), []).append(i)
    groups = [[i] for i in keys.pop(None, [])]
    for members in keys.values():
        n = max(math.ceil(len(members) / SEED_GROUP), min(len(members), workers))
        if len(members) // n < MIN_SEED_GROUP:
            n = len(members)
        groups += [members[g::n] for g in range(n)]
    return sorted(groups)


def train_all(jobs: list[TrainJob], workers: int, launcher: str, desc: str = "training") -> list[Path]:
    """`train` every job (`run_jobs`), those of one configuration seed-batched (`seed_groups`); their checkpoints in
    job order."""
    groups = seed_groups(jobs, workers)
    done = run_jobs(train_group, [([jobs[i] for i in group],) for group in groups], workers, launcher, desc)
    paths: list[Path] = [Path()] * len(jobs)
    for group, checkpoints in zip(groups, done, strict=True):
        for i, checkpoint in zip(group, checkpoints, strict=True):
            paths[i] = checkpoint
    return paths


def training_log(run_dir: Path) -> dict[str, Any]:
    """How a finished model's training ended (its training_log.json): steps run, plateau step (None: the cap), the
    step whose weights were kept, and its wall seconds (None in a log written before they were recorded)."""
    settings = json.loads((run_dir / "training_log.json").read_text())["settings"]
    return {
        **{k: settings[k] for k in ("steps", "plateau_step", "kept_step")},
        "wall_seconds": settings.get("wall_seconds"),
    }


def training_summary(run_dir: Path) -> dict[str, Any]:
    """Learning curve and plateau of one model, from its training_log.json."""
    log = json.loads((run_dir / "training_log.json").read_text())
    curve = [{k: row[k] for k in ("step", "loss", "val_loss", "val_action_mse")} for row in log["log"]]
    batched = {"seed_batched": log["settings"]["seed_batched"]} if "seed_batched" in log["settings"] else {}
    return {**{k: log["settings"][k] for k in ("steps", "plateau_step", "kept_step", "episodes")}, **batched,
            "curve": curve}  # fmt: skip


def robustness(paths: list[Path], names: list[str], env: EnvConfig, scales: tuple[float, ...], seed: int,
               n_episodes: int, reference: Path, out: Path, include_expert: bool = False,
               noise_keys: tuple[str, ...] | None = None, plant: float = 0.0,
               trajectory_key: str | None = None, noise_kind: str = "gauss") -> dict[str, Any]:  # fmt: skip
    """One robustness sweep of `paths` (named `names`; none with `include_expert` alone: the scripted expert) on
    episode seeds `seed` …, the noise std being σ × `reference`'s (plant noise: `plant` × the action std), cached
    in `out`; `trajectory_key`: keep each episode's raw observation of that key; `noise_kind`: one of
    `noise.NOISE_KINDS` (`scales` are its severities, `evaluate_robustness`)."""
    cached = cached_sweep(out, paths)
    if cached is not None:
        return cached
    torch.set_num_threads(1)
    result = evaluate_robustness(
        paths, env, list(scales), policy_names=names or None, n_episodes=n_episodes, seed=seed, batch_size=10,
        device="cpu", progress=False, reference_stats=reference, include_expert=include_expert,
        noise_keys=list(noise_keys) if noise_keys else None, plant_noise_scale=plant, trajectory_key=trajectory_key,
        noise_kind=noise_kind,
    )  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result))
    tmp.rename(out)
    out.with_suffix(DIGEST_SUFFIX).write_text(checkpoint_digest(paths))  # last: a sweep without it is not reused
    return result


def checkpoint_digest(paths: list[Path]) -> str:
    """sha256 of what executes in each checkpoint folder of `paths`, in order: every file's name and bytes (symlinks
    followed, so a `variant` hashes its weights), but NOT_EXECUTED; the scripted expert alone ([]) has one digest."""
    digest = hashlib.sha256()
    for path in paths:
        for f in sorted(f for f in Path(path).iterdir() if f.is_file() and f.name not in NOT_EXECUTED):
            digest.update(f.name.encode() + b"\0" + f.read_bytes())
        digest.update(b"\1")  # a checkpoint's end: its files never merge with the next one's
    return digest.hexdigest()


def cached_sweep(out: Path, paths: list[Path]) -> dict[str, Any] | None:
    """The sweep cached in `out` if it evaluated exactly these checkpoints (`checkpoint_digest`), else None. A cache
    file is found by name, and a name outlives what it named: a retrained model, or a twin that now executes its
    snapshots another way, would otherwise be read as the old sweep."""
    digest = out.with_suffix(DIGEST_SUFFIX)
    if not out.is_file() or not digest.is_file() or digest.read_text() != checkpoint_digest(paths):
        return None
    return json.loads(out.read_text())


def variant(ckpt: Path, execution: tuple[tuple[str, Any], ...], out: Path) -> Path:
    """A checkpoint folder with the same weights and processors (symlinked) and the execution overrides `execution`
    ((field, value) pairs) in config.json: an execution variant, no retraining; the checkpoint itself without any."""
    if not execution:
        return ckpt
    out.mkdir(parents=True, exist_ok=True)
    for f in ckpt.iterdir():
        if f.name != "config.json" and not (out / f.name).exists():
            os.symlink(f.resolve(), out / f.name)
    config = json.loads((ckpt / "config.json").read_text())
    config.update({k: list(v) if isinstance(v, tuple) else v for k, v in execution})
    (out / "config.json").write_text(json.dumps(config, indent=2))
    return out


def closed_loop_selection(run_dir: Path, env: EnvConfig, scales: tuple[float, ...], seed: int, n_episodes: int,
                          reference: Path, out: Path, execution: tuple[tuple[str, Any], ...] = (),
                          ) -> dict[str, Any]:  # fmt: skip
    """Closed-loop checkpoint selection: every snapshot of a finished run (`TrainJob.snapshot_every`) swept on episodes
    `seed` … (`robustness`, cached in `out`); the one with the highest robustness AUC is chosen, or with one σ in
    `scales` (no AUC) the highest success there (a tie: the earliest). Returns the snapshots' steps, their scores (AUC
    or success) under `criterion`, each snapshot's success per σ (`success_per_scale`: a collapse that only noise shows
    is visible there), the chosen step and its checkpoint folder. `execution`: the overrides every snapshot is swept
    and chosen under (an arm's execution: `variant`s of the snapshots, in the run folder, so they never outlive it),
    so the chosen checkpoint executes as the arm does; () sweeps each snapshot as saved."""
    steps, snapshots = zip(*run_checkpoints(run_dir, "run_dir"), strict=True)
    names = [f"step_{step}" for step in steps]
    if execution:
        variants = run_dir / "variants" / "_".join(f"{k}={v}" for k, v in execution)
        snapshots = [variant(p, execution, variants / n) for p, n in zip(snapshots, names, strict=True)]
    result = robustness(list(snapshots), names, env, scales, seed, n_episodes, reference, out)
    chosen = best(result, names)
    return {"steps": list(steps), chosen["key"]: chosen["scores"], "criterion": chosen["criterion"],
            "chosen_step": steps[chosen["index"]], "checkpoint": str(snapshots[chosen["index"]]),
            "scales": list(scales), "success_per_scale": [result["policies"][n]["success"] for n in names]}  # fmt: skip


def held_out_action_error(ckpt: Path, repo_id: str, val_root: Path, episodes: list[int] | None = None,
                          ) -> dict[str, float]:  # fmt: skip
    """Where one model's held-out action error comes from (`evaluation.action_error`), on the demos of `val_root`
    (its `episodes`; None: all)."""
    loaded = load_policy("model", ckpt, None, "cpu")
    return action_error_sources(loaded, LeRobotDataset(repo_id, root=val_root, episodes=episodes))


def collapse_diagnostic(run_dir: Path, repo_id: str, data_root: Path, episodes: list[int], out: Path,
                        train_episodes: list[int] | None = None) -> dict[str, Any]:  # fmt: skip
    """The collapse signals (`evaluation.collapse.diagnose`, no rollouts) of a finished run's final model and of
    every snapshot it saved, on the held-out `episodes` of `data_root`, and with `train_episodes` the final model's
    task-free switch signals on those training episodes too (`switch_miss_train`: what a training run reads);
    cached in `out` (a JSON file)."""
    if out.is_file():
        cached = json.loads(out.read_text())
        if "switch_miss" in cached["final"]:  # a cache written before the task-free signals is recomputed
            return cached
    frames = expert_frames(repo_id, data_root, episodes)
    final = load_policy("model", run_dir / "pretrained_model", None, "cpu")
    diagnosed = {"final": diagnose(final, frames)}
    if train_episodes:
        seen = expert_frames(repo_id, data_root, train_episodes)
        skills = switcher_and_posterior(final, seen.states, seen.actions)
        diagnosed["final"]["switch_miss_train"] = switch_signals(*skills, seen.episodes)
    if (run_dir / "snapshots").is_dir():
        diagnosed["snapshots"] = {str(step): diagnose(load_policy("model", path, None, "cpu"), frames)
                                  for step, path in run_checkpoints(run_dir, "run_dir")}  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(diagnosed, indent=1))
    return diagnosed


def expert_frames(repo_id: str, data_root: Path, episodes: list[int]) -> ExpertFrames:
    """The `episodes` of a FetchPush dataset as `ExpertFrames`, in (episode, frame) order, with actions."""
    dataset = LeRobotDataset(repo_id, root=data_root, episodes=episodes)
    order, episode_index = frame_order(dataset)
    columns = numpy_columns(dataset, [OBS_STATE, ACTION])
    return ExpertFrames.of(columns[OBS_STATE][order], columns[ACTION][order], episode_index[order])


def skill_table(ckpt: Path, repo_id: str, val_root: Path) -> dict[str, Any]:
    """Table III statistics and per-task usage of one skill model on the held-out demos of `val_root`, from the
    skill posterior q(δ|z,u)."""
    loaded = load_policy("model", ckpt, None, "cpu", skills=True)
    # LatentFB infers with z ~ q(z|o) (its shipped execution): seeded, so a rerun gives the same statistics (they
    # moved in the third decimal between runs before).
    torch.manual_seed(0)
    episodes = encode_episodes(loaded, LeRobotDataset(repo_id, root=val_root), "posterior", progress=False)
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

"""The paper's FetchPush experiments (§IV-D, Tables IV–VI, Fig. 5) as one reproducible pipeline.

collect expert demos → train every variant (training.py: lerobot-train's policy, processors, optimizer
preset and checkpoint format, with the data held in memory) →
evaluate all of them with `evaluate_robustness` on the same episode seeds at every noise scale →
aggregate mean ± std over training seeds → RESULTS.md + PNGs.
"""

import json
import multiprocessing as mp
import shlex
import shutil
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import datasets
import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from tqdm import tqdm

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.datasets.collect import collect_episodes, write_dataset
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
from lerobot_latentfb.evaluation.robustness import evaluate_robustness, machine_info
from lerobot_latentfb.training import train_in_memory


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


@dataclass
class Preset:
    """Sizes of one benchmark run (`demo`, `quick`, `full`)."""

    n_demos: int  # expert episodes collected (training seeds 0 … n_demos − 1)
    skills_grid: tuple[int, ...]  # (a) number of skills for mdn and latentfb
    fractions: tuple[float, ...]  # (b) training-set fractions for bc, mdn(10), latentfb(20)
    seeds: tuple[int, ...]  # training seeds (the paper: 5 models per setting)
    steps: int  # lerobot-train steps per model
    batch_size: int
    lr: float
    noise_scales: tuple[float, ...]
    n_eval_episodes: int  # per scale; the same seeds for every model and scale
    experiments: tuple[str, ...] = ("skills", "fractions", "ablation")
    workers: int = 2  # parallel training / evaluation processes (one torch thread each)
    latentfb_overrides: dict[str, Any] = field(default_factory=dict)  # extra LatentFBConfig fields, latentfb only
    execution_noise: float = 0.0  # DART demos: execution-noise std while collecting (0 = clean expert demos)


PAPER_SCALES = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3)
QUICK_SCALES = (0.0, 0.1, 0.2, 0.3)
# Chosen on FetchPush success at σ=0 over seeds 100000–100029 (disjoint from EVAL_SEED's): with the paper's
# weights (1, 1) the ELBO's 28-d reconstruction term dominated and latentfb reached 13%; 2 z-samples
# instead of 10 for compute (the same Monte-Carlo objective, 3× cheaper).
LATENTFB_TUNED = {"n_latent_samples": 2, "recon_weight": 0.1, "kl_z_weight": 0.1}
PRESETS = {
    "demo": Preset(200, (), (), (0,), 8000, 256, 1e-3, QUICK_SCALES, 20, ("demo",),
                   latentfb_overrides=LATENTFB_TUNED),
    "quick": Preset(1000, (10, 20), (0.25, 1.0), (0,), 15000, 256, 1e-3, QUICK_SCALES, 50,
                    latentfb_overrides=LATENTFB_TUNED),
    "full": Preset(2000, (5, 10, 20, 100), (0.25, 0.5, 0.75, 1.0), (0, 1, 2, 3, 4), 30000, 256, 1e-3,
                   PAPER_SCALES, 100, latentfb_overrides=LATENTFB_TUNED),
}  # fmt: skip
EVAL_SEED = 200_000  # evaluation episodes share no seed with the training demos or the tuning runs


def plan(preset: Preset) -> dict[str, list[Run]]:
    """Which runs each experiment needs; identical runs are shared between experiments."""
    runs: dict[str, list[Run]] = {}
    for seed in preset.seeds:
        if "demo" in preset.experiments:
            runs.setdefault("demo", []).extend([Run("latentfb", 20, 1.0, seed), Run("mdn", 10, 1.0, seed)])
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
    return runs


def collect(root: Path, n_demos: int, execution_noise: float = 0.0) -> int:
    """Expert demos (seeds 0 … n_demos − 1; DART when `execution_noise` > 0) into `root`, kept if it exists;
    returns the number of (successful) episodes. Written atomically: a half-written dataset never counts."""
    if not (root / "meta" / "info.json").is_file():
        datasets.disable_progress_bars()  # HF datasets prints one "Map" bar per saved episode
        env_cfg = FetchPushEnvConfig()
        episodes = collect_episodes(env_cfg, n_demos, seed=0, execution_noise=execution_noise)
        tmp = root.with_name(root.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        write_dataset([e for e in episodes if e.success], env_cfg, "local/fetch_push", tmp)
        tmp.rename(root)
    return json.loads((root / "meta" / "info.json").read_text())["total_episodes"]


def train(run: Run, preset: Preset, data_root: Path, n_episodes: int, out: Path) -> Path:
    """Train one model in a worker process (skipped when its checkpoint exists); returns pretrained_model.

    Same policy, processors, optimizer preset and checkpoint format as lerobot-train (see training.py);
    one torch thread per worker, because two workers with one thread each beat one with two on 2 cores.
    """
    ckpt = out / "pretrained_model"
    if (ckpt / "model.safetensors").is_file():
        return ckpt
    torch.set_num_threads(1)
    episodes = list(range(max(1, round(run.fraction * n_episodes))))
    dataset = LeRobotDataset("local/fetch_push", root=data_root, episodes=episodes)
    overrides = preset.latentfb_overrides if run.head == "latentfb" else {}
    config = LatentFBConfig(
        head=run.head, n_skills=run.n_skills, optimizer_lr=preset.lr, device="cpu", push_to_hub=False, **overrides
    )
    return train_in_memory(config, dataset, preset.steps, preset.batch_size, run.seed, out, progress=False)


def train_all(runs: list[Run], preset: Preset, data_root: Path, n_episodes: int, work_dir: Path) -> dict[str, Path]:
    jobs = [(r, preset, data_root, n_episodes, work_dir / "train" / r.name) for r in runs]
    with ProcessPoolExecutor(max_workers=preset.workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(train, *job): job[0].name for job in jobs}
        ckpts = {}
        for future in tqdm(as_completed(futures), total=len(futures), desc="training models"):
            ckpts[futures[future]] = future.result()
    return ckpts


def _evaluate(
    paths: list[Path], names: list[str], preset: Preset, command: str, reference: Path, expert: bool
) -> dict[str, Any]:
    torch.set_num_threads(1)
    return evaluate_robustness(
        paths, FetchPushEnvConfig(render_mode=None), list(preset.noise_scales), policy_names=names,
        n_episodes=preset.n_eval_episodes, seed=EVAL_SEED, batch_size=10, device="cpu", command=command,
        progress=False, reference_stats=reference, include_expert=expert,
    )  # fmt: skip


def evaluate_all(
    runs: list[Run], ckpts: dict[str, Path], preset: Preset, command: str, reference: Path
) -> dict[str, Any]:
    """Split the models over the workers; every worker uses the same episode seeds, scales and noise std (the
    full dataset's), and the first adds the scripted expert's row."""
    names = [r.name for r in runs]
    shards = [names[i :: preset.workers] for i in range(preset.workers) if names[i :: preset.workers]]
    with ProcessPoolExecutor(max_workers=len(shards), mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(_evaluate, [ckpts[n] for n in shard], shard, preset, command, reference, i == 0)
                   for i, shard in enumerate(shards)]  # fmt: skip
        results = [f.result() for f in tqdm(futures, desc="robustness sweeps")]
    merged = results[0]
    for other in results[1:]:
        assert other["episode_seeds"] == merged["episode_seeds"]  # matched arms across shards
        merged["policies"].update(other["policies"])
    return merged


def mean_std(values: list[float]) -> tuple[float, float]:
    return float(np.mean(values)), float(np.std(values))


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
    preset_name: str, output_dir: Path, work_dir: Path, command: str, preset: Preset | None = None
) -> dict[str, Any]:
    """Everything: collect, train, evaluate, aggregate; writes results.json into `output_dir`."""
    preset = preset or PRESETS[preset_name]
    start = time.time()
    dart = f"_dart{preset.execution_noise}" if preset.execution_noise else ""
    data_root = work_dir / "data" / f"fetch_push_{preset.n_demos}{dart}"
    n_episodes = collect(data_root, preset.n_demos, preset.execution_noise)
    experiments = plan(preset)
    unique = sorted({r for runs in experiments.values() for r in runs}, key=lambda r: r.name)
    ckpts = train_all(unique, preset, data_root, n_episodes, work_dir)
    train_seconds = time.time() - start
    robustness = evaluate_all(unique, ckpts, preset, command, data_root)
    per_run = robustness["policies"]
    label = {"skills": lambda r: (r.head, r.n_skills), "fractions": lambda r: (r.head, r.fraction),
             "ablation": lambda r: r.head, "demo": lambda r: r.head}  # fmt: skip
    tables = {exp: aggregate(runs, per_run, label[exp]) for exp, runs in experiments.items()}
    result = {
        "preset": preset_name, "preset_config": asdict(preset), "command": command,
        "machine": machine_info(), "commit": _commit(), "n_train_episodes": n_episodes,
        "train_seconds": train_seconds, "wall_seconds": time.time() - start,
        "noise_scales": list(preset.noise_scales), "episode_seeds": robustness["episode_seeds"],
        "runs": {r.name: {**asdict(r), **{k: per_run[r.name][k] for k in RUN_KEYS}} for r in unique},
        "expert": {k: per_run["expert"][k] for k in RUN_KEYS}, "noise_reference": robustness["noise_reference"],
        "tables": {exp: {_key(k): v for k, v in t.items()} for exp, t in tables.items()},
    }  # fmt: skip
    output_dir.mkdir(parents=True, exist_ok=True)
    (output_dir / "results.json").write_text(json.dumps(result, indent=2))
    return result


RUN_KEYS = ("success", "ci_low", "ci_high", "auc", "episode_success")


def _key(group: Any) -> str:
    return "/".join(str(g) for g in group) if isinstance(group, tuple) else str(group)


def _commit() -> str:
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def shell_command() -> str:
    return shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]])

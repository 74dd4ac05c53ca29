"""`latentfb-bench --benchmark=soak`: every head at its shipped defaults, 10k steps, on FetchPush demos and on
adversarial data; writes benchmarks/soak.json and benchmarks/soak.md.

Adversarial data (`evaluation/soak.py`'s `adversarial`): constant dimensions, long runs of exactly repeated zero
actions, 1% outlier frames at 100× the std. Reports, per head and dataset, every non-finite parameter or loss
(a non-finite loss stops training with the policy's LatentFBError) and the largest |z|, σ and gain reached.
"""

import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import datasets
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.benchmarks.core import Benchmark, save, write_lines
from lerobot_latentfb.benchmarks.jobs import run_jobs
from lerobot_latentfb.configuration_latentfb import HEADS, LatentFBConfig
from lerobot_latentfb.datasets.collect import collect_episodes, write_dataset
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
from lerobot_latentfb.evaluation.soak import adversarial, soak
from lerobot_latentfb.provenance import header, provenance, started

RESULTS = "soak.json"
REPO_ID = "local/fetch_push"


@dataclass(frozen=True)
class Preset:
    steps: int = 10_000  # training steps per model
    episodes: int = 200  # expert episodes attempted (seeds 0…); the failed ones are dropped
    batch_size: int = 256
    every: int = 100  # steps between magnitude measurements (finiteness is checked every step)
    workers: int = 2  # parallel training processes (one torch thread each)


PRESETS = {
    "default": Preset(),  # the committed benchmarks/soak.md
    "tiny": Preset(steps=4, episodes=2, batch_size=16, every=2, workers=1),  # the pipeline in seconds (tests)
}


def job(head: str, root: Path, steps: int, batch_size: int, every: int, out: Path) -> dict[str, Any]:
    """A worker job: soak `head` at its shipped defaults on the dataset at `root` (one torch thread)."""
    torch.set_num_threads(1)
    datasets.disable_progress_bars()
    dataset = LeRobotDataset(REPO_ID, root=root)
    return soak(LatentFBConfig(head=head, device="cpu"), dataset, steps, batch_size, out, every)


def run(preset_name: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    """Collect the demos, make them adversarial, soak every head on both; datasets and checkpoints are
    temporary (under `work_dir`)."""
    preset, start = PRESETS[preset_name], started()
    datasets.disable_progress_bars()
    work_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=work_dir) as tmp:
        env_cfg = FetchPushEnvConfig()
        episodes = [e for e in collect_episodes(env_cfg, preset.episodes, seed=0) if e.success]
        roots = {"fetchpush": Path(tmp) / "fetchpush", "adversarial": Path(tmp) / "adversarial"}
        write_dataset(episodes, env_cfg, REPO_ID, roots["fetchpush"], progress=False)
        write_dataset(adversarial(episodes), env_cfg, REPO_ID, roots["adversarial"], progress=False)
        names = [f"{h}/{d}" for d in roots for h in HEADS]
        jobs = [(h, root, preset.steps, preset.batch_size, preset.every, Path(tmp) / f"{h}_{d}")
                for d, root in roots.items() for h in HEADS]  # fmt: skip
        results = dict(zip(names, run_jobs(job, jobs, preset.workers, launcher, "soak"), strict=True))
    result = {"benchmark": "soak", "preset": preset_name, "preset_config": asdict(preset),
              **provenance(command, start), "episodes": len(episodes), "steps": preset.steps,
              "results": results}  # fmt: skip
    return save(result, output_dir, RESULTS)


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    """soak.md from soak.json (bc has no latent state, skills or gains: its magnitudes are "—"). Reads the
    soak.json of `benchmarks/soak.py` too (written before this module: no preset, the same keys otherwise)."""
    results = result["results"]
    total = sum(len(r["non_finite_parameters"]) + (r["loss_error"] is not None) for r in results.values())
    lines = [
        "# Soak: non-finite values and magnitudes over long training", "",
        *header(result, RESULTS),
        f"- {next(iter(results.values()))['steps']} steps per model, batch "
        f"{result.get('preset_config', {}).get('batch_size', 256)}, shipped head defaults; data: {result['episodes']} "
        "FetchPush expert demos, and the same demos made adversarial (constant dims, runs of exact zero actions, "
        "1% outliers at 100× std)",
        f"- **non-finite events in total: {total}**", "",
        "| head / data | non-finite parameters | loss error | max abs z | max σ | max gain |",
        "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for name, r in results.items():
        mags = ["—"] * 3 if name.startswith("bc/") else [f"{r[k]:.3g}" for k in ("max_abs_z", "max_sigma", "max_gain")]
        lines.append(
            f"| {name} | {len(r['non_finite_parameters'])} | {r['loss_error'] or '—'} | " + " | ".join(mags) + " |"
        )
    return write_lines(lines, output_dir / "soak.md")


BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="default",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: Path("benchmarks"),
    work_dir=Path("outputs/bench/soak"),
    results_file=lambda preset: RESULTS,
)

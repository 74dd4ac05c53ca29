"""What every benchmark shares: the `Benchmark` record the registry lists, the fixed-budget training job, the
results file; the provenance header of every report (command, commit, machine, wall time) is re-exported.

Collecting FetchPush demos, running jobs in a process pool or on Ray, and training are the shared core's
(`evaluation/pipeline.py`, `training.py`); provenance and the header are `provenance.py`'s, shared with the
evaluation reports. This module only binds them.
"""

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import datasets
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.pipeline import run_jobs
from lerobot_latentfb.provenance import header, provenance, started  # noqa: F401  (the benchmarks' imports)
from lerobot_latentfb.training import train_in_memory

RESULTS_JSON = "results.json"


@dataclass(frozen=True)
class Benchmark:
    """One benchmark, as `latentfb-bench --benchmark=<name> --preset=<preset>` runs it.

    `run(preset, output_dir, work_dir, command, launcher)` does the work and saves the JSON-able result it returns
    into `output_dir` (as `results_file(preset)`); `write_report(result, output_dir)` writes the report from that
    result alone (so `--report_only` re-renders it) and returns its path.
    """

    presets: Mapping[str, Any]  # preset name → its settings
    default_preset: str
    run: Callable[[str, Path, Path, str, str], dict[str, Any]]
    write_report: Callable[[dict[str, Any], Path], Path]
    output_dir: Callable[[str], Path]  # preset → where its results go by default
    work_dir: Path  # datasets and checkpoints
    results_file: Callable[[str], str] = lambda preset: RESULTS_JSON

    def check_preset(self, name: str, benchmark: str) -> Any:
        if name not in self.presets:
            raise LatentFBError("preset", f"one of {sorted(self.presets)} for --benchmark={benchmark}", repr(name),
                                f"pass --preset={self.default_preset}")  # fmt: skip
        return self.presets[name]


def train_fixed(head: str, settings: dict[str, Any], repo_id: str, root: Path, episodes: list[int] | None, steps: int,
                batch_size: int, seed: int, out: Path) -> Path:  # fmt: skip
    """A worker job: train `head` with config `settings` on `episodes` of the dataset at `root` for a fixed
    number of steps (`training.train_in_memory`, one torch thread); returns the pretrained_model folder.
    `episodes` None: all of them."""
    torch.set_num_threads(1)
    datasets.disable_progress_bars()
    dataset = LeRobotDataset(repo_id, root=root, episodes=episodes)
    config = LatentFBConfig(head=head, **settings)
    return train_in_memory(config, dataset, steps, batch_size, seed=seed, output_dir=out, progress=False)


def run_all(fn: Callable, jobs: list[tuple], workers: int, launcher: str, desc: str) -> list[Any]:
    """`fn(*job)` for every job, in job order: in `workers` processes or on Ray (`pipeline.run_jobs`), or in this
    process when one local worker is asked for (a tiny preset: no process start-up)."""
    if workers == 1 and launcher == "local":
        return [fn(*job) for job in jobs]
    return run_jobs(fn, jobs, workers, launcher, desc)


def train_all(jobs: list[tuple], workers: int, launcher: str) -> list[Path]:
    """`train_fixed(*job)` for every job (`run_all`)."""
    return run_all(train_fixed, jobs, workers, launcher, "training")


def save(result: dict[str, Any], output_dir: Path, name: str = RESULTS_JSON) -> dict[str, Any]:
    """Write `result` as `output_dir/name` (the file `--report_only` re-renders from); returns it."""
    output_dir.mkdir(parents=True, exist_ok=True)
    (output_dir / name).write_text(json.dumps(result, indent=2))
    return result


def write_lines(lines: list[str], path: Path) -> Path:
    """A report: `lines`, one a line, ending with a newline; returns its path."""
    path.write_text("\n".join(lines) + "\n")
    return path

"""`latentfb-bench --benchmark=fetchpush` (the default): the paper's FetchPush tables and the powered study.

Thin: the presets and pipelines are `evaluation/fetchpush_bench.py` (demo, quick, full → results.json, RESULTS.md)
and `evaluation/study.py` (study, study_tiny → study.json, STUDY.md), both on `evaluation/pipeline.py`.
"""

from pathlib import Path
from typing import Any

from lerobot_latentfb.benchmarks.core import Benchmark
from lerobot_latentfb.evaluation.fetchpush_bench import PRESETS as BENCH_PRESETS
from lerobot_latentfb.evaluation.fetchpush_bench import run_benchmark
from lerobot_latentfb.evaluation.fetchpush_report import write_results
from lerobot_latentfb.evaluation.study import PRESETS as STUDY_PRESETS
from lerobot_latentfb.evaluation.study import run_study
from lerobot_latentfb.evaluation.study_report import write_study

PRESETS = {**BENCH_PRESETS, **STUDY_PRESETS}


def run(preset: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    pipeline = run_study if preset in STUDY_PRESETS else run_benchmark
    return pipeline(preset, output_dir, work_dir, command, launcher=launcher)


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    return (write_study if result["preset"] in STUDY_PRESETS else write_results)(result, output_dir)


BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="quick",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: Path("outputs/demo") if preset == "demo" else Path("benchmarks/fetchpush") / preset,
    work_dir=Path("outputs/bench/fetchpush"),
    results_file=lambda preset: "study.json" if preset in STUDY_PRESETS else "results.json",
)

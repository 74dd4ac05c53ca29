"""`latentfb-bench`: every benchmark, end to end, its results written by this command.

    latentfb-bench --preset=quick   # FetchPush (the default benchmark), ≤ 30 min on 2 cores
    latentfb-bench --preset=full    # the paper's grid: C ∈ {5,10,20,100}, 4 fractions, 5 seeds
    latentfb-bench --preset=demo    # `make demo`: 300 demos, LatentFB(20) vs MDN(20), 4 noise scales
    latentfb-bench --preset=study   # the powered study (tuning, plateau training, paired inference): STUDY.md
    latentfb-bench --benchmark=skills --preset=default    # benchmarks/skills: skill statistics and stability
    latentfb-bench --benchmark=writing --preset=default   # benchmarks/writing: synthetic letters, latent Fréchet
    latentfb-bench --benchmark=multitask --preset=default # benchmarks/multitask: MetaWorld MT10, one policy per head
    latentfb-bench --benchmark=latency --preset=default   # benchmarks/latency.md: select_action and training speed
    latentfb-bench --benchmark=soak --preset=default      # benchmarks/soak.md: non-finite values over 10k steps
    latentfb-bench --benchmark=coverage                   # benchmarks/statistics: the intervals' coverage, simulated
    latentfb-bench --index                                # benchmarks/README.md: the index of every committed result

The benchmarks and their presets are `lerobot_latentfb.benchmarks.BENCHMARKS`. Writes the results JSON, the
report and its PNGs into --output_dir (default: the benchmark's folder for the preset, e.g.
benchmarks/fetchpush/<preset>, outputs/demo for the demo); datasets and checkpoints go to --work_dir.
"""

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from lerobot_latentfb.benchmarks import get_benchmark
from lerobot_latentfb.provenance import changes_since, command_line
from lerobot_latentfb.scripts.cli import guarded, parse


@dataclass
class BenchConfig:
    benchmark: str = "fetchpush"  # one of lerobot_latentfb.benchmarks.BENCHMARKS (fetchpush, lasa, coverage, ...)
    preset: str | None = None  # default: the benchmark's (fetchpush: quick; skills, writing: default)
    output_dir: Path | None = None  # default: the benchmark's for the preset (benchmarks/<benchmark>/...)
    work_dir: Path | None = None  # datasets + checkpoints; default outputs/bench/<benchmark>
    launcher: str = "local"  # local | ray: where the train/evaluate jobs run (Ray: `pip install -e ".[scale]"`)
    report_only: bool = False  # rewrite the report and the PNGs from an existing results JSON, run nothing
    index: bool = False  # write benchmarks/README.md, the index of every results file under benchmarks/; run nothing


def main(argv: list[str] | None = None) -> None:
    guarded(lambda: run(parse(BenchConfig, sys.argv[1:] if argv is None else argv)))


def run(cfg: BenchConfig) -> Path:
    """Run (or with report_only re-render) one benchmark preset; returns the report's path. With index: write the
    results index (benchmarks/README.md) instead and return its path."""
    if cfg.index:
        from lerobot_latentfb.benchmarks.results_index import write

        path = write()
        print(f"index: {path}")
        return path
    benchmark = get_benchmark(cfg.benchmark)
    preset = cfg.preset or benchmark.default_preset
    benchmark.check_preset(preset, cfg.benchmark)
    output_dir = cfg.output_dir or benchmark.output_dir(preset)
    if cfg.report_only:
        result = json.loads((output_dir / benchmark.results_file(preset)).read_text())
        result["report_command"] = command_line()
        result["code_since"] = changes_since(result.get("commit"))
    else:
        result = benchmark.run(preset, output_dir, cfg.work_dir or benchmark.work_dir, command_line(), cfg.launcher)
    path = benchmark.write_report(result, output_dir)
    print(path.read_text())
    print(f"report: {path}\nplots: {sorted(str(p) for p in output_dir.glob('*.png'))}")
    return path


if __name__ == "__main__":
    main()

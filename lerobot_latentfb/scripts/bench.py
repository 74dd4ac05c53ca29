"""`latentfb-bench fetchpush`: the paper's FetchPush tables, end to end, written by this command.

    latentfb-bench --preset=quick   # ≤ 30 min on 2 cores: fewer seeds, skills and fractions
    latentfb-bench --preset=full    # the paper's grid: C ∈ {5,10,20,100}, 4 fractions, 5 seeds
    latentfb-bench --preset=demo    # `make demo`: 200 demos, LatentFB(20) vs MDN(10), 4 noise scales
    latentfb-bench --preset=study   # the powered study (tuning, plateau training, paired inference): STUDY.md

Writes results.json, RESULTS.md and PNGs into --output_dir (default benchmarks/fetchpush/<preset>,
outputs/demo for the demo);
datasets and checkpoints go to --work_dir and are reused when the command is rerun.
"""

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.fetchpush_bench import PRESETS, run_benchmark
from lerobot_latentfb.evaluation.fetchpush_report import write_results
from lerobot_latentfb.evaluation.study import PRESETS as STUDY_PRESETS
from lerobot_latentfb.evaluation.study import run_study
from lerobot_latentfb.evaluation.study_report import write_study
from lerobot_latentfb.provenance import command_line
from lerobot_latentfb.scripts.cli import guarded, parse


@dataclass
class BenchConfig:
    benchmark: str = "fetchpush"  # the only benchmark so far
    preset: str = "quick"  # demo | quick | full | study | study_tiny
    output_dir: Path | None = None  # default benchmarks/fetchpush/<preset> (outputs/demo for the demo)
    work_dir: Path = Path("outputs/bench/fetchpush")  # datasets + checkpoints (reused on rerun)
    launcher: str = "local"  # local | ray: where the train/evaluate jobs run (Ray: `pip install -e ".[scale]"`)
    report_only: bool = False  # rewrite RESULTS.md and the PNGs from an existing results.json, run nothing


def main(argv: list[str] | None = None) -> None:
    guarded(lambda: run(parse(BenchConfig, sys.argv[1:] if argv is None else argv)))


def run(cfg: BenchConfig) -> None:
    if cfg.benchmark != "fetchpush":
        raise LatentFBError("benchmark", "'fetchpush'", repr(cfg.benchmark), "pass --benchmark=fetchpush")
    if cfg.preset not in {**PRESETS, **STUDY_PRESETS}:
        known = sorted({**PRESETS, **STUDY_PRESETS})
        raise LatentFBError("preset", f"one of {known}", repr(cfg.preset), "pass --preset=quick")
    default = Path("outputs/demo") if cfg.preset == "demo" else Path("benchmarks/fetchpush") / cfg.preset
    output_dir = cfg.output_dir or default
    study = cfg.preset in STUDY_PRESETS
    # (results file, pipeline, report writer): the study presets write study.json and STUDY.md
    saved, pipeline, writer = ("study.json", run_study, write_study) if study else \
        ("results.json", run_benchmark, write_results)  # fmt: skip
    if cfg.report_only:
        result = json.loads((output_dir / saved).read_text())
        result["report_command"] = command_line()
    else:
        result = pipeline(cfg.preset, output_dir, cfg.work_dir, command_line(), launcher=cfg.launcher)
    path = writer(result, output_dir)
    print(path.read_text())
    print(f"report: {path}\nplots: {sorted(str(p) for p in output_dir.glob('*.png'))}")


if __name__ == "__main__":
    main()

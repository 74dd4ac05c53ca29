"""The benchmarks `latentfb-bench --benchmark=<name> --preset=<preset>` runs: one module each, listed here.

A benchmark module defines its presets, a `run` that does the work and saves its result, a `write_report` that
renders the report from that result, and one `core.Benchmark` record `BENCHMARK` binding them with its default
output and work folders. Adding a benchmark = one module + one line in `BENCHMARKS`. The jobs they share (demo
collection, training, robustness sweeps, the process pool or Ray) are `jobs.py`'s; the committed results live in
the top-level `benchmarks/` folder. Modules are imported when their benchmark is asked for, so the command starts
without importing every benchmark's dependencies.
"""

import importlib

from lerobot_latentfb.benchmarks.core import Benchmark
from lerobot_latentfb.errors import LatentFBError

BENCHMARKS: dict[str, str] = {  # name → what it measures; the module is lerobot_latentfb.benchmarks.<name>
    "fetchpush": "the paper's FetchPush tables (demo/quick/full) and the study",
    "skills": "FetchPush skill statistics and latent stability, MDN(20) vs LatentFB(20)",
    "writing": "synthetic letters: stopping, success, latent Fréchet, skills per letter",
    "multitask": "MetaWorld MT10: one policy per head, state + task string (Tables I–III)",
    "latency": "select_action latency and training throughput per head, vs ACT and Diffusion",
    "soak": "every head 10k steps on FetchPush and adversarial data: non-finite values, magnitudes",
    "lasa": "LASA human handwriting demos: every head, observation and plant noise, perturbed starts",
    "segmentation": "known switching systems: inferred skills and goals against the truth (ARI, NMI, goals)",
    "peers": "latentfb against ACT and Diffusion on FetchPush (split state): perturbation kinds, latency, cost",
    "throughput": "where the time of many seeds goes: a robustness sweep's CPU profile (env, policy, noise, rest)",
    "coverage": "how often the reports' 95% intervals cover the truth: simulated studies with known variance",
}


def get_benchmark(name: str) -> Benchmark:
    """The registered benchmark `name` (its module imported now); a LatentFBError listing the known ones otherwise."""
    if name not in BENCHMARKS:
        raise LatentFBError("benchmark", f"one of {sorted(BENCHMARKS)}", repr(name), "pass --benchmark=fetchpush")
    return importlib.import_module(f"lerobot_latentfb.benchmarks.{name}").BENCHMARK


__all__ = ["BENCHMARKS", "Benchmark", "get_benchmark"]

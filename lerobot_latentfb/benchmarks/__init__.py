"""The benchmarks `latentfb-bench --benchmark=<name> --preset=<preset>` runs: one module each, listed here.

A benchmark module defines its presets, a `run` that does the work and saves its result, a `write_report` that
renders the report from that result, and one `core.Benchmark` record `BENCHMARK` binding them with its default
output and work folders. Adding a benchmark = one module + one line in `BENCHMARKS`. The shared pieces (demo
collection, the training job, process pool or Ray, the provenance header) are `core.py`'s and
`evaluation/pipeline.py`'s; the committed results live in the top-level `benchmarks/` folder.
"""

from lerobot_latentfb.benchmarks import fetchpush, latency, multitask, skills, soak, writing
from lerobot_latentfb.benchmarks.core import Benchmark
from lerobot_latentfb.errors import LatentFBError

BENCHMARKS: dict[str, Benchmark] = {
    "fetchpush": fetchpush.BENCHMARK,  # the paper's FetchPush tables (demo/quick/full) and the study
    "skills": skills.BENCHMARK,  # FetchPush skill statistics and latent stability, MDN(20) vs LatentFB(20)
    "writing": writing.BENCHMARK,  # synthetic letters: stopping, success, latent Fréchet, skills per letter
    "multitask": multitask.BENCHMARK,  # MetaWorld MT10: one policy per head, state + task string (Tables I–III)
    "latency": latency.BENCHMARK,  # select_action latency and training throughput per head, vs ACT and Diffusion
    "soak": soak.BENCHMARK,  # every head 10k steps on FetchPush and adversarial data: non-finite values, magnitudes
}


def get_benchmark(name: str) -> Benchmark:
    """The registered benchmark `name`; a LatentFBError listing the known ones otherwise."""
    if name not in BENCHMARKS:
        raise LatentFBError("benchmark", f"one of {sorted(BENCHMARKS)}", repr(name), "pass --benchmark=fetchpush")
    return BENCHMARKS[name]


__all__ = ["BENCHMARKS", "Benchmark", "get_benchmark"]

"""The tiny FetchPush benchmark through Ray tasks, in a process of its own, so that a test can stop a hung Ray cluster
with it (`tests/test_fetchpush_bench.py`). argv: output_dir work_dir; results.json goes to output_dir."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import ray  # noqa: E402
from test_fetchpush_bench import TINY_DEMO  # noqa: E402

from lerobot_latentfb.benchmarks import fetchpush as bench  # noqa: E402

try:
    bench.run_benchmark("tiny", Path(sys.argv[1]), Path(sys.argv[2]), "pytest", TINY_DEMO, "ray")
finally:
    ray.shutdown()

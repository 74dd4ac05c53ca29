"""Replaced by `latentfb-bench --benchmark=soak` (lerobot_latentfb/benchmarks/soak.py), which writes
benchmarks/soak.json and soak.md (`--report_only=true` re-renders soak.md from soak.json)."""

import sys

sys.exit("error: benchmarks/soak.py is replaced. Fix: run `latentfb-bench --benchmark=soak --preset=default`")

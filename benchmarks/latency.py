"""Replaced by `latentfb-bench --benchmark=latency` (lerobot_latentfb/benchmarks/latency.py), which writes
benchmarks/latency.json and latency.md (`make bench-latency` installs the `bench` extra and runs it)."""

import sys

sys.exit("error: benchmarks/latency.py is replaced. Fix: run `latentfb-bench --benchmark=latency --preset=default`")

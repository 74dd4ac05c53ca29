"""Replaced by `latentfb-bench --benchmark=writing` (lerobot_latentfb/benchmarks/writing.py), which writes here."""

import sys

sys.exit("error: benchmarks/writing/run.py is replaced. Fix: run `latentfb-bench --benchmark=writing --preset=default`")

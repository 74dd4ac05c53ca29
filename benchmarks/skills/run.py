"""Replaced by `latentfb-bench --benchmark=skills` (lerobot_latentfb/benchmarks/skills.py), which writes here."""

import sys

sys.exit("error: benchmarks/skills/run.py is replaced. Fix: run `latentfb-bench --benchmark=skills --preset=default`")

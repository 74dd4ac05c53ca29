"""`latentfb-bench --benchmark=throughput`: where the time of training and evaluating many seeds goes (issue "More
training seeds per hour"). Its first preset, `eval_profile`, profiles one robustness sweep; the seed-batched training
rows come with the batched trainer.

`eval_profile`: a committed demo LatentFB(20) (`benchmarks/fetchpush/demo_models/checkpoints`) swept on FetchPush over
the headline's Gaussian grid, 20 episodes per σ in vector envs of 10, under cProfile with CPU time (`time.process_time`,
so a loaded machine inflates no share) at one torch thread, as every benchmark worker runs. Each bucket is the CPU
time inside one set of entry points (cumulative, so a bucket holds what its entry points call):
- env step: the vector env's `step` (FetchPush's MuJoCo step and its observation);
- env reset and construction: the vector env's `reset` and `create_envs`;
- policy: `LatentFBPolicy.select_action` (Algorithm 1, its checks);
- noise: the observation and action noise steps (`evaluation.noise`);
- the rest: LeRobot's rollout loop, the processors (normalise, device, batch), loading and bookkeeping.
The question it answers: is the policy forward ≥ 30% of a sweep (then batching several checkpoints per env step
pays), or not (then the effort goes where the profile points).
"""

import cProfile
import pstats
import time
from pathlib import Path
from typing import Any

import torch

from lerobot_latentfb.benchmarks.core import Benchmark, save, write_lines
from lerobot_latentfb.envs import FetchPushEnvConfig
from lerobot_latentfb.evaluation.robustness import evaluate_robustness
from lerobot_latentfb.provenance import header, provenance, started

CHECKPOINTS = Path(__file__).parents[2] / "benchmarks" / "fetchpush" / "demo_models" / "checkpoints"
PRESETS = {
    # the headline's Gaussian grid; 20 episodes per σ (4 vector-env batches of 10 per σ)
    "eval_profile": {"model": "latentfb_C20_f100_s0", "scales": (0.0, 0.1, 0.2, 0.3), "n_episodes": 20,
                     "batch_size": 10},
    "eval_profile_tiny": {"model": "latentfb_C20_f100_s0", "scales": (0.0, 0.3), "n_episodes": 2, "batch_size": 2},
}  # fmt: skip
POLICY_THRESHOLD = 0.30  # the issue's: batch checkpoints per env step only if the policy forward is ≥ 30% of a sweep
# bucket → (file suffix, function name) of its entry points
BUCKETS = {
    "env step": [("gymnasium/vector/sync_vector_env.py", "step")],
    "env reset and construction": [("gymnasium/vector/sync_vector_env.py", "reset"),
                                   ("lerobot_latentfb/envs/fetch_push.py", "create_envs")],
    "policy (select_action)": [("lerobot_latentfb/modeling_latentfb.py", "select_action")],
    "noise": [("lerobot_latentfb/evaluation/noise.py", "observation"),
              ("lerobot_latentfb/evaluation/noise.py", "action")],
}  # fmt: skip


def bucket_seconds(stats: pstats.Stats) -> dict[str, float]:
    """CPU seconds per bucket: the cumulative time of its entry points (recursive calls counted once)."""
    out = {}
    for bucket, entries in BUCKETS.items():
        out[bucket] = sum(ct for (path, _, name), (_, _, _, ct, _) in stats.stats.items()  # type: ignore[attr-defined]
                          if any(path.endswith(suffix) and name == fn for suffix, fn in entries))  # fmt: skip
    return out


def run(preset: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    del work_dir, launcher  # nothing is trained or cached; one process
    start, settings = started(), PRESETS[preset]
    torch.set_num_threads(1)
    model = CHECKPOINTS / settings["model"]
    profiler = cProfile.Profile(time.process_time)
    profiler.enable()
    sweep = evaluate_robustness([model], FetchPushEnvConfig(render_mode=None), list(settings["scales"]),
                                n_episodes=settings["n_episodes"], batch_size=settings["batch_size"], progress=False,
                                reference_stats=CHECKPOINTS / "noise_reference")  # fmt: skip
    profiler.disable()
    stats = pstats.Stats(profiler)
    total = stats.total_tt  # type: ignore[attr-defined]
    seconds = bucket_seconds(stats)
    seconds["the rest"] = total - sum(seconds.values())
    result = {"preset": preset, "settings": {**settings, "scales": list(settings["scales"])},
              "cpu_seconds": total, "episodes": len(settings["scales"]) * settings["n_episodes"],
              "buckets": seconds, "success": sweep["policies"][next(iter(sweep["policies"]))]["success"],
              **provenance(command, start)}  # fmt: skip
    return save(result, output_dir)


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    total, buckets = result["cpu_seconds"], result["buckets"]
    policy = buckets["policy (select_action)"] / total
    s = result["settings"]
    lines = [f"# Where a robustness sweep's time goes ({result['preset']})", "", *header(result),
             f"- sweep: `{s['model']}` (a committed demo model) on FetchPush, σ ∈ {s['scales']}, {s['n_episodes']} "
             f"episodes per σ in vector envs of {s['batch_size']}, one torch thread; CPU time under cProfile "
             "(`time.process_time`), each bucket the cumulative time of its entry points (`benchmarks/throughput.py`)",
             "", "| bucket | CPU s | share |", "|---|---|---|"]  # fmt: skip
    lines += [f"| {name} | {sec:.2f} | {100 * sec / total:.0f}% |" for name, sec in buckets.items()]
    largest = max(buckets, key=buckets.get)
    pays = policy >= POLICY_THRESHOLD
    lines += [f"| total ({result['episodes']} episodes) | {total:.2f} | 100% |", "",
              f"The policy's `select_action` is {100 * policy:.0f}% of the sweep: {'at or above' if pays else 'below'} "
              f"the {100 * POLICY_THRESHOLD:.0f}% at which evaluating several checkpoints in one batched forward per "
              f"env step would pay{': batch them' if pays else ''}. The largest bucket is {largest} "
              f"({100 * buckets[largest] / total:.0f}%).", ""]  # fmt: skip
    return write_lines(lines, output_dir / "RESULTS.md")


BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="eval_profile",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: Path("benchmarks") / "throughput" / preset,
    work_dir=Path("outputs") / "bench" / "throughput",
)

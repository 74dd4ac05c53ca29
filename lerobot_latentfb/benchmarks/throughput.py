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

`training`: model-steps per second of the shipped LatentFB (C = 20) on FetchPush DART demos at batch 256, one torch
thread a process, each measurement in fresh processes: one model trained alone (`train_in_memory`), seed-batched runs
of K members (`seed_batched`), each in float32 and with bfloat16 GEMMs (`policy.train_bf16`), and on both cores at once
today's practice (a 2-worker pool of single models) against two seed-batched processes. A rate is
K × (S₂ − S₁) / (t₂ − t₁) over two runs of S₁ and S₂ steps, so set-up and saving cancel out; the memory is each
process's peak RSS, and its rise over one model alone.
"""

import cProfile
import multiprocessing as mp
import pstats
import resource
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import datasets
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.benchmarks.core import Benchmark, save, write_lines
from lerobot_latentfb.benchmarks.fetchpush_arms import REPO_ID
from lerobot_latentfb.benchmarks.jobs import collect_demos
from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.envs import FetchPushEnvConfig
from lerobot_latentfb.evaluation.robustness import evaluate_robustness
from lerobot_latentfb.provenance import header, provenance, started
from lerobot_latentfb.seed_batched import seed_batched
from lerobot_latentfb.training import train_in_memory

CHECKPOINTS = Path(__file__).parents[2] / "benchmarks" / "fetchpush" / "demo_models" / "checkpoints"
PRESETS = {
    # the headline's Gaussian grid; 20 episodes per σ (4 vector-env batches of 10 per σ)
    "eval_profile": {"model": "latentfb_C20_f100_s0", "scales": (0.0, 0.1, 0.2, 0.3), "n_episodes": 20,
                     "batch_size": 10},
    "eval_profile_tiny": {"model": "latentfb_C20_f100_s0", "scales": (0.0, 0.3), "n_episodes": 2, "batch_size": 2},
    # the shipped LatentFB (C = 20, 256 × 256) at the benchmarks' batch; 200 DART demos (the data's size changes no
    # step's cost); K members per seed-batched run; both cores: 8 members a process
    "training": {"n_demos": 200, "batch_size": 256, "settings": {}, "members": (2, 4, 8, 16), "bf16": (8, 16),
                 "both_cores": 8, "steps": (50, 350)},
    "training_tiny": {"n_demos": 4, "batch_size": 16, "settings": {"hidden_dims": (16,), "n_skills": 3},
                      "members": (2,), "bf16": (2,), "both_cores": 2, "steps": (2, 6)},
}  # fmt: skip
DART_NOISE = 0.3  # the benchmarks' DART execution noise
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


def timed_training(root: Path, settings: dict[str, Any], batch_size: int, members: int, steps: int,
                   bf16: bool) -> tuple[float, float]:  # fmt: skip
    """Wall seconds of one training run of `steps` steps (`members` = 0: `train_in_memory` alone, else a seed-batched
    run of that many) in this fresh process, one torch thread, and the process's peak RSS in MB."""
    torch.set_num_threads(1)
    datasets.disable_progress_bars()
    dataset = LeRobotDataset(REPO_ID, root=root)
    config = LatentFBConfig(head="latentfb", device="cpu", push_to_hub=False, train_bf16=bf16, **settings)
    with TemporaryDirectory() as tmp:
        begin = time.perf_counter()
        if members == 0:
            train_in_memory(config, dataset, steps, batch_size, 0, Path(tmp), progress=False)
        else:
            seed_batched(config, dataset, steps, batch_size, list(range(members)),
                         [Path(tmp) / str(k) for k in range(members)], progress=False)  # fmt: skip
        seconds = time.perf_counter() - begin
    return seconds, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def training_rate(root: Path, s: dict[str, Any], members: int, bf16: bool = False, processes: int = 1) -> dict:
    """Model-steps per second of `processes` identical runs at once, summed over them, from the two step counts' times
    (both in the row's own fresh processes); and the peak RSS of one such process (the longer run's)."""
    times, rss = [], 0.0
    with ProcessPoolExecutor(processes, mp_context=mp.get_context("spawn")) as pool:  # fresh processes for this row
        for steps in s["steps"]:
            runs = [pool.submit(timed_training, root, s["settings"], s["batch_size"], members, steps, bf16)
                    for _ in range(processes)]  # fmt: skip
            done = [run.result() for run in runs]
            times.append(max(t for t, _ in done))
            rss = max(rss, *(m for _, m in done))
    per_process = max(members, 1) * (s["steps"][1] - s["steps"][0]) / (times[1] - times[0])
    return {"members": members, "bf16": bf16, "processes": processes, "model_steps_per_s": processes * per_process,
            "peak_rss_mb": rss}  # fmt: skip


def run_training(preset: str, output_dir: Path, work_dir: Path, command: str) -> dict[str, Any]:
    start, s = started(), PRESETS[preset]
    root = work_dir / f"dart{DART_NOISE}_n{s['n_demos']}"
    n_episodes = collect_demos(FetchPushEnvConfig(), root, s["n_demos"], REPO_ID, 0, DART_NOISE)
    rows = [training_rate(root, s, 0)]
    rows += [training_rate(root, s, k) for k in s["members"]]
    rows += [training_rate(root, s, k, bf16=True) for k in (0, *s["bf16"])]
    rows += [training_rate(root, s, 0, processes=2), training_rate(root, s, s["both_cores"], processes=2),
             training_rate(root, s, s["both_cores"], bf16=True, processes=2)]  # fmt: skip
    settings = {**s, "settings": {k: list(v) if isinstance(v, tuple) else v for k, v in s["settings"].items()}}
    settings.update(members=list(s["members"]), bf16=list(s["bf16"]), steps=list(s["steps"]))
    result = {"preset": preset, "settings": settings, "episodes": n_episodes, "rows": rows,
              **provenance(command, start)}  # fmt: skip
    return save(result, output_dir)


def run(preset: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    del launcher  # one machine: its cores are what is measured
    if "members" in PRESETS[preset]:
        return run_training(preset, output_dir, work_dir, command)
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


def training_report(result: dict[str, Any], output_dir: Path) -> Path:
    rows, s = result["rows"], result["settings"]
    first = next(r for r in rows if r["members"] == 0 and r["processes"] == 1)
    alone, alone_rss = first["model_steps_per_s"], first["peak_rss_mb"]
    pool = next(r for r in rows if r["members"] == 0 and r["processes"] == 2)["model_steps_per_s"]
    lines = ["# Training throughput: seed-batched against one model at a time", "", *header(result),
             f"- the shipped LatentFB (C = 20) with {s['settings'] or 'no overrides'} on {result['episodes']} "
             f"FetchPush DART demos at batch {s['batch_size']}, one torch thread a process, each row in fresh "
             f"processes; a rate is K × (S₂ − S₁) / (t₂ − t₁) over runs of S = {s['steps']} steps (set-up and saving "
             "cancel out); memory: a process's peak RSS (`benchmarks/throughput.py`)", "",
             "| run | processes | members a process | GEMMs | model-steps / s | × one model alone | × the 2-worker "
             "pool | peak RSS a process (MB) | RSS above one model alone, per member (MB) |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        name = "one model alone" if r["members"] == 0 else "seed-batched"  # bf16 alone: `train_bf16` without batching
        if r["processes"] == 2:
            name = "2-worker pool of single models" if r["members"] == 0 else "seed-batched on both cores"
        vs_pool = f"{r['model_steps_per_s'] / pool:.2f}" if r["processes"] == 2 else "—"
        lines.append(f"| {name} | {r['processes']} | {r['members'] or 1} | {'bf16' if r['bf16'] else 'fp32'} | "
                     f"{r['model_steps_per_s']:.0f} | {r['model_steps_per_s'] / (alone * r['processes']):.2f} | "
                     f"{vs_pool} | {r['peak_rss_mb']:.0f} | {(r['peak_rss_mb'] - alone_rss) / (r['members'] or 1):.1f} "
                     "|")  # fmt: skip
    fp32 = next(r for r in rows if r["processes"] == 2 and r["members"] and not r["bf16"])
    bf16 = next(r for r in rows if r["processes"] == 2 and r["bf16"])
    lines += ["", f"On both cores, seed-batched float32 runs give {fp32['model_steps_per_s'] / pool:.2f}× the "
              f"model-steps per second of today's 2-worker pool, and bfloat16 GEMMs "
              f"{bf16['model_steps_per_s'] / pool:.2f}× (the goal: 2×). The bfloat16 rows change the "
              "numerics: they are a speed measurement, not a default.", ""]  # fmt: skip
    return write_lines(lines, output_dir / "RESULTS.md")


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    if "rows" in result:
        return training_report(result, output_dir)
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

"""Soak: every head at its shipped defaults, 10k steps, on FetchPush demos and on adversarial data.

    python benchmarks/soak.py [--steps 10000] [--episodes 200] [--out benchmarks/soak.md]

Adversarial data (`lerobot_latentfb.soak.adversarial`): constant dimensions, long runs of exactly repeated zero
actions, 1% outlier frames at 100× the std. Reports, per head and dataset, every non-finite parameter or loss
(a non-finite loss stops training with the policy's LatentFBError) and the largest |z|, σ and gain reached.
Writes soak.md and soak.json with the command, commit and machine.
"""

import argparse
import json
import multiprocessing as mp
import shlex
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import datasets
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.configuration_latentfb import HEADS, LatentFBConfig
from lerobot_latentfb.datasets.collect import collect_episodes, write_dataset
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
from lerobot_latentfb.provenance import commit, machine_info
from lerobot_latentfb.soak import adversarial, soak


def job(head: str, root: Path, steps: int, out: Path) -> dict:
    torch.set_num_threads(1)
    datasets.disable_progress_bars()
    dataset = LeRobotDataset("local/fetch_push", root=root)
    return soak(LatentFBConfig(head=head, device="cpu"), dataset, steps, 256, out)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "soak.md")
    parser.add_argument("--report_only", action="store_true", help="re-render soak.md from soak.json, run nothing")
    args = parser.parse_args()
    if args.report_only:
        data = json.loads(args.out.with_suffix(".json").read_text())
        render({**data, "report_command": shlex.join(["python", *sys.argv])}, args.out)
        return
    start = time.time()
    datasets.disable_progress_bars()
    with tempfile.TemporaryDirectory() as tmp:
        env_cfg = FetchPushEnvConfig()
        episodes = [e for e in collect_episodes(env_cfg, args.episodes, seed=0) if e.success]
        roots = {"fetchpush": Path(tmp) / "fetchpush", "adversarial": Path(tmp) / "adversarial"}
        write_dataset(episodes, env_cfg, "local/fetch_push", roots["fetchpush"], progress=False)
        write_dataset(adversarial(episodes), env_cfg, "local/fetch_push", roots["adversarial"], progress=False)
        with ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("spawn")) as pool:
            futures = {(h, d): pool.submit(job, h, root, args.steps, Path(tmp) / f"{h}_{d}")
                       for d, root in roots.items() for h in HEADS}  # fmt: skip
            results = {f"{h}/{d}": f.result() for (h, d), f in futures.items()}
    m = machine_info()
    header = {"command": shlex.join(["python", *sys.argv]), "commit": commit(), "machine": m,
              "wall_seconds": time.time() - start, "episodes": len(episodes), "steps": args.steps}  # fmt: skip
    args.out.with_suffix(".json").write_text(json.dumps({**header, "results": results}, indent=1))
    render(json.loads(args.out.with_suffix(".json").read_text()), args.out)


def render(data: dict, out: Path) -> None:
    """soak.md from soak.json (bc has no latent state, skills or gains: its magnitudes are "—")."""
    results, m = data["results"], data["machine"]
    total = sum(len(r["non_finite_parameters"]) + (r["loss_error"] is not None) for r in results.values())
    lines = [
        "# Soak: non-finite values and magnitudes over long training", "",
        f"- command: `{data['command']}`; commit {data['commit']}; wall time {data['wall_seconds'] / 60:.1f} min",
        *([f"- re-rendered from soak.json by `{data['report_command']}`"] if "report_command" in data else []),
        f"- machine: {m['host']}, {m['platform']}, {m['cpu_count']} CPUs; torch {m['torch']}, lerobot {m['lerobot']}",
        f"- {next(iter(results.values()))['steps']} steps per model, batch 256, shipped head defaults; data: "
        f"{data['episodes']} "
        "FetchPush expert demos, and the same demos made adversarial (constant dims, runs of exact zero actions, "
        "1% outliers at 100× std)",
        f"- **non-finite events in total: {total}**", "",
        "| head / data | non-finite parameters | loss error | max abs z | max σ | max gain |",
        "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for name, r in results.items():
        mags = ["—"] * 3 if name.startswith("bc/") else [f"{r[k]:.3g}" for k in ("max_abs_z", "max_sigma", "max_gain")]
        lines.append(
            f"| {name} | {len(r['non_finite_parameters'])} | {r['loss_error'] or '—'} | " + " | ".join(mags) + " |"
        )
    out.write_text("\n".join(lines) + "\n")
    print(out.read_text())


if __name__ == "__main__":
    main()

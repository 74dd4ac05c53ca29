"""select_action latency (batch 1, CPU) and training throughput (batch 256) per head, vs ACT and Diffusion.

    python benchmarks/latency.py [--out benchmarks/latency.md] [--calls 2000]

All policies get the same features: FetchPush's 28-d observation split as `observation.state` (25,) +
`observation.environment_state` (3, the desired goal; ACT and Diffusion require an env state or images)
and a 3-d action. ACT and Diffusion run with LeRobot's defaults, so their `select_action` pops from an
action queue and calls the model once per chunk: we report the per-call distribution over whole queue
cycles (what a control loop sees) and the model call (`predict_action_chunk`) separately.
"""

import argparse
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
from tqdm import tqdm

from lerobot_latentfb import LatentFBConfig
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy

INPUTS = {
    "observation.state": PolicyFeature(FeatureType.STATE, (25,)),
    "observation.environment_state": PolicyFeature(FeatureType.ENV, (3,)),
}
OUTPUTS = {"action": PolicyFeature(FeatureType.ACTION, (3,))}
HEADS = ["latentfb", "mdn_fb", "mdn", "bc"]


def observation(batch_size: int) -> dict[str, torch.Tensor]:
    return {k: torch.randn(batch_size, f.shape[0]) for k, f in INPUTS.items()}


def percentiles_ms(fn, calls: int, warmup: int) -> tuple[float, float]:
    for _ in range(warmup):
        fn()
    times = np.empty(calls)
    for i in range(calls):
        start = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - start
    return float(np.percentile(times, 50) * 1e3), float(np.percentile(times, 99) * 1e3)


def latentfb_policy(head: str) -> LatentFBPolicy:
    return LatentFBPolicy(LatentFBConfig(head=head, device="cpu", input_features=INPUTS, output_features=OUTPUTS))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("latency.md"))
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--train_steps", type=int, default=50)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1: a control loop's setting)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    obs = observation(1)
    rows: list[tuple[str, str, float, float]] = []

    def record(name: str, what: str, fn, calls: int = args.calls) -> None:
        with torch.no_grad():
            p50, p99 = percentiles_ms(fn, calls, warmup=min(100, calls))
        rows.append((name, what, p50, p99))

    for head in tqdm(HEADS, desc="latentfb heads"):
        policy = latentfb_policy(head).eval()
        record(f"latentfb head={head}", "select_action", lambda p=policy: p.select_action(obs))
    policy = latentfb_policy("latentfb").eval()
    model = policy.model
    state = model.backbone.observation_vector(obs)
    record("bare encoder MLP (latentfb)", "trunk + encoder forward", lambda: model.head.encoder(model.backbone(state)))

    act = ACTPolicy(ACTConfig(device="cpu", input_features=INPUTS, output_features=OUTPUTS)).eval()
    record("ACT (LeRobot defaults)", "select_action (queue cycle)", lambda: act.select_action(obs), 10 * 100)
    record("ACT (LeRobot defaults)", "predict_action_chunk", lambda: act.predict_action_chunk(obs), 100)
    diffusion = DiffusionPolicy(DiffusionConfig(device="cpu", input_features=INPUTS, output_features=OUTPUTS))
    diffusion.eval()
    n_diff = 3 * diffusion.config.n_action_steps
    record("Diffusion (LeRobot defaults)", "select_action (queue cycle)", lambda: diffusion.select_action(obs), n_diff)

    train_rows = []
    for head in tqdm(HEADS, desc="training steps"):
        policy = latentfb_policy(head).train()
        optimizer = torch.optim.Adam(policy.parameters(), lr=1e-4)
        batch = {**observation(256), "action": torch.randn(256, 3)}

        def step(p=policy, o=optimizer, b=batch) -> None:
            loss, _ = p.forward(b)
            o.zero_grad()
            loss.backward()
            o.step()

        for _ in range(5):
            step()
        start = time.perf_counter()
        for _ in range(args.train_steps):
            step()
        train_rows.append((head, args.train_steps / (time.perf_counter() - start)))

    by_name = {(n, w): p50 for n, w, p50, _ in rows}
    fb = by_name[("latentfb head=latentfb", "select_action")]
    bare = by_name[("bare encoder MLP (latentfb)", "trunk + encoder forward")]
    diff = by_name[("Diffusion (LeRobot defaults)", "select_action (queue cycle)")]
    diff_p99 = next(p99 for n, w, _, p99 in rows if n.startswith("Diffusion"))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    lines = [
        "# select_action latency and training throughput",
        "",
        f"- command: `python {' '.join(shlex.quote(a) for a in sys.argv)}`",
        f"- machine: {platform.node()}, {platform.processor() or platform.machine()}, "
        f"{torch.get_num_threads()} torch threads, torch {torch.__version__}, Python {platform.python_version()}",
        f"- commit: {commit}, date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
        "- batch 1, CPU, inputs: state (25,) + env state (3,), action (3,); latentfb defaults C=20, S=16, 256×256",
        "",
        "| policy | measured call | p50 (ms) | p99 (ms) |",
        "|---|---|---:|---:|",
        *[f"| {n} | {w} | {p50:.3f} | {p99:.3f} |" for n, w, p50, p99 in rows],
        "",
        "| head | training steps/s (batch 256: forward + backward + Adam step) |",
        "|---|---:|",
        *[f"| {h} | {sps:.1f} |" for h, sps in train_rows],
        "",
        "## Targets",
        f"- latentfb p50 ≤ 0.2 ms: {fb:.3f} ms → {'met' if fb <= 0.2 else 'NOT met'}",
        f"- latentfb p50 ≤ 2× bare encoder forward ({bare:.3f} ms): ratio {fb / bare:.2f} → "
        f"{'met' if fb <= 2 * bare else 'NOT met'}",
        f"- ≥ 10× faster than Diffusion: p50 ratio {diff / fb:.1f}× (queue pops included), p99 ratio "
        f"{diff_p99 / fb:.1f}× → {'met' if diff >= 10 * fb else 'NOT met on p50'}",
    ]
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

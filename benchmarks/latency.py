"""select_action latency (batch 1, CPU) and training throughput (batch 256) per head, vs ACT and Diffusion.

    python benchmarks/latency.py [--out benchmarks/latency.md] [--calls 2000]

All policies get the same features: FetchPush's 28-d observation split as `observation.state` (25,) +
`observation.environment_state` (3, the desired goal; ACT and Diffusion require an env state or images)
and a 3-d action. ACT and Diffusion run with LeRobot's defaults, so their `select_action` pops from an
action queue and calls the model once per chunk: we report the per-call distribution over whole queue
cycles (what a control loop sees) and the model call (`predict_action_chunk`) separately.
"""

import argparse
import os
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


def timings_ms(fn, calls: int, warmup: int) -> tuple[float, float, float]:
    """p50, p99 and mean of `calls` timed calls, in ms."""
    for _ in range(warmup):
        fn()
    times = np.empty(calls)
    for i in range(calls):
        start = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - start
    return float(np.percentile(times, 50) * 1e3), float(np.percentile(times, 99) * 1e3), float(times.mean() * 1e3)


@torch.no_grad()
def elbo_estimate_spread(policy: LatentFBPolicy, batch: dict, draws: int = 100) -> list[tuple[int, float, float]]:
    """(n_latent_samples, mean, std) of the batch −ELBO estimate over `draws` independent z-draws.

    The Monte-Carlo estimate is unbiased at any sample count; its spread is what more samples buy.
    """
    head, rows = policy.model.head, []
    shipped = head.n_samples
    for n in sorted({shipped, 10}):
        head.n_samples = n
        values = torch.tensor([policy.forward(batch)[0].item() for _ in range(draws)])
        rows.append((n, values.mean().item(), values.std().item()))
    head.n_samples = shipped
    return rows


def latentfb_policy(head: str) -> LatentFBPolicy:
    return LatentFBPolicy(LatentFBConfig(head=head, device="cpu", input_features=INPUTS, output_features=OUTPUTS))


# One 96² camera plus MetaWorld's 4-d agent_pos: the camera target of the images issue (p99 ≤ 10 ms), beside ACT.
CAMERA_INPUTS = {
    "observation.state": PolicyFeature(FeatureType.STATE, (4,)),
    "observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 96, 96)),
}
CAMERA_OUTPUTS = {"action": PolicyFeature(FeatureType.ACTION, (4,))}


def camera_latency(calls: int, record) -> list[str]:
    """Rows for latentfb with each vision backbone and ACT on the same camera; returns the row names."""
    obs = {"observation.state": torch.randn(1, 4), "observation.images.top": torch.rand(1, 3, 96, 96)}
    names = []
    for backbone in ("resnet18", "small_cnn"):
        config = LatentFBConfig(device="cpu", input_features=CAMERA_INPUTS, output_features=CAMERA_OUTPUTS,
                                vision_backbone=backbone)  # fmt: skip
        policy = LatentFBPolicy(config).eval()
        names.append(f"latentfb 96² camera + state, {backbone}")
        record(names[-1], "select_action", lambda p=policy: p.select_action(obs), calls, 20)
    act_config = ACTConfig(device="cpu", input_features=CAMERA_INPUTS, output_features=CAMERA_OUTPUTS,
                           pretrained_backbone_weights=None)  # fmt: skip  # its default downloads ImageNet weights
    act = ACTPolicy(act_config).eval()
    names.append("ACT 96² camera + state (resnet18, random init, LeRobot defaults otherwise)")
    record(names[-1], "select_action over queue cycles", lambda: act.select_action(obs), 200, 0)
    record(names[-1], "model call (predict_action_chunk)", lambda: act.predict_action_chunk(obs), 20, 2)
    return names


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("latency.md"))
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--train_steps", type=int, default=50)
    parser.add_argument("--diffusion_cycles", type=int, default=2, help="Diffusion queue cycles (1 model call each)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1: a control loop's setting)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    obs = observation(1)
    rows: list[tuple[str, str, float, float, float]] = []

    def record(name: str, what: str, fn, calls: int = args.calls, warmup: int = 100) -> None:
        with torch.no_grad():
            rows.append((name, what, *timings_ms(fn, calls, warmup)))

    for head in tqdm(HEADS, desc="latentfb heads"):
        policy = latentfb_policy(head).eval()
        record(f"latentfb head={head}", "select_action", lambda p=policy: p.select_action(obs))
    policy = latentfb_policy("latentfb").eval()
    model = policy.model
    state = model.backbone.observation_vector(obs)
    record("bare encoder MLP (latentfb)", "trunk + encoder forward", lambda: model.head.encoder(model.backbone(state)))

    # Queue-based policies: select_action over whole queue cycles (its mean is the per-step cost a control
    # loop pays on average) and the model call that refills the queue.
    act = ACTPolicy(ACTConfig(device="cpu", input_features=INPUTS, output_features=OUTPUTS)).eval()
    record("ACT (LeRobot defaults)", "select_action over queue cycles", lambda: act.select_action(obs), 300, 0)
    record("ACT (LeRobot defaults)", "model call (predict_action_chunk)", lambda: act.predict_action_chunk(obs), 20, 2)
    diffusion = DiffusionPolicy(DiffusionConfig(device="cpu", input_features=INPUTS, output_features=OUTPUTS))
    diffusion.eval()
    cycle = diffusion.config.n_action_steps
    record("Diffusion (LeRobot defaults)", "select_action over queue cycles", lambda: diffusion.select_action(obs),
           args.diffusion_cycles * cycle, 0)  # fmt: skip

    camera_rows = camera_latency(args.calls // 4, record)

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
        if head == "latentfb":
            mc_rows = elbo_estimate_spread(policy, batch)

    sps = dict(train_rows)
    sps_lfb, sps_fb = sps["latentfb"], sps["mdn_fb"]
    p50 = {(n, w): v for n, w, v, _, _ in rows}
    p99 = {(n, w): v for n, w, _, v, _ in rows}
    fb = p50[("latentfb head=latentfb", "select_action")]
    bare = p50[("bare encoder MLP (latentfb)", "trunk + encoder forward")]
    diff_mean = next(mean for n, w, _, _, mean in rows if n.startswith("Diffusion"))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    lines = [
        "# select_action latency and training throughput",
        "",
        f"- command: `python {' '.join(shlex.quote(a) for a in sys.argv)}`",
        f"- machine: {platform.node()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"{torch.get_num_threads()} torch thread(s), torch {torch.__version__}, Python {platform.python_version()}",
        f"- commit: {commit}, date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
        "- batch 1, CPU, inputs: state (25,) + env state (3,), action (3,); latentfb defaults C=20, S=16, 256×256; "
        "the camera rows: one 96² camera + a 4-d state, 4-d action (random init)",
        "",
        "| policy | measured call | p50 (ms) | p99 (ms) | mean (ms) |",
        "|---|---|---:|---:|---:|",
        *[f"| {n} | {w} | {a:.3f} | {b:.3f} | {c:.3f} |" for n, w, a, b, c in rows],
        "",
        "| head | training steps/s (batch 256: forward + backward + Adam step) |",
        "|---|---:|",
        *[f"| {h} | {sps:.1f} |" for h, sps in train_rows],
        "",
        f"Spread of the batch-256 −ELBO estimate over 100 z-draws (latentfb after {args.train_steps + 5} steps on "
        "random data; the shipped default is `n_latent_samples` = "
        f"{LatentFBConfig.n_latent_samples}):",
        "",
        "| n_latent_samples | mean −ELBO | std over draws |",
        "|---:|---:|---:|",
        *[f"| {n} | {m:.3f} | {sd:.4f} |" for n, m, sd in mc_rows],
        "",
        "## Targets",
        f"- latentfb training step ≤ 2× an mdn_fb step at the shipped defaults: {sps_fb / sps_lfb:.2f}× → "
        f"{'met' if sps_fb <= 2 * sps_lfb else 'NOT met'}",
        f"- latentfb p50 ≤ 0.2 ms: {fb:.3f} ms → {'met' if fb <= 0.2 else 'NOT met'}",
        f"- latentfb p50 ≤ 2× bare encoder forward ({bare:.3f} ms): ratio {fb / bare:.2f} → "
        f"{'met' if fb <= 2 * bare else 'NOT met'}",
        *[
            f"- camera select_action p99 ≤ 10 ms, {name}: {p99[(name, 'select_action')]:.2f} ms → "
            f"{'met' if p99[(name, 'select_action')] <= 10 else 'NOT met'}"
            for name in camera_rows[:2]
        ],
        f"- ≥ 10× faster than Diffusion (its mean per-step cost over queue cycles, {diff_mean:.1f} ms, vs latentfb "
        f"p50): {diff_mean / fb:.0f}× → {'met' if diff_mean >= 10 * fb else 'NOT met'}",
    ]
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

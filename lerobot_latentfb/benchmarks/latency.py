"""`latentfb-bench --benchmark=latency`: select_action latency (batch 1, CPU) and training throughput (batch 256)
per head, vs ACT and Diffusion; writes benchmarks/latency.json and benchmarks/latency.md.

All policies get the same features: FetchPush's 28-d observation split as `observation.state` (25,) +
`observation.environment_state` (3, the desired goal; ACT and Diffusion require an env state or images)
and a 3-d action. ACT and Diffusion run with LeRobot's defaults, so their `select_action` pops from an
action queue and calls the model once per chunk: we report the per-call distribution over whole queue
cycles (what a control loop sees) and the model call (`predict_action_chunk`) separately. The camera rows: one
96² camera + a 4-d state, latentfb with each vision backbone and ACT on the same camera.

The Diffusion row needs the `bench` extra (lerobot[diffusion]): `pip install -e ".[bench]"` (`make bench-latency`).
Timings are only meaningful on an idle machine.
"""

import importlib.util
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.configs import FeatureType, PolicyFeature
from tqdm import tqdm

from lerobot_latentfb.benchmarks.core import Benchmark, save, write_lines
from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.provenance import header, provenance, started

RESULTS = "latency.json"
INPUTS = {
    "observation.state": PolicyFeature(FeatureType.STATE, (25,)),
    "observation.environment_state": PolicyFeature(FeatureType.ENV, (3,)),
}
OUTPUTS = {"action": PolicyFeature(FeatureType.ACTION, (3,))}
HEADS = ["latentfb", "mdn_fb", "mdn", "bc"]
# One 96² camera plus MetaWorld's 4-d agent_pos: the camera target of the images issue (p99 ≤ 10 ms), beside ACT.
CAMERA_INPUTS = {
    "observation.state": PolicyFeature(FeatureType.STATE, (4,)),
    "observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 96, 96)),
}
CAMERA_OUTPUTS = {"action": PolicyFeature(FeatureType.ACTION, (4,))}


@dataclass(frozen=True)
class Preset:
    calls: int = 2000  # timed select_action calls per latentfb row (the camera rows: a quarter)
    train_steps: int = 50  # timed training steps per head (after 5 untimed)
    diffusion_cycles: int = 2  # Diffusion queue cycles (1 model call each)
    threads: int = 1  # torch threads (1: a control loop's setting)
    act_calls: int = 300  # ACT select_action calls over queue cycles, state inputs
    act_camera_calls: int = 200  # the same on the camera inputs
    model_calls: int = 20  # timed ACT predict_action_chunk calls (after 2 untimed)
    elbo_draws: int = 100  # z-draws of the batch −ELBO estimate, per n_latent_samples
    diffusion_inference_steps: int | None = None  # None: LeRobot's default (its training timesteps)


PRESETS = {
    "default": Preset(),  # the committed benchmarks/latency.md
    # every row and target in seconds (tests)
    "tiny": Preset(calls=8, train_steps=2, diffusion_cycles=1, act_calls=2, act_camera_calls=2, model_calls=1,
                   elbo_draws=2, diffusion_inference_steps=2),
}  # fmt: skip


def require_diffusers() -> None:
    """The Diffusion row needs LeRobot's diffusion extra; say how to install it."""
    if importlib.util.find_spec("diffusers") is None:
        raise LatentFBError("diffusers", "the `bench` extra (lerobot[diffusion]) for the Diffusion Policy row",
                            "it is not installed", 'pip install -e ".[bench]"')  # fmt: skip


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


def latentfb_policy(head: str, controller: str = "p") -> LatentFBPolicy:
    config = LatentFBConfig(head=head, controller=controller, device="cpu", input_features=INPUTS,
                            output_features=OUTPUTS)  # fmt: skip
    return LatentFBPolicy(config)


PI_ROW = "latentfb head=latentfb controller=pi"  # the latent PI controller: its integral's window rolls every call


def camera_latency(calls: int, record, act_calls: int, model_calls: int) -> list[str]:
    """Rows for latentfb with each vision backbone and ACT on the same camera; returns the row names."""
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy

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
    record(names[-1], "select_action over queue cycles", lambda: act.select_action(obs), act_calls, 0)
    record(names[-1], "model call (predict_action_chunk)", lambda: act.predict_action_chunk(obs), model_calls, 2)
    return names


def run(preset_name: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    """Time every row in this process (`work_dir` and `launcher` unused: nothing is trained or stored)."""
    preset, start = PRESETS[preset_name], started()
    require_diffusers()
    threads = torch.get_num_threads()
    torch.set_num_threads(preset.threads)
    try:
        measured = measure(preset)
    finally:
        torch.set_num_threads(threads)  # an in-process caller (the tests) keeps its own setting
    result = {"benchmark": "latency", "preset": preset_name, "preset_config": asdict(preset),
              **provenance(command, start), "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
              "n_latent_samples_default": LatentFBConfig.n_latent_samples, **measured}  # fmt: skip
    return save(result, output_dir, RESULTS)


def measure(preset: Preset) -> dict[str, Any]:
    """Every latency row, the training throughput per head and the spread of the −ELBO estimate."""
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    torch.manual_seed(0)
    obs = observation(1)
    rows: list[dict[str, Any]] = []

    def record(name: str, what: str, fn, calls: int = preset.calls, warmup: int = 100) -> None:
        with torch.no_grad():
            p50, p99, mean = timings_ms(fn, calls, warmup)
        rows.append({"policy": name, "call": what, "p50_ms": p50, "p99_ms": p99, "mean_ms": mean})

    for head in tqdm(HEADS, desc="latentfb heads"):
        policy = latentfb_policy(head).eval()
        record(f"latentfb head={head}", "select_action", lambda p=policy: p.select_action(obs))
    pi = latentfb_policy("latentfb", "pi").eval()
    record(PI_ROW, "select_action", lambda: pi.select_action(obs))
    policy = latentfb_policy("latentfb").eval()
    model = policy.model
    state = model.backbone.observation_vector(obs)
    record("bare encoder MLP (latentfb)", "trunk + encoder forward", lambda: model.head.encoder(model.backbone(state)))

    # Queue-based policies: select_action over whole queue cycles (its mean is the per-step cost a control
    # loop pays on average) and the model call that refills the queue.
    act = ACTPolicy(ACTConfig(device="cpu", input_features=INPUTS, output_features=OUTPUTS)).eval()
    record("ACT (LeRobot defaults)", "select_action over queue cycles", lambda: act.select_action(obs),
           preset.act_calls, 0)  # fmt: skip
    record("ACT (LeRobot defaults)", "model call (predict_action_chunk)", lambda: act.predict_action_chunk(obs),
           preset.model_calls, 2)  # fmt: skip
    diffusion_config = DiffusionConfig(device="cpu", input_features=INPUTS, output_features=OUTPUTS,
                                       num_inference_steps=preset.diffusion_inference_steps)  # fmt: skip
    diffusion = DiffusionPolicy(diffusion_config)
    diffusion.eval()
    cycle = diffusion.config.n_action_steps
    record("Diffusion (LeRobot defaults)", "select_action over queue cycles", lambda: diffusion.select_action(obs),
           preset.diffusion_cycles * cycle, 0)  # fmt: skip

    camera_rows = camera_latency(preset.calls // 4, record, preset.act_camera_calls, preset.model_calls)

    train_rows = {}
    for head in tqdm([*HEADS, PI_ROW], desc="training steps"):
        policy = (latentfb_policy("latentfb", "pi") if head == PI_ROW else latentfb_policy(head)).train()
        optimizer = torch.optim.Adam(policy.parameters(), lr=1e-4)
        batch = {**observation(256), "action": torch.randn(256, 3)}
        if head == PI_ROW:  # a training sample is the integral's window of W frames (LeRobot delta timestamps)
            window = policy.config.integral_window
            batch.update({k: v.unsqueeze(1).expand(-1, window, -1) for k, v in observation(256).items()})

        def step(p=policy, o=optimizer, b=batch) -> None:
            loss, _ = p.forward(b)
            o.zero_grad()
            loss.backward()
            o.step()

        for _ in range(5):
            step()
        start = time.perf_counter()
        for _ in range(preset.train_steps):
            step()
        train_rows[head] = preset.train_steps / (time.perf_counter() - start)
        if head == "latentfb":
            mc_rows = elbo_estimate_spread(policy, batch, preset.elbo_draws)
    return {"torch_threads": torch.get_num_threads(), "rows": rows, "camera_rows": camera_rows,
            "training_steps_per_s": train_rows, "elbo_spread": mc_rows}  # fmt: skip


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    """latency.md from latency.json: the tables and the targets, computed from the recorded timings."""
    rows, p = result["rows"], result["preset_config"]
    p50 = {(r["policy"], r["call"]): r["p50_ms"] for r in rows}
    p99 = {(r["policy"], r["call"]): r["p99_ms"] for r in rows}
    sps = result["training_steps_per_s"]
    sps_lfb, sps_fb = sps["latentfb"], sps["mdn_fb"]
    fb = p50[("latentfb head=latentfb", "select_action")]
    bare = p50[("bare encoder MLP (latentfb)", "trunk + encoder forward")]
    diff_mean = next(r["mean_ms"] for r in rows if r["policy"].startswith("Diffusion"))
    lines = [
        "# select_action latency and training throughput",
        "",
        *header(result, RESULTS),
        f"- {result['torch_threads']} torch thread(s); date: {result['date']}",
        "- batch 1, CPU, inputs: state (25,) + env state (3,), action (3,); latentfb defaults C=20, S=16, 256×256; "
        "the camera rows: one 96² camera + a 4-d state, 4-d action (random init)",
        "",
        "| policy | measured call | p50 (ms) | p99 (ms) | mean (ms) |",
        "|---|---|---:|---:|---:|",
        *[
            f"| {r['policy']} | {r['call']} | {r['p50_ms']:.3f} | {r['p99_ms']:.3f} | {r['mean_ms']:.3f} |"
            for r in rows
        ],
        "",
        "| head | training steps/s (batch 256: forward + backward + Adam step) |",
        "|---|---:|",
        *[f"| {h} | {v:.1f} |" for h, v in sps.items()],
        "",
        f"Spread of the batch-256 −ELBO estimate over {p['elbo_draws']} z-draws (latentfb after "
        f"{p['train_steps'] + 5} steps on random data; the shipped default is `n_latent_samples` = "
        f"{result['n_latent_samples_default']}):",
        "",
        "| n_latent_samples | mean −ELBO | std over draws |",
        "|---:|---:|---:|",
        *[f"| {n} | {m:.3f} | {sd:.4f} |" for n, m, sd in result["elbo_spread"]],
        "",
        "## Goals (each computed from the tables above)",
        f"- latentfb training step ≤ 2× an mdn_fb step at the shipped defaults: {sps_fb / sps_lfb:.2f}× → "
        f"{'met' if sps_fb <= 2 * sps_lfb else 'NOT met'}",
        f"- latentfb p50 ≤ 0.2 ms: {fb:.3f} ms → {'met' if fb <= 0.2 else 'NOT met'}",
        *pi_target(p99),
        f"- latentfb p50 ≤ 2× bare encoder forward ({bare:.3f} ms): ratio {fb / bare:.2f} → "
        f"{'met' if fb <= 2 * bare else 'NOT met'}",
        *[
            f"- camera select_action p99 ≤ 10 ms, {name}: {p99[(name, 'select_action')]:.2f} ms → "
            f"{'met' if p99[(name, 'select_action')] <= 10 else 'NOT met'}"
            for name in result["camera_rows"][:2]
        ],
        f"- ≥ 10× faster than Diffusion (its mean per-step cost over queue cycles, {diff_mean:.1f} ms, vs latentfb "
        f"p50): {diff_mean / fb:.0f}× → {'met' if diff_mean >= 10 * fb else 'NOT met'}",
    ]
    return write_lines(lines, output_dir / "latency.md")


def pi_target(p99: dict[tuple[str, str], float]) -> list[str]:
    """Issue 18: select_action p99 ≤ 0.5 ms with the PI controller (latency.json files from before it: no row)."""
    if (PI_ROW, "select_action") not in p99:
        return []
    v = p99[(PI_ROW, "select_action")]
    return [f"- latentfb controller=pi select_action p99 ≤ 0.5 ms: {v:.3f} ms → {'met' if v <= 0.5 else 'NOT met'}"]


BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="default",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: Path("benchmarks"),
    work_dir=Path("outputs/bench/latency"),
    results_file=lambda preset: RESULTS,
)

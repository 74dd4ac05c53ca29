"""`latentfb-bench --benchmark=peers`: latentfb against the policies LeRobot users already pick, ACT and Diffusion
(issue 20 §3), on FetchPush with the state split (`--env.state_split=true`: the robot's observation.state and the
block's and goal's observation.environment_state, which ACT and Diffusion need; latentfb reads both), so every policy
sees the same information.

collect clean and DART expert demos (split state) → train every policy on the same DART demos, each to its held-out
plateau (`training.train_in_memory`: latentfb at its shipped defaults, ACT and Diffusion built by LeRobot's own
factories at the preset's config) → evaluate every model and the scripted expert with the robustness tool on the
same episode seeds and noise draws, one sweep per perturbation kind → the robustness report across kinds at the
training-seed level (`reports.robustness_report`: a policy's seeds are one arm), select_action latency, training
cost and parameter counts, and the issue's targets (`write_report`). Training seeds go in chunks, each trained then
evaluated and reported, so a run cut short still has complete seeds to report.
"""

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.configs import NormalizationMode
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from lerobot_latentfb.benchmarks.core import EVAL_SEED, TUNING_SEED, Benchmark, save, write_lines
from lerobot_latentfb.benchmarks.fetchpush_arms import Settings
from lerobot_latentfb.benchmarks.jobs import (
    TrainJob,
    cached_sweep,
    collect_demos,
    reusable,
    robustness,
    run_jobs,
    train_all,
    training_log,
    variant,
)
from lerobot_latentfb.benchmarks.latency import timings_ms
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.evaluation.noise import PAPER_SCALES
from lerobot_latentfb.evaluation.paired import tuning_rule
from lerobot_latentfb.evaluation.robustness import EXPERT_NAME
from lerobot_latentfb.provenance import header, provenance, reuse_lines, started
from lerobot_latentfb.reports.intervals import difference, points, target_verdict
from lerobot_latentfb.reports.robustness_report import arm_comparisons, arm_lines, plot_kinds
from lerobot_latentfb.training import Plateau

REPO_ID = "local/fetch_push_split"
ENV = FetchPushEnvConfig(state_split=True, render_mode=None)
LATENTFB = "latentfb"
AUC_MARGIN = 0.08  # issue 20: latentfb AUC ≥ each peer's + 8 points on the gauss and bias kinds, seed-level CI > 0
SUCCESS_GAP = 0.03  # issue 20: latentfb success at σ=0 within 3 points of the best peer
SPEEDUP = 10.0  # issue 20: latentfb's select_action ≥ 10× cheaper than the cheapest peer's
TARGET_KINDS = ("gauss", "bias")
# CPU-sized peers. LeRobot's defaults do not train on this machine's CPU: ACT's (40 M parameters, chunk 100) and
# Diffusion's (a 3-level U-Net up to 2048 channels) take seconds a step at batch 64 on one core (`make bench-latency`
# measures their select_action; their training is a GPU job). These keep each architecture and shrink its width:
SMALL_ACT = {"dim_model": 128, "n_heads": 4, "dim_feedforward": 512, "n_encoder_layers": 2, "n_decoder_layers": 1,
             "n_vae_encoder_layers": 2, "chunk_size": 10}  # fmt: skip
# DDIM with 10 inference steps instead of DDPM's 100: what makes Diffusion's rollouts affordable on a CPU. Sizing, one
# torch thread at batch 64 on this machine: ACT as below 92 ms a training step (1.1 M parameters); Diffusion with
# down_dims (64, 128, 256) 556 ms (4.3 M), with (32, 64, 128) 189 ms (1.1 M), the one 2 cores can train 3 seeds of.
SMALL_DIFFUSION = {"down_dims": (32, 64, 128), "diffusion_step_embed_dim": 32, "noise_scheduler_type": "DDIM",
                   "num_inference_steps": 10}  # fmt: skip
# LeRobot 0.6.1's ACT and Diffusion normalisation maps have no ENV entry, so observation.environment_state (the block
# and the goal: moves of centimetres on offsets near 1.3 m) would enter raw; each peer normalises it as its STATE.
ACT_NORMALIZATION = {
    "normalization_mapping": {
        "VISUAL": NormalizationMode.MEAN_STD,
        "STATE": NormalizationMode.MEAN_STD,
        "ENV": NormalizationMode.MEAN_STD,
        "ACTION": NormalizationMode.MEAN_STD,
    }
}
DIFFUSION_NORMALIZATION = {
    "normalization_mapping": {
        "VISUAL": NormalizationMode.MEAN_STD,
        "STATE": NormalizationMode.MIN_MAX,
        "ENV": NormalizationMode.MIN_MAX,
        "ACTION": NormalizationMode.MIN_MAX,
    }
}
# ACT's learning rate: LeRobot's 1e-5 was still far from its plateau at a 6000-step cap (the first run of this
# benchmark: held-out action error 0.74 and falling), 1e-4 near it. The execution in the trained config is ensembled;
# every model is evaluated at the one PolicySpec.execution's tuning picks.
ACT_TASK = {"n_action_steps": 1, "temporal_ensemble_coeff": 0.01, "optimizer_lr": 1e-4}
# Execution candidates, the first LeRobot's default (a chunk run open loop; Diffusion's PushT T_a = 8), the other the
# closed loop latentfb runs: the ACT paper's temporal ensembling, Diffusion replanning every step.
ACT_EXECUTION = {
    "chunk": (("n_action_steps", 10), ("temporal_ensemble_coeff", None)),
    "ensembled": (("n_action_steps", 1), ("temporal_ensemble_coeff", 0.01)),
}
DIFFUSION_EXECUTION = {"T_a=8": (("n_action_steps", 8),), "T_a=1": (("n_action_steps", 1),)}
# LeRobot's PushT setting (the Diffusion Policy paper's T_p = 16, T_a = 8): 0.6.1's defaults (64 / 32) run 32 of
# FetchPush's 50 steps open loop, and most of each 64-step training window is padding
DIFFUSION_TASK = {"horizon": 16, "n_action_steps": 8, "drop_n_last_frames": 7}
PEER_FIXED = {"device": "cpu", "push_to_hub": False, "pretrained_backbone_weights": None}  # no download, no hub


@dataclass(frozen=True)
class PolicySpec:
    policy_type: str  # latentfb, act, diffusion (any LeRobot policy type)
    settings: dict[str, Any]  # config fields over the type's defaults (latentfb: over HEAD_DEFAULTS)
    batch_size: int  # latentfb's HEAD_DEFAULTS were tuned at 256; ACT and Diffusion at LeRobot's PushT example's 64
    # execution candidates {label: config overrides}, the first LeRobot's default; the tuning rule picks one on seed
    # 0's model and the tuning episodes, and every seed is evaluated with it (none: evaluated as trained)
    execution: dict[str, Settings] = field(default_factory=dict)
    max_steps: int | None = None  # this policy's step cap, over the preset's plateau's (None: the preset's)


@dataclass(frozen=True)
class Preset:
    policies: dict[str, PolicySpec]
    seeds: tuple[int, ...]  # training seeds of every policy
    n_demos: int  # expert episodes attempted per dataset (seeds 0 …); failures are dropped
    plateau: Plateau
    kinds: dict[str, tuple[float, ...]] = field(default_factory=lambda: {k: PAPER_SCALES for k in TARGET_KINDS})
    n_episodes: int = 100  # per severity, on EVAL_SEED …, the same for every model and the expert
    dart_noise: float = 0.3  # DART execution-noise std (the FetchPush study's coverage finding)
    val_fraction: float = 0.1  # the last episodes, held out for the plateau
    latency_calls: int = 2000  # select_action calls timed per policy (seed 0's model), after 100 warm-up calls
    seeds_per_chunk: int = 3  # training seeds trained, then evaluated and reported, together
    workers: int = 2


CPU_POLICIES = {
    # latentfb's step costs a tenth of a peer's, so 2 cores afford it the FetchPush study's 40000-step cap: with the
    # peers' 12000, 2 of 3 latentfb models stopped at the cap while their held-out loss still fell
    LATENTFB: PolicySpec("latentfb", {"n_skills": 20, "device": "cpu"}, 256, max_steps=40000),
    "act": PolicySpec("act", {**SMALL_ACT, **ACT_TASK, **ACT_NORMALIZATION, **PEER_FIXED}, 64, ACT_EXECUTION),
    "diffusion": PolicySpec(
        "diffusion",
        {**SMALL_DIFFUSION, **DIFFUSION_TASK, **DIFFUSION_NORMALIZATION, **PEER_FIXED},
        64,
        DIFFUSION_EXECUTION,
    ),  # fmt: skip
}
PRESETS = {
    # the small peers, 3 seeds, a 12000-step cap, 50 episodes a severity: about 1.5 h on 2 cores, most of it
    # Diffusion (26 min a model to the cap; the report's training seconds). A model at the cap is reported, and a
    # comparison with it gets no verdict
    "default": Preset(
        CPU_POLICIES,
        (0, 1, 2),
        300,
        Plateau(eval_every=500, patience=4, min_steps=2000, max_steps=12000),
        n_episodes=50,
    ),  # fmt: skip
    # the pipeline in seconds (tests): tiny models, 2 seeds (the seed-level intervals need 2), a cap every model hits
    "tiny": Preset(
        {
            LATENTFB: PolicySpec("latentfb", {"n_skills": 3, "device": "cpu"}, 16),
            "act": PolicySpec(
                "act",
                {
                    "dim_model": 16,
                    "n_heads": 2,
                    "dim_feedforward": 32,
                    "n_encoder_layers": 1,
                    "n_decoder_layers": 1,
                    "chunk_size": 4,
                    "n_action_steps": 4,
                    "use_vae": False,
                    **ACT_NORMALIZATION,
                    **PEER_FIXED,
                },
                16,
                {"chunk": (("n_action_steps", 4),), "ensembled": ACT_EXECUTION["ensembled"]},
            ),
            "diffusion": PolicySpec(
                "diffusion",
                {
                    "down_dims": (16, 32),
                    "horizon": 8,
                    "n_action_steps": 4,
                    "num_inference_steps": 2,
                    "diffusion_step_embed_dim": 16,
                    **DIFFUSION_NORMALIZATION,
                    **PEER_FIXED,
                },
                16,
                {"T_a=4": (("n_action_steps", 4),), "T_a=1": (("n_action_steps", 1),)},
            ),
        },
        (0, 1),
        6,
        Plateau(eval_every=2, patience=3, min_steps=2, max_steps=4),
        {k: (0.0, 0.3) for k in TARGET_KINDS},
        n_episodes=2,
        val_fraction=0.25,
        latency_calls=20,
        seeds_per_chunk=2,
        workers=1,
    ),  # fmt: skip
}


def model_name(policy: str, seed: int) -> str:
    return f"{policy}_s{seed}"


def policy_of(model: str) -> str:
    return model.rsplit("_s", 1)[0]


def train_jobs(preset: Preset, root: Path, dart: Path, split: dict[str, list[int]]) -> dict[str, TrainJob]:
    """Every model of the preset: each policy on the same DART demos and split, to its held-out plateau (its own
    step cap where it names one)."""
    return {model_name(name, seed): TrainJob(LATENTFB, spec.settings, REPO_ID, dart, root / "train" /
                                             model_name(name, seed), seed, spec.batch_size, episodes=split["train"],
                                             plateau=replace(preset.plateau, max_steps=spec.max_steps)
                                             if spec.max_steps else preset.plateau,
                                             val_episodes=split["held_out"], policy_type=spec.policy_type)
            for seed in preset.seeds for name, spec in preset.policies.items()}  # fmt: skip


def rule_text(chosen: dict[str, dict[str, Any]]) -> str:
    """How the stored picks were made: runs before the rule changed stored rows with `clear_win` (a gain beyond what
    the run detects); later ones `wins` (`paired.tuning_rule`: a peer at its best, latentfb on its interval)."""
    old = any("clear_win" in row for c in chosen.values() for row in c["rule"].values())
    if old:
        return ("The first candidate is LeRobot's default; another replaced it only if its gain exceeded the "
                "difference this one-seed run detects with 80% power (the rule when this run was made; today's "
                "`paired.tuning_rule` takes a peer's best candidate). Episode-level, so the seed spread it cannot "
                "see is larger still.")  # fmt: skip
    return ("Each peer takes its candidate with the best tuning AUC (`paired.tuning_rule`: a baseline at its best, no "
            "tie rule); latentfb's default, the first, stays unless another's gain has its interval above 0. "
            "Episode-level, so the seed spread it cannot see is larger still.")  # fmt: skip


def tune_execution(preset: Preset, root: Path, jobs: dict[str, TrainJob], clean: Path,
                   launcher: str) -> dict[str, dict[str, Any]]:  # fmt: skip
    """Per policy with execution candidates, the tuning rule (`paired.tuning_rule`) over them: training seed
    `preset.seeds[0]`'s model, every candidate on the tuning episodes (TUNING_SEED …, never evaluated) under the
    first kind's grid; a peer takes its candidate with the best tuning AUC (a baseline at its best), latentfb's
    default (the first candidate) stays unless another's gain has its interval above 0. Returns {policy: {"chosen":
    label, "settings": its overrides, "rule": the rule's rows}}."""
    scales = preset.kinds[TARGET_KINDS[0]]
    candidates = [(name, label) for name, spec in preset.policies.items() for label in spec.execution]
    outs = {(name, label): root / "tuning" / f"{name}.{label}.json" for name, label in candidates}
    sweep_jobs = [([execution_variant(root, jobs, model_name(name, preset.seeds[0]), preset, label)],
                   [f"{name}.{label}"], ENV, scales, TUNING_SEED, preset.n_episodes, clean, out)
                  for (name, label), out in outs.items()]  # fmt: skip
    run_jobs(robustness, sweep_jobs, preset.workers, launcher, "tuning the peers' execution")
    chosen = {}
    for name, spec in preset.policies.items():
        if not spec.execution:
            continue
        success = {label: np.asarray([json.loads(outs[(name, label)].read_text())["policies"][f"{name}.{label}"]
                                      ["episode_success"]]) for label in spec.execution}  # fmt: skip
        rule = tuning_rule(success, scales, next(iter(spec.execution)), baseline=name != LATENTFB)
        chosen[name] = {"chosen": rule["chosen"], "settings": spec.execution[rule["chosen"]], "rule": rule["rows"]}
    return chosen


def sweep_path(root: Path, kind: str, model: str, execution: dict[str, dict[str, Any]]) -> Path:
    """A model's evaluation under `kind`, named by its execution (a rerun that tunes another one evaluates anew)."""
    chosen = execution.get(policy_of(model))
    return root / "eval" / kind / (f"{model}.{chosen['chosen']}.json" if chosen else f"{model}.json")


def execution_variant(root: Path, jobs: dict[str, TrainJob], model: str, preset: Preset, label: str) -> Path:
    """`model`'s checkpoint with its policy's execution candidate `label` in config.json (`jobs.variant`)."""
    return variant(jobs[model].checkpoint, preset.policies[policy_of(model)].execution[label],
                   root / "variants" / f"{model}.{label}")  # fmt: skip


def evaluated(root: Path, jobs: dict[str, TrainJob], model: str, preset: Preset,
              execution: dict[str, dict[str, Any]]) -> Path:  # fmt: skip
    """The checkpoint a model is evaluated as: its own, with its policy's chosen execution in config.json."""
    chosen = execution.get(policy_of(model))
    return jobs[model].checkpoint if chosen is None else execution_variant(root, jobs, model, preset, chosen["chosen"])


def run(preset_name: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    preset, start = PRESETS[preset_name], started()
    root = work_dir / preset_name
    clean, dart = root / "data" / "clean", root / "data" / f"dart{preset.dart_noise}"
    collect_demos(ENV, clean, preset.n_demos, REPO_ID)  # the noise reference: the clean demos' std, as FetchPush's
    n_dart = collect_demos(ENV, dart, preset.n_demos, REPO_ID, 0, preset.dart_noise)
    n_val = max(1, round(preset.val_fraction * n_dart))
    split = {"train": list(range(n_dart - n_val)), "held_out": list(range(n_dart - n_val, n_dart))}
    jobs = train_jobs(preset, root, dart, split)
    reused = {"trained": [n for n, job in jobs.items() if reusable(job)], "evaluated": []}
    chunks = [preset.seeds[i : i + preset.seeds_per_chunk] for i in range(0, len(preset.seeds), preset.seeds_per_chunk)]
    done: list[int] = []
    execution: dict[str, dict[str, Any]] = {}
    for chunk in chunks:
        names = [model_name(p, s) for s in chunk for p in preset.policies]
        slowest_first = sorted(names, key=lambda n: list(preset.policies)[::-1].index(policy_of(n)))
        train_all([jobs[n] for n in slowest_first], preset.workers, launcher, f"training seeds {list(chunk)}")
        execution = execution or tune_execution(preset, root, jobs, clean, launcher)  # seed 0 is in the first chunk
        sweeps = {(kind, n): sweep_path(root, kind, n, execution) for kind in preset.kinds for n in names}
        ckpts = {n: evaluated(root, jobs, n, preset, execution) for n in names}  # once per model, for every kind
        reused["evaluated"] += [n for (_, n), out in sweeps.items() if cached_sweep(out, [ckpts[n]])]
        sweep_jobs = [([ckpts[n]], [n], ENV, preset.kinds[kind], EVAL_SEED, preset.n_episodes, clean, out, False, None,
                       0.0, None, kind) for (kind, n), out in sweeps.items()]  # fmt: skip
        run_jobs(robustness, sweep_jobs, preset.workers, launcher, f"evaluating seeds {list(chunk)}")
        done += list(chunk)
        result = assemble(preset_name, preset, root, clean, split, jobs, done, reused, command, start, execution)
        result = json.loads(json.dumps(result))  # as --report_only reads it back (tuples become lists)
        save(result, output_dir)
        write_report(result, output_dir)
    return result


def assemble(preset_name: str, preset: Preset, root: Path, clean: Path, split: dict[str, list[int]],
             jobs: dict[str, TrainJob], seeds: list[int], reused: dict[str, list[str]], command: str,
             start: dict[str, Any], execution: dict[str, dict[str, Any]]) -> dict[str, Any]:  # fmt: skip
    """The result of the seeds trained and evaluated so far: the sweeps merged into one multi-kind robustness
    result (the expert's row included), the execution tuning, training, latency (at the chosen execution) and
    parameter counts."""
    names = [model_name(p, s) for s in seeds for p in preset.policies]
    kinds: dict[str, dict[str, Any]] = {}
    for kind, scales in preset.kinds.items():
        expert = robustness([], [], ENV, scales, EVAL_SEED, preset.n_episodes, clean,
                            root / "eval" / kind / "expert.json", include_expert=True, noise_kind=kind)  # fmt: skip
        sweeps = [json.loads(sweep_path(root, kind, n, execution).read_text()) for n in names]
        kinds[kind] = {**expert, "policies": {**{n: s["policies"][n] for n, s in zip(names, sweeps, strict=True)},
                                              EXPERT_NAME: expert["policies"][EXPERT_NAME]}}  # fmt: skip
    robust = {"noise_kinds": list(preset.kinds), "episode_seeds": kinds[next(iter(kinds))]["episode_seeds"],
              "command": command, "kinds": kinds, "policy_arms": {model_name(p, s): p for s in seeds
                                                                   for p in preset.policies}}  # fmt: skip
    robust["arm_comparisons"] = arm_comparisons(robust)
    return {
        "benchmark": "peers", "preset": preset_name, "preset_config": asdict(preset), "seeds_done": seeds,
        "env": {"type": ENV.type, "state_split": True}, "split": split, "noise_reference": str(clean),
        "robustness": robust, "training": {n: training_log(jobs[n].out) for n in names},
        "execution": {"tuning_seed": TUNING_SEED, "kind": TARGET_KINDS[0], "chosen": execution},
        "policies": {p: cost(evaluated(root, jobs, model_name(p, seeds[0]), preset, execution), p,
                             preset.latency_calls) for p in preset.policies},
        "reused": reused, **provenance(command, start),
    }  # fmt: skip


def cost(ckpt: Path, policy: str, calls: int) -> dict[str, Any]:
    """A policy's parameter count and select_action latency (one thread, batch 1, a fixed observation; chunked
    policies pay their model call every n_action_steps calls, so the mean and the p99 say different things)."""
    torch.set_num_threads(1)
    loaded = load_policy(policy, ckpt, None, "cpu")
    obs = loaded.preprocessor({OBS_STATE: torch.zeros(1, 10), OBS_ENV_STATE: torch.zeros(1, 18)})
    loaded.policy.reset()
    with torch.no_grad():
        p50, p99, mean = timings_ms(lambda: loaded.policy.select_action(dict(obs)), calls, 100)
    return {"type": loaded.config.type, "parameters": sum(p.numel() for p in loaded.policy.parameters()),
            "select_action_ms": {"p50": p50, "p99": p99, "mean": mean}}  # fmt: skip


def capped_models(result: dict[str, Any], policies: tuple[str, ...]) -> list[str]:
    return [n for n, t in result["training"].items() if t["plateau_step"] is None and policy_of(n) in policies]


def target_lines(result: dict[str, Any]) -> list[str]:
    """The issue's three targets, computed from the arm comparisons, the σ=0 rows and the latencies."""
    robust, lines = result["robustness"], []
    peers = [p for p in result["policies"] if p != LATENTFB]
    for kind in TARGET_KINDS:
        comparisons = robust["arm_comparisons"].get(kind)
        if comparisons is None:
            continue
        for peer in peers:  # latentfb − peer = −(peer − latentfb), the comparison's reference being latentfb
            d = comparisons["comparisons"][peer]["auc"]
            flipped = {"difference": -d["difference"], "low": None if d["high"] is None else -d["high"],
                       "high": None if d["low"] is None else -d["low"]}  # fmt: skip
            met = flipped["difference"] >= AUC_MARGIN and flipped["low"] is not None and flipped["low"] > 0
            capped = capped_models(result, (LATENTFB, peer))
            lines.append(f"- {kind}: latentfb AUC − {peer}'s ≥ {100 * AUC_MARGIN:.0f} points, seed-level CI above 0: "
                         f"{difference(flipped)} → {target_verdict(met, capped)}")  # fmt: skip
    clean = {arm: a["rows"][0]["mean"] for arm, a in robust["arm_comparisons"][TARGET_KINDS[0]]["arms"].items()
             if arm != EXPERT_NAME}  # fmt: skip
    best = max(peers, key=lambda p: clean[p])
    met = clean[LATENTFB] >= clean[best] - SUCCESS_GAP
    capped = capped_models(result, (LATENTFB, best))
    lines.append(
        f"- success at σ=0 within {100 * SUCCESS_GAP:.0f} points of the best peer ({best}): latentfb "
        f"{points(clean[LATENTFB])} vs {points(clean[best])} → {target_verdict(met, capped)}"
    )
    mean = {p: c["select_action_ms"]["mean"] for p, c in result["policies"].items()}
    cheapest = min(peers, key=lambda p: mean[p])
    ratio = mean[cheapest] / mean[LATENTFB]
    lines.append(
        f"- select_action ≥ {SPEEDUP:.0f}× cheaper than the cheapest peer ({cheapest}, mean per call): "
        f"{ratio:.1f}× → {'met' if ratio >= SPEEDUP else 'NOT met'}"
    )
    return lines


def execution_lines(result: dict[str, Any]) -> list[str]:
    """The execution tuning: each peer's candidates on seed 0's model and the tuning episodes, and the pick."""
    tuning = result["execution"]
    lines = [f"## Execution, tuned (training seed 0's model, {tuning['kind']} AUC on episodes {tuning['tuning_seed']} "
             "…, never evaluated)", "",
             rule_text(tuning["chosen"]), "",
             "| policy | candidate | settings | tuning AUC | gain [95% CI] | detectable | chosen |",
             "|---" * 7 + "|"]  # fmt: skip
    for name, chosen in tuning["chosen"].items():
        for label, settings in result["preset_config"]["policies"][name]["execution"].items():
            row = chosen["rule"][label]
            gain = "—" if row["low"] is None else difference({"difference": row["gain"], "low": row["low"],
                                                               "high": row["high"]})  # fmt: skip
            shown = ", ".join(f"{k}={v}" for k, v in settings)
            lines.append(f"| {name} | {label} | {shown} | {points(row['auc'])} | {gain} | "
                         f"{points(row['detectable'])} | {'yes' if label == chosen['chosen'] else ''} |")  # fmt: skip
    return lines


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    output_dir.mkdir(parents=True, exist_ok=True)
    p = result["preset_config"]
    plateau = p["plateau"]
    lines = [
        "# latentfb against ACT and Diffusion on FetchPush", "", *header(result), *reuse_lines(result),
        "",
        f"FetchPush with `--env.state_split=true` (observation.state: the robot's 10 dims; "
        f"observation.environment_state: the block's and goal's 18), DART demos (σ = {p['dart_noise']}, "
        f"{len(result['split']['train'])} train / {len(result['split']['held_out'])} held-out episodes), training "
        f"seeds {result['seeds_done']} of {tuple(p['seeds'])}; every model to its held-out plateau (evaluation every "
        f"{plateau['eval_every']} steps, patience {plateau['patience']}, from {plateau['min_steps']}, the table's "
        f"cap). Evaluation: {p['n_episodes']} episodes per severity on seeds {EVAL_SEED} …, the "
        "same noise draws for every model and the scripted expert; the noise std is σ × the clean demos' std.", "",
        "## Policies", "",
        "| policy | type | settings over its defaults | batch | parameters | steps (per seed) | at the cap (of) | "
        "training s (mean) | select_action ms: mean / p50 / p99 |", "|---" * 9 + "|",
    ]  # fmt: skip
    for name, c in result["policies"].items():
        runs = {n: t for n, t in result["training"].items() if policy_of(n) == name}
        spec = p["policies"][name]
        shown = {k: v for k, v in spec["settings"].items() if k not in ("device", "push_to_hub")}
        wall = sum(t["wall_seconds"] for t in runs.values()) / len(runs)
        ms = c["select_action_ms"]
        lines.append(f"| {name} | {c['type']} | `{shown}` | {spec['batch_size']} | {c['parameters']:,} | "
                     f"{', '.join(str(t['steps']) for t in runs.values())} | "
                     f"{sum(t['plateau_step'] is None for t in runs.values())}/{len(runs)} "
                     f"({spec['max_steps'] or plateau['max_steps']}) | {wall:.0f} | "
                     f"{ms['mean']:.2f} / {ms['p50']:.2f} / {ms['p99']:.2f} |")  # fmt: skip
    lines += ["", *execution_lines(result), "", "## Goals (each computed from the tables)", "", *target_lines(result),
              "", *arm_lines(result["robustness"]), "",
              "## Choices", "",
              "- Peers at CPU size (`SMALL_ACT`, `SMALL_DIFFUSION`): LeRobot's default ACT and Diffusion do not train "
              "on 2 cores; each keeps its architecture (ACT's CVAE transformer with action chunks, Diffusion's 1-D "
              "U-Net on a 2-frame history) and shrinks its width. Diffusion denoises with DDIM in 10 steps.",
              "- What a LeRobot user sets for this task, each in the table's settings: observation.environment_state "
              "normalised as each peer's STATE (LeRobot 0.6.1's ACT and Diffusion maps have no ENV entry, so the "
              "block and goal would enter raw; latentfb normalises it); Diffusion at LeRobot's PushT horizon 16 "
              "(0.6.1's default 64 is longer than an episode); ACT at lr 1e-4 (LeRobot's 1e-5 was far from its "
              "plateau at the first run's cap). These were diagnosed, not tuned: the benchmark's first run (commit "
              "543b658) had both peers near 9% success at σ=0.",
              "- Execution tuned per peer by the tuning rule above (2 candidates each: LeRobot's default and a closed "
              "loop). latentfb's execution is its shipped one, tuned in the FetchPush study.",
              "- Held-out action error of a chunked policy: the first action of `predict_action_chunk` against the "
              "frame's own action (`training.lerobot_held_out_metrics`), in each policy's own normalised units "
              "(Diffusion's MIN_MAX, the others' MEAN_STD), so it ranks a policy's checkpoints, not the policies.",
              "- The arm tables below are the robustness tool's: their verdicts do not know about the step cap. The "
              "goals above do, and a comparison with a capped model gets none.",
              "- Not run: MT10, because LeRobot 0.6.1's ACT and Diffusion configs take no task string. LeRobot's "
              "default ACT and Diffusion sizes need a GPU machine, and none was lent to the session that ran this.",
              ""]  # fmt: skip
    plot_kinds(result["robustness"], output_dir / "robustness_kinds.png")
    return write_lines(lines, output_dir / "RESULTS.md")


BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="default",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: Path("benchmarks/peers") if preset == "default" else Path("outputs/peers") / preset,
    work_dir=Path("outputs/bench/peers"),
)

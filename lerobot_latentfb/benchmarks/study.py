"""The FetchPush study: why LatentFB trails its baselines, with experiments that tell differences from noise.

One command (`latentfb-bench --preset=study`) runs, resumably (finished models and evaluations are kept):
  1. data: clean scripted-expert demos and DART demos (noisy execution, clean labels), each with the last
     `val_fraction` of its episodes held out for the plateau criterion;
  2. tuning: every head gets the SAME number of configurations (`tuning[head]`), one training seed, trained on
     DART demos to its held-out plateau, evaluated on the TUNING episode seeds; a baseline head takes its best
     configuration, LatentFB's default stays unless a candidate's gain has its interval above 0
     (`paired.tuning_rule`), and the execution options likewise, Algorithm 1's execution being the default;
  3. the main arms, each with `seeds` training seeds, to the plateau, evaluated on the EVAL episode seeds
     (never used for a decision), the same seeds for every arm and σ, with the scripted expert as a row;
  4. `study.json` with every per-episode outcome; STUDY.md and PNGs come from `study_report`.
Noise has one definition for every arm: σ × the clean dataset's per-dimension std.
"""

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_latentfb.benchmarks.core import HELD_OUT_SEED, TUNING_SEED, save
from lerobot_latentfb.benchmarks.fetchpush_arms import (
    HEAD_BASE,
    Arm,
    Model,
    Protocol,
    Settings,
    canonical,
    collect_both,
    evaluate_all,
    open_cache,
    train_models,
)  # fmt: skip
from lerobot_latentfb.benchmarks.jobs import training_summary
from lerobot_latentfb.evaluation.paired import tuning_rule
from lerobot_latentfb.provenance import provenance, started
from lerobot_latentfb.training import Plateau

STUDY_EVAL_SEED = HELD_OUT_SEED  # evaluation episodes: reported, never used for a decision (tuning: TUNING_SEED)


@dataclass
class StudyPreset:
    n_demos: int  # expert episodes attempted per dataset (seeds 0 … n_demos − 1); failures are dropped
    dart_noise: float  # DART execution-noise std (env action units)
    val_fraction: float  # last episodes of each dataset held out for the plateau criterion
    batch_size: int
    plateau: Plateau
    noise_scales: tuple[float, ...]
    tuning: dict[str, tuple[dict[str, Any], ...]]  # per head, the same number of configurations
    tune_episodes: int  # per σ, on TUNING_SEED …
    eval_episodes: int  # per σ, on STUDY_EVAL_SEED …
    seeds: tuple[int, ...]  # training seeds of every main arm
    fractions: tuple[float, ...] = ()  # extra data fractions (DART) for latentfb and mdn
    persistence: float = 1.0  # the hysteresis margin tested in (d), nats
    clean_seeds: int | None = None  # the clean-demo arms use only this many of `seeds` (None: all)
    workers: int = 2

    @property
    def protocol(self) -> Protocol:
        return Protocol(self.n_demos, self.dart_noise, self.val_fraction, self.batch_size, self.plateau)


PAPER_ELBO = {"recon_weight": 1.0, "kl_z_weight": 1.0}


LR3 = {"optimizer_lr": 3e-4}
TUNING = {  # three configurations per head: the same tuning budget for every head
    "bc": ({}, LR3, {"hidden_dims": (512, 512)}),
    "mdn": ({}, LR3, {"n_skills": 10}),
    "mdn_fb": ({}, LR3, {"n_skills": 10}),
    "latentfb": ({}, LR3, PAPER_ELBO),
}
PRESETS = {
    # Time budget of the committed run (2 cores, one session): the clean-demo arms use 2 training seeds, and
    # fractions=(0.25,), which adds the 25%-data arms (6 more models), is left out.
    "study": StudyPreset(1000, 0.3, 0.1, 256, Plateau(), (0.0, 0.1, 0.2, 0.3), TUNING, 50, 100, (0, 1, 2),
                         clean_seeds=2),
    # The pipeline in a minute (tests); one worker: its jobs run in this process, without a pool's start-ups.
    "study_tiny": StudyPreset(8, 0.3, 0.25, 32, Plateau(eval_every=10, patience=1, min_steps=10, max_steps=30),
                              (0.0, 0.3), {h: ({}, LR3) for h in TUNING}, 2, 2, (0, 1), workers=1),
}  # fmt: skip


def outcomes(results: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """One arm's per-episode outcomes (T, S, E) and per-episode skill switches, ordered by training seed."""
    per_seed = [results[s] for s in sorted(results)]
    policies = [next(iter(r["policies"].values())) for r in per_seed]
    return {
        "training_seeds": sorted(results),
        "episode_success": [p["episode_success"] for p in policies],
        "skill_switches": [p.get("episode_skill_switches") for p in policies],
        "episode_seeds": per_seed[0]["episode_seeds"],
        "noise": {"reference_stats": per_seed[0]["noise_reference"], "noise_keys": policies[0]["noise_keys"]},
    }  # fmt: skip


def tuning_choice(
    tuned: dict[str, dict[str, Any]], candidates: dict[str, list[Arm]], scales, defaults: dict[str, str] | None = None
) -> dict[str, Any]:
    """Per head, the tuning rule (`paired.tuning_rule`): a baseline head takes its candidate with the best tuning AUC;
    LatentFB's default configuration (the first listed, or `defaults[head]`) stays unless a candidate's gain has its
    interval above 0."""
    chosen = {}
    for head, arms in candidates.items():
        default = (defaults or {}).get(head, arms[0].label)
        rule = tuning_rule({a.label: np.asarray(tuned[a.label]["episode_success"]) for a in arms}, scales, default,
                           baseline=head != "latentfb")  # fmt: skip
        best = next(a for a in arms if a.label == rule["chosen"])
        chosen[head] = {
            "settings": [list(kv) for kv in best.model.settings],
            "execution": [list(kv) for kv in best.execution],
            "label": best.label,
            "default": default,
            "scores": {label: row["auc"] for label, row in rule["rows"].items()},
            "rule": rule["rows"],
        }
    return chosen  # fmt: skip


def execution_variants(preset: StudyPreset) -> dict[str, tuple[Settings, ...]]:
    """Per mixture head, the same number of execution variants besides Algorithm 1's deterministic one:
    sampling (z ~ q(z|o) for latentfb, whose z is stochastic — Algorithm 1 as printed samples it; u ~ N(mean_c,
    σ_u) for the deterministic-z heads, LIBERO's GMM default) and skill persistence (hysteresis)."""
    persist = (("skill_persistence", preset.persistence),)
    sample_u = (("sample_action", True),)
    return {
        "latentfb": ((("sample_latent", True),), persist),
        "mdn_fb": (sample_u, persist),
        "mdn": (sample_u, persist),
    }


def main_arms(
    preset: StudyPreset, chosen: dict[str, Settings], execution: dict[str, Settings] | None = None
) -> dict[str, list[tuple[Arm, Arm | None]]]:
    """Per hypothesis, the (arm, reference arm) pairs it compares; None = the scripted expert. `execution`: each
    head's execution chosen on the tuning seeds, used where the heads are compared with each other."""
    execution = execution or {}
    arm = {(h, d): Arm(Model(h, d, chosen[h])) for h in chosen for d in ("clean", "dart")}
    tuned = {h: Arm(arm[(h, "dart")].model, execution.get(h, ())) for h in chosen}
    lfb = arm[("latentfb", "dart")]
    weights = [canonical("latentfb", {**dict(chosen["latentfb"]), **w}) for w in (PAPER_ELBO, HEAD_BASE["latentfb"])]
    # One training seed only (the tuning model): its tuning result was far apart, and 3 seeds of it would not
    # fit the 2-core time budget next to the main arms. The report says so (n seeds = 1 in its table).
    elbo = [Arm(Model("latentfb", "dart", s), first_seed_only=True) for s in dict.fromkeys(weights)
            if s != chosen["latentfb"]]  # fmt: skip
    heads = [h for h in ("mdn", "mdn_fb", "bc") if h in chosen]
    pairs = {
        "coverage": [(arm[(h, "dart")], arm[(h, "clean")]) for h in chosen],
        "heads_dart": [(tuned["latentfb"], tuned[h]) for h in heads] + [(tuned["latentfb"], None)],
        "heads_clean": [(arm[("latentfb", "clean")], arm[(h, "clean")]) for h in heads],
        "elbo": [(a, lfb) for a in elbo],
        "execution": [(Arm(arm[(h, "dart")].model, ex), arm[(h, "dart")])
                      for h, variants in execution_variants(preset).items() for ex in variants],
        "fractions": [(Arm(Model("latentfb", "dart", chosen["latentfb"], f)),
                       Arm(Model("mdn", "dart", chosen["mdn"], f))) for f in preset.fractions],
    }  # fmt: skip
    return pairs


def run_study(
    preset_name: str,
    output_dir: Path,
    work_dir: Path,
    command: str,
    preset: StudyPreset | None = None,
    launcher: str = "local",
):
    """Everything but the report; writes and returns study.json."""
    preset = preset or PRESETS[preset_name]
    start = started()
    work = open_cache(work_dir, preset.protocol)
    data = collect_both(work, preset.protocol)
    p, w, scales = preset.protocol, preset.workers, preset.noise_scales
    reference = data["clean"][0]  # one noise definition for every arm: the clean demos' std
    candidates = {h: [Arm(Model(h, "dart", canonical(h, s))) for s in configs] for h, configs in preset.tuning.items()}
    tune_arms = [a for arms in candidates.values() for a in arms]
    train_models([a.model for a in tune_arms], p, data, work, w, "tuning: training", launcher)
    tuned_raw = evaluate_all(tune_arms, scales, work, TUNING_SEED, preset.tune_episodes, reference, False, (0,), w,
                             "tuning: robustness", launcher)  # fmt: skip
    tuned = {label: outcomes(r) for label, r in tuned_raw.items()}
    chosen = tuning_choice(tuned, candidates, preset.noise_scales)
    settings = {h: tuple(tuple(kv) for kv in c["settings"]) for h, c in chosen.items()}
    # Execution options are tuned too, on the same tuning seeds, with the same budget per mixture head.
    base = {h: Arm(Model(h, "dart", settings[h])) for h in settings}
    exec_candidates = {h: [base[h], *[Arm(base[h].model, ex) for ex in variants]]
                       for h, variants in execution_variants(preset).items()}  # fmt: skip
    exec_raw = evaluate_all([a for arms in exec_candidates.values() for a in arms[1:]], scales, work, TUNING_SEED,
                            preset.tune_episodes, reference, False, (0,), w, "tuning: execution", launcher)  # fmt: skip
    tuned.update({label: outcomes(r) for label, r in exec_raw.items()})
    # Algorithm 1 as printed samples z ~ q(z|o) (the paper: "or choose ... the mean"): latentfb's default execution.
    # The other heads' default is their base execution (argmax skill, mean action, no persistence).
    algorithm_1 = {"latentfb": Arm(base["latentfb"].model, (("sample_latent", True),)).label} if "latentfb" in base \
        else {}  # fmt: skip
    chosen_execution = tuning_choice(tuned, exec_candidates, preset.noise_scales, algorithm_1)
    execution = {h: tuple(tuple(kv) for kv in c["execution"]) for h, c in chosen_execution.items()}
    hypotheses = main_arms(preset, settings, execution)
    arms = list({a.label: a for pairs in hypotheses.values() for pair in pairs for a in pair if a}.values())
    # Seed by seed, training then evaluation: a study cut short still has complete seeds to report.
    models, main_raw = [], {}
    n_clean = len(preset.seeds) if preset.clean_seeds is None else preset.clean_seeds
    for i, seed in enumerate(preset.seeds):
        seed_arms = [a for a in arms if (i == 0 or not a.first_seed_only) and (i < n_clean or a.model.data != "clean")]
        batch = [a.model.with_seed(seed) for a in {a.model.label: a for a in seed_arms}.values()]
        train_models(batch, p, data, work, w, f"main: training seed {seed}", launcher)
        models += batch
        evaluated = evaluate_all(seed_arms, scales, work, STUDY_EVAL_SEED, preset.eval_episodes, reference,
                                 seed == preset.seeds[0], (seed,), w, f"main: robustness seed {seed}",
                                 launcher)  # fmt: skip
        for label, per_seed in evaluated.items():
            main_raw.setdefault(label, {}).update(per_seed)
    result = {
        "preset": preset_name, "preset_config": asdict(preset), **provenance(command, start),
        "noise_scales": list(preset.noise_scales), "n_train_episodes": {k: v[1] for k, v in data.items()},
        "tuning_seed": TUNING_SEED, "eval_seed": STUDY_EVAL_SEED, "tuning": tuned, "chosen": chosen,
        "chosen_execution": chosen_execution,
        "hypotheses": {h: [[a.label, r.label if r else "expert"] for a, r in pairs] for h, pairs in hypotheses.items()},
        "arms": {label: outcomes(r) for label, r in main_raw.items()},
        "training": {m.name: training_summary(work / "train" / m.name) for m in
                     [*[a.model for a in tune_arms], *models]},
    }  # fmt: skip
    return save(result, output_dir, "study.json")

"""LatentFB at its shipped defaults against named options of it, on FetchPush, at the training-seed level:
`latentfb-bench --benchmark=fetchpush --preset=<one of PRESETS>`.

- `pi`: the paper's P law (eq. 2) against the latent PI controller of the authors' follow-up
  (`--policy.controller=pi`, issue 18), under iid Gaussian sensor noise and under a constant sensor bias per episode
  (the slowly varying disturbance an integral is meant to cancel), on the evaluation episodes;
- `ema`: issue 17 §2's reliability candidate, the weights' moving average (`--policy.ema_decay`), on the TUNING
  training seeds (10 …, never a headline model's) and the tuning episodes: a candidate is decided here, so nothing
  here may be an evaluation seed.

collect clean and DART expert demos → train every arm (the shipped LatentFB first, the reference) with the same data,
protocol and training seeds, each to its held-out plateau → evaluate every arm and the scripted expert on the same
episode seeds and noise draws, for each noise kind → results.json; `reports/options_report.py` writes the seed-level
comparison (each arm − the first) and the figure. Training seeds go in chunks, each trained then evaluated, and
results.json and the report are rewritten after each, so a run cut short leaves the report of its complete seeds
(marked partial: it decides nothing).
"""

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from lerobot_latentfb.benchmarks.core import EVAL_SEED, SELECTION_SEED, TUNING_SEED, save
from lerobot_latentfb.benchmarks.fetchpush_arms import (
    REPO_ID,
    Arm,
    Model,
    Protocol,
    collect_both,
    eval_cache,
    evaluate_all,
    held_out_episodes,
    open_cache,
    shipped,
    sweep_runs,
    train_models,
)  # fmt: skip
from lerobot_latentfb.benchmarks.jobs import closed_loop_selection, collapse_diagnostic, run_jobs, training_summary
from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
from lerobot_latentfb.provenance import provenance, started
from lerobot_latentfb.reports.options_report import BUDGET, SELECTED, write_options_report
from lerobot_latentfb.training import Plateau

DIAGNOSED_TRAIN_EPISODES = 100  # training episodes the diagnostic reads the switch signals on (5000 frames)
PI_KEYS = ("integral_window", "integral_limit", "integral_switch")  # the PI arm's controller settings (defaults)
PI_ARMS = {"LatentFB-P": {}, "LatentFB-PI": {"controller": "pi"}}  # the PI arm: everything else as the P arm


@dataclass
class OptionsPreset:
    n_demos: int  # expert episodes attempted per dataset (seeds 0 … n_demos − 1); failures are dropped
    plateau: Plateau
    seeds: tuple[int, ...]  # training seeds of both arms
    scales: dict[str, tuple[float, ...]]  # per noise kind, its σ grid (× the clean demos' per-dimension std)
    n_episodes: int  # per σ, on `episode_seed` …, the same for every arm and the expert
    arms: dict[str, dict[str, Any]] = field(default_factory=lambda: dict(PI_ARMS))  # name → options; first: reference
    episode_seed: int = EVAL_SEED  # the episodes' first seed (TUNING_SEED where the run decides an option)
    # > 0: every model also saves its weights every this many steps, and each arm gets a closed-loop-selected twin
    # (name + SELECTED): the snapshot with the best Gaussian AUC on `selection_episodes` per σ of SELECTION_SEED …
    snapshot_every: int = 0
    selection_episodes: int = 10
    # each n: a further twin per arm (name + SELECTED + BUDGET + n), chosen the same way on n episodes per σ of the same
    # selection seeds, so a report compares selection budgets on the same models
    more_selection_episodes: tuple[int, ...] = ()
    n_skills: int = 20  # C (the quick benchmark's LatentFB(20))
    dart_noise: float = 0.3  # DART execution-noise std (the study's coverage finding)
    val_fraction: float = 0.1  # last episodes held out for the plateau criterion
    batch_size: int = 256
    seeds_per_chunk: int = 2  # training seeds trained, then evaluated, together
    workers: int = 2
    # the collapse diagnostic (`evaluation.collapse`: no rollouts) of every model and of each snapshot it saved
    diagnose: bool = False
    # decide each arm against the reference by `paired.collapse_fix_rule` (a collapse fix), not `tuning_decision`
    fix_rule: bool = False
    # decide each arm by issue 44's margin for a change of numerics (`options_report.numerics_decision`) instead
    numerics_rule: bool = False
    # per head, a baseline takes its arm with the best mean tuning AUC (`paired.best_point_rule`); LatentFB's arms
    # are departures, decided against the shipped LatentFB by the seed-level interval (`tuning_decision`)
    best_rule: bool = False

    @property
    def protocol(self) -> Protocol:
        return Protocol(self.n_demos, self.dart_noise, self.val_fraction, self.batch_size, self.plateau)


GRIDS = {"gauss": (0.0, 0.1, 0.2, 0.3), "bias": (0.0, 0.1, 0.2, 0.3)}  # bias 0.2: the target level
# 500 demos, not the quick protocol's 1000: PI's training steps cost about twice P's (each sample encodes its
# W = 10-frame window). The first run's 20000-step cap (PI_PLATEAU_CAP20K) stopped 3 of its 4 models while they still
# improved, so no comparison had a verdict; the design's 8 seeds train to an 80000-step cap, as ema_cap80k raised
# the quick protocol's (every model there then met its plateau).
PI_PLATEAU = Plateau(eval_every=500, patience=4, min_steps=3000, max_steps=80000)
PI_PLATEAU_CAP20K = replace(PI_PLATEAU, max_steps=20000)  # pi_two_seeds' run
TINY_PLATEAU = Plateau(eval_every=5, patience=1, min_steps=5, max_steps=10)  # the pipeline in seconds (tests)
EMA_ARMS = {"LatentFB": {}, "LatentFB-EMA": {"ema_decay": 0.999}}
# Issue 17's "lr warm-up and cosine decay": 1000 warm-up steps, then η decays to η/100 by step 20000, below the
# shortest plateau stop of the ema_cap80k run (23000 steps), so every model ends its decay before it may stop.
SCHEDULE_ARMS = {"LatentFB": {}, "LatentFB-cosine": {"lr_warmup_steps": 1000, "lr_decay_steps": 20000}}
# Issue 17's candidates that act in the first steps, where the closed-loop collapse starts (within 10000 steps in the
# ema and schedule runs), and C = 10 (C was never tuned for LatentFB; the quick table had C = 10 level with MDN).
# Their values are set before any run, from ema_cap80k's seed-10 LatentFB log (a tuning seed): the warm-up spans the
# first half of those 10000 steps; λ = 1 nat per dimension is above that model's batch-mean KL(z) per dimension in its
# first 2000 steps (13.6–15.6 nats over S = 16) and below its last (35.7), so free bits act early and stop later.
EARLY_ARMS = {
    "LatentFB": {},
    "LatentFB-KLwarmup": {"kl_warmup_steps": 5000},
    "LatentFB-freebits": {"kl_free_bits": 1.0},
    "LatentFB-kmeans": {"goal_init": "kmeans"},
    "LatentFB-C10": {"n_skills": 10},
}
# The follow-up of `early`, set from its first chunk (tuning seeds 10 and 11, tuning episodes: a tuning decision). There
# the shipped seed 11 collapsed (closed-loop selection AUC 85 at step 2000, about 20 from step 8000 on) and both KL arms
# collapsed on both seeds, while C = 10 and k-means goals stayed at 80–95 on both. 4 seeds detect only differences of
# tens of points when one arm is bimodal, so these two candidates get the 8 tuning seeds 10 … 17 (seeds 10–13 are
# `early`'s models: one --work_dir, identical jobs). Their combination is left out: its 8 models would not fit the
# session beside the 12 new ones, and the rule compares each candidate with the shipped arm, not with each other.
SKILL_ARMS = {name: EARLY_ARMS[name] for name in ("LatentFB", "LatentFB-kmeans", "LatentFB-C10")}
# Issue 17's "per-group learning rates": the feedback law (goals, gains) and the switcher, each at a tenth of η, against
# one η. A tenth is set before any run (no tuning-seed log read it): an order of magnitude, enough to slow a group's
# drift, since a collapsed seed was good at its early snapshots and lost it while its held-out error still fell.
LR_GROUP_ARMS = {"LatentFB": {}, "LatentFB-slowfeedback": {"feedback_lr_scale": 0.1},
                 "LatentFB-slowswitcher": {"switcher_lr_scale": 0.1}}  # fmt: skip
# Issue 17's "gradient-norm clipping": LeRobot's clip at 10 (the shipped default) against none (the paper's Adam), the
# value set from lr_groups' shipped LatentFB of tuning seed 10 (training_log.json's grad_norm, before this arm ran):
# its unclipped norm was above 10 at all 38 logged steps (14 to 293, median 158, rising over training), so the default
# clip binds on every step. 1e6 is four orders above the largest logged norm: no step is clipped.
CLIP_ARMS = {"LatentFB": {}, "LatentFB-noclip": {"optimizer_grad_clip_norm": 1e6}}
# Algorithm 1's sampled z (LatentFB's shipped execution) against the encoder mean μ(o), on the same trained models
# (an execution arm: nothing retrains). The study's one-seed tuning called it a tie (−4.0 for the mean). Retested on 8
# tuning seeds because every +closed-loop arm before `selection_name` executed its snapshot with the mean z (the saved
# config's), so their gains over the plateau arm mix the selection with this execution change; this preset's four rows
# (each with and without closed-loop selection) take the two apart.
MEANZ_ARMS = {"LatentFB": {}, "LatentFB-meanz": {"sample_latent": False}}
# Issue 17's "latent size S": the paper's S = 16 (its FetchPush appendix, shipped) against S = 32, set before any run.
# One arm, not a grid: 8 more models is what one session trains beside lr_groups. Up, not down, because the failed
# episodes read by hand keep the push skill where the expert re-approaches (the block off the push line): the switcher
# p(δ|z) reads z alone, and at S = 16 < the 28-d state the KL-weighted encoder may compress that cue away; S = 32 is the
# first power of two above the state's size, so z need not compress the state at all.
LATENT_SIZE_ARMS = {"LatentFB": {}, "LatentFB-S32": {"latent_dim": 32}}
# Issue 43 item 3, "baselines at their best": every head on the same grid and tuning budget, lr {1e-3, 3e-4} ×
# execution (Algorithm 1's; the sampled action, or for LatentFB the mean z; skill persistence 1 nat, the study's
# margin), each arm named by its head and what it changes. BC has no execution options. An arm's "head" picks the head.
HEAD_NAMES = {"latentfb": "LatentFB", "mdn_fb": "MDN+FB", "mdn": "MDN", "bc": "BC"}
EXECUTIONS = {"latentfb": {"": {}, "-meanz": {"sample_latent": False}, "-persist": {"skill_persistence": 1.0}},
              "mdn_fb": {"": {}, "-sampled": {"sample_action": True}, "-persist": {"skill_persistence": 1.0}},
              "mdn": {"": {}, "-sampled": {"sample_action": True}, "-persist": {"skill_persistence": 1.0}},
              "bc": {"": {}}}  # fmt: skip
BASELINE_ARMS = {f"{HEAD_NAMES[head]}{lr_name}{run_name}": {**({} if head == "latentfb" else {"head": head}), **lr,
                                                              **run}
                 for head, runs in EXECUTIONS.items() for lr_name, lr in (("", {}), ("-lr3e-4", {"optimizer_lr": 3e-4}))
                 for run_name, run in runs.items()}  # fmt: skip
# The reliability design every issue-17 preset below shares (ema's with an 80000-step cap, see ema_cap80k): LatentFB
# against its arms on 4 tuning seeds and the tuning episodes, Gaussian noise on the quick σ grid, snapshots for
# closed-loop selection. Each preset that reuses it runs with ema_cap80k's --work_dir, so its shipped models are shared.
RELIABILITY = OptionsPreset(1000, Plateau(max_steps=80000), (10, 11, 12, 13), {"gauss": (0.0, 0.1, 0.2, 0.3)}, 50,
                            arms=EMA_ARMS, episode_seed=TUNING_SEED, snapshot_every=2000)  # fmt: skip
PRESETS = {
    "pi": OptionsPreset(500, PI_PLATEAU, tuple(range(8)), GRIDS, 100),  # the design: 8 training seeds per arm
    # The first run: 2 seeds at the 20000-step cap, what one 2-core session trained next to the test suite and two
    # other benchmarks (3 of its 4 models ran to the cap; P took 17–23 min a model, PI 70, on the shared cores). Its
    # intervals are those of T = 2: a screen, not a verdict. Kept so its committed report re-renders.
    "pi_two_seeds": OptionsPreset(500, PI_PLATEAU_CAP20K, (0, 1), GRIDS, 100),
    # The pipeline in seconds (tests); one worker: its jobs run in this process.
    "pi_tiny": OptionsPreset(8, TINY_PLATEAU, (0, 1), {"gauss": (0.0, 0.3), "bias": (0.0, 0.3)}, 2, n_skills=4,
                             val_fraction=0.25, batch_size=32, workers=1),
    # Issue 17 §2: the quick benchmark's protocol (1000 demos, its plateau and 40000-step cap), LatentFB(20), the
    # weights' moving average at d = 0.999 (an averaging horizon of ~1000 steps, the plateau's evaluation interval)
    # against none, each also with closed-loop checkpoint selection over snapshots 2000 steps apart (the same models:
    # a 2 × 2 design for the cost of 2 arms), on 4 tuning training seeds and the tuning episodes; Gaussian noise on
    # the quick σ grid.
    "ema": OptionsPreset(1000, Plateau(), (10, 11, 12, 13), {"gauss": (0.0, 0.1, 0.2, 0.3)}, 50, arms=EMA_ARMS,
                         episode_seed=TUNING_SEED, snapshot_every=2000),
    # The same design with an 80000-step cap: in the 40000-cap run (benchmarks/fetchpush/ema) both arms of training
    # seed 10 stopped at the cap while their held-out action error still fell, so no comparison there has a verdict.
    # Every model that stopped at its plateau below 40000 is the same model here (`jobs.reusable`); only the capped
    # ones train on. Its own --work_dir: a cache root holds one protocol.
    "ema_cap80k": RELIABILITY,
    # ema_cap80k's design (its --work_dir: its LatentFB models are this run's reference arm) with the schedule arm.
    "schedule": replace(RELIABILITY, arms=SCHEDULE_ARMS),
    # ema_cap80k's design (its --work_dir: its LatentFB models are this run's reference arm) with EARLY_ARMS.
    "early": replace(RELIABILITY, arms=EARLY_ARMS),
    # early's design (its --work_dir) with SKILL_ARMS on 8 tuning seeds.
    "skills8": replace(RELIABILITY, seeds=tuple(range(10, 18)), arms=SKILL_ARMS),
    # skills8's design (8 tuning seeds, its --work_dir: its LatentFB models are this run's reference arm) with
    # LR_GROUP_ARMS.
    "lr_groups": replace(RELIABILITY, seeds=tuple(range(10, 18)), arms=LR_GROUP_ARMS),
    # The same design and --work_dir with CLIP_ARMS.
    "clip": replace(RELIABILITY, seeds=tuple(range(10, 18)), arms=CLIP_ARMS),
    # The same design and --work_dir with MEANZ_ARMS: evaluations only, on the shipped LatentFB models.
    "meanz": replace(RELIABILITY, seeds=tuple(range(10, 18)), arms=MEANZ_ARMS),
    # The same design and --work_dir with LATENT_SIZE_ARMS.
    "latent_size": replace(RELIABILITY, seeds=tuple(range(10, 18)), arms=LATENT_SIZE_ARMS),
    # A confirmation on 8 NEW training seeds (18 … 25; the same design, tuning episodes and --work_dir). lr_groups'
    # report, re-rendered with its two-seed section, had slow feedback + closed-loop selection + the better of two
    # seeds at SD 1.7 over its 4 disjoint pairs (the shipped arm's recipe: 6.7). That lead was found after looking
    # at seeds 10 … 17, as the 6-seed screen's was before seed 16 took it away, so only new seeds can test it.
    "lr_groups_confirm": replace(RELIABILITY, seeds=tuple(range(18, 26)),
                                 arms={name: LR_GROUP_ARMS[name] for name in ("LatentFB", "LatentFB-slowfeedback")}),
    # Selection's budget, on the shipped LatentFB of lr_groups and lr_groups_confirm (the same design and --work_dir:
    # every model and its 10-episode selection is cached, so this run only sweeps snapshots and evaluates picks). The
    # two-seed section found the 10-episode selection misranking seeds (lr_groups' pair 10/11 kept 82.0 over 86.7),
    # and the README's latentfb-select command uses 30. 30, set before any run: a snapshot's selection AUC then has a
    # binomial SE of about 4 points instead of 7 (success near 80% at each of the 4 σ).
    # 16 seeds (10 … 25): both runs' shipped models, so the SD target is read on more than 8 seeds.
    "selection_budget": replace(RELIABILITY, seeds=tuple(range(10, 26)), arms={"LatentFB": {}},
                                more_selection_episodes=(30,)),
    # The collapse diagnostic's models (issue "No collapsed seed", item 1): the shipped LatentFB on 16 training seeds
    # no run has used (26 … 41), with snapshots, on the reliability design (its own --work_dir). At a collapse rate of
    # about 1 in 4, 16 seeds hold 3 or more collapsed ones with probability ≈ 0.8. It decides nothing: the fix's
    # confirmation needs seeds no diagnostic has read either.
    "collapse": replace(RELIABILITY, seeds=tuple(range(26, 42)), arms={"LatentFB": {}}, diagnose=True),
    # Issue "No collapsed seed" item 2: the two switcher candidates against the shipped LatentFB on 8 tuning seeds no
    # run has read (42 … 49), with snapshots (closed-loop selection is the second row) and the diagnostic, decided by
    # the collapse-fix rule. Values set before any run: one hidden layer of 64 (4× the latent, 3× the skills), and
    # β = 0.5, halfway to inverse usage (β = 1 would weigh a skill on 1% of the frames 100× a common one's frames).
    "switcher_fix": replace(RELIABILITY, seeds=tuple(range(42, 50)), diagnose=True, fix_rule=True,
                            arms={"LatentFB": {}, "LatentFB-switcher-mlp": {"switcher_hidden_dims": (64,)},
                                  "LatentFB-switcher-balance": {"switcher_balance": 0.5}}),
    # Issue 44's bf16 candidate (`policy.train_bf16`), judged by its margin fixed before the run: the collapse run's
    # first 8 tuning seeds (26 … 33), whose float32 LatentFB models (trained one at a time) are reused from its cache;
    # their bf16 twins train seed-batched, all 8 at once (one chunk).
    "bf16": replace(RELIABILITY, seeds=tuple(range(26, 34)), seeds_per_chunk=8, numerics_rule=True,
                    arms={"LatentFB": {}, "LatentFB-bf16": {"train_bf16": True}}),
    # Issue 43 item 3: BASELINE_ARMS on 3 tuning seeds no run has read (50 … 52), the reliability design without
    # snapshots (the headline's models are plateau models), one seed a chunk so each finished seed is in the report.
    "baselines": replace(RELIABILITY, seeds=(50, 51, 52), arms=BASELINE_ARMS, snapshot_every=0, seeds_per_chunk=1,
                         best_rule=True),
    "baselines_tiny": OptionsPreset(8, TINY_PLATEAU, (10, 11), {"gauss": (0.0, 0.3)}, 2, n_skills=4,
                                    val_fraction=0.25, batch_size=32, workers=1, episode_seed=TUNING_SEED,
                                    best_rule=True, arms={name: BASELINE_ARMS[name] for name in (
                                        "LatentFB", "LatentFB-lr3e-4", "MDN", "MDN-sampled", "BC", "BC-lr3e-4")}),
    "bf16_tiny": OptionsPreset(8, TINY_PLATEAU, (10, 11), {"gauss": (0.0, 0.3)}, 2, n_skills=4, val_fraction=0.25,
                               batch_size=32, workers=1, episode_seed=TUNING_SEED, numerics_rule=True,
                               arms={"LatentFB": {}, "LatentFB-bf16": {"train_bf16": True}}),
    "ema_tiny": OptionsPreset(8, TINY_PLATEAU, (10, 11), {"gauss": (0.0, 0.3)}, 2, n_skills=4, val_fraction=0.25,
                              batch_size=32, workers=1, arms={"LatentFB": {}, "LatentFB-EMA": {"ema_decay": 0.9},
                                                              "LatentFB-meanz": {"sample_latent": False}},
                              episode_seed=TUNING_SEED, snapshot_every=5, selection_episodes=1,
                              more_selection_episodes=(2,), diagnose=True),
}  # fmt: skip


def arms(preset: OptionsPreset) -> dict[str, Arm]:
    """Each arm's head (its "head", else LatentFB) at the shipped defaults plus its options, C = the preset's unless
    the arm sets it."""
    return {name: shipped(extra.get("head", "latentfb"), "dart",
                          **{"n_skills": preset.n_skills, **{k: v for k, v in extra.items() if k != "head"}})
            for name, extra in preset.arms.items()}  # fmt: skip


def twins(preset: OptionsPreset) -> dict[str, int]:
    """Each closed-loop-selected twin's name suffix → its selection episodes per σ: SELECTED on `selection_episodes`,
    then one per `more_selection_episodes`."""
    more = {f"{SELECTED}{BUDGET}{n}": n for n in preset.more_selection_episodes}
    return {SELECTED: preset.selection_episodes, **more}


def selection_name(arm: Arm, seed: int, suffix: str = SELECTED) -> str:
    """The key of one (arm, training seed, twin)'s closed-loop selection: for the SELECTED twin, its model's name for
    an arm that executes each snapshot as saved, so the selections cached before this key are read under it."""
    return f"{arm.label}_s{seed}" if suffix == SELECTED else f"{arm.label}{suffix}_s{seed}"


def select_snapshots(named: dict[str, Arm], chunk: tuple[int, ...], preset: OptionsPreset, root: Path,
                     reference: Path, launcher: str) -> dict[str, dict[str, Any]]:  # fmt: skip
    """Per (arm, training seed, twin) (`selection_name`), its closed-loop checkpoint selection
    (`jobs.closed_loop_selection`) under the arm's execution: the Gaussian grid, on the twin's episodes per σ of the
    selection episodes (SELECTION_SEED …), never the episodes that score the pick. Each entry also names its model,
    arm and twin."""
    scales = preset.scales["gauss"]
    env = FetchPushEnvConfig(render_mode=None)
    out: dict[str, dict[str, Any]] = {}
    picks = [(name, arm, s) for s in chunk for name, arm in named.items()]
    # one twin after the other: two jobs on one model at once would both write its execution variants
    for suffix, n in twins(preset).items():
        # the cache folder holds the episode count, so each budget's sweep of a model has a file of its own
        cache = eval_cache(root, SELECTION_SEED, n, scales) / "snapshots"
        jobs = [(root / "train" / arm.model.with_seed(s).name, env, scales, SELECTION_SEED, n, reference,
                 cache / f"{arm.label}_s{s}.json", arm.execution) for _, arm, s in picks]  # fmt: skip
        chosen = run_jobs(closed_loop_selection, jobs, preset.workers, launcher,
                          f"closed-loop selection{suffix.removeprefix(SELECTED)}")  # fmt: skip
        out.update({selection_name(arm, s, suffix): {**c, "model": arm.model.with_seed(s).name, "arm": name,
                                                     "twin": name + suffix, "selection_episodes": n}
                    for (name, arm, s), c in zip(picks, chosen, strict=True)})  # fmt: skip
    return out


def evaluate_selected(named: dict[str, Arm], chunk: tuple[int, ...], selection: dict[str, dict[str, Any]],
                      preset: OptionsPreset, root: Path, reference: Path, kind: str,
                      launcher: str) -> dict[str, dict[int, dict[str, Any]]]:  # fmt: skip
    """Per twin name (an arm's name + a `twins` suffix), {training seed: the sweep of its chosen snapshot under the
    arm's execution}, on the same episodes and noise draws as `evaluate_all`'s arms (the chosen step in the file
    name, so twins that chose the same snapshot share one sweep; `jobs.cached_sweep` re-evaluates a sweep of the same
    name made from another checkpoint)."""
    scales = preset.scales[kind]
    cache = eval_cache(root, preset.episode_seed, preset.n_episodes, scales, kind)
    out: dict[str, dict[int, dict[str, Any]]] = {}
    for suffix in twins(preset):  # one twin after the other: a later twin's pick of the same step reads the cache
        runs = []
        for name, arm in named.items():
            for s in chunk:
                chosen = selection[selection_name(arm, s, suffix)]
                label, step = f"{arm.label}{SELECTED}_s{s}", chosen["chosen_step"]
                runs.append((name + suffix, s, Path(chosen["checkpoint"]), label, f"{label}_step{step}"))
        desc = f"{kind}: selected{suffix.removeprefix(SELECTED)}"
        out.update(sweep_runs(runs, scales, preset.episode_seed, preset.n_episodes, reference, cache, kind,
                              preset.workers, desc, launcher))  # fmt: skip
    return out


def run_options(preset_name: str, output_dir: Path, work_dir: Path, command: str,
                preset: OptionsPreset | None = None, launcher: str = "local") -> dict[str, Any]:  # fmt: skip
    """Trains and evaluates chunk by chunk; after each, writes results.json (and, while seeds remain, the partial
    report); returns the result."""
    preset = preset or PRESETS[preset_name]
    start = started()
    root = open_cache(work_dir, preset.protocol)
    data = collect_both(root, preset.protocol)
    reference = data["clean"][0]  # one noise definition for both arms and every kind: the clean demos' std
    named = arms(preset)
    names = {**{arm.label: name for name, arm in named.items()}, "expert": "scripted expert"}
    outcomes: dict[str, dict[str, dict[str, Any]]] = {kind: {} for kind in preset.scales}  # kind → arm → seed →
    episode_seeds: dict[str, list[int]] = {}
    chunks = [preset.seeds[i : i + preset.seeds_per_chunk] for i in range(0, len(preset.seeds), preset.seeds_per_chunk)]
    selection: dict[str, dict[str, Any]] = {}  # `selection_name` (arm, seed) → its closed-loop selection
    diagnostic: dict[str, dict[str, Any]] = {}  # model name → `jobs.collapse_diagnostic`
    done: list[int] = []
    for chunk in chunks:
        # once each: an arm that differs in execution only shares its model with the arm it varies
        models = list(dict.fromkeys(a.model.with_seed(s) for s in chunk for a in named.values()))
        train_models(models, preset.protocol, data, root, preset.workers, f"training seeds {list(chunk)}", launcher,
                     preset.snapshot_every)  # fmt: skip
        if preset.snapshot_every:
            selection.update(select_snapshots(named, chunk, preset, root, reference, launcher))
        for kind, scales in preset.scales.items():
            evaluated = evaluate_all(list(named.values()), scales, root, preset.episode_seed, preset.n_episodes,
                                     reference, chunk == chunks[0], chunk, preset.workers,
                                     f"{kind}: seeds {list(chunk)}", launcher, kind)  # fmt: skip
            if preset.snapshot_every:
                evaluated.update(evaluate_selected(named, chunk, selection, preset, root, reference, kind, launcher))
            for label, per_seed in evaluated.items():
                for seed, result in per_seed.items():
                    policy = next(iter(result["policies"].values()))
                    outcomes[kind].setdefault(names.get(label, label), {})[str(seed)] = {
                        k: policy[k] for k in ("success", "auc", "episode_success")
                    }
                    episode_seeds.setdefault(kind, result["episode_seeds"])
        if preset.diagnose:
            diagnostic.update(diagnose_models(models, preset, data, root, launcher))
        done += list(chunk)
        trained = model_arms(named, done)
        result = {
            "preset": preset_name, "preset_config": asdict(preset), **provenance(command, start),
            "n_train_episodes": {k: v[1] for k, v in data.items()}, "eval_seed": preset.episode_seed,
            "arms": labels(named, preset), "decides": preset.episode_seed == TUNING_SEED, "seeds_done": done,
            "pi_settings": {k: getattr(LatentFBConfig(), k) for k in PI_KEYS}, "episode_seeds": episode_seeds,
            "noise_reference": str(reference),
            "scales": {k: list(v) for k, v in preset.scales.items()}, "outcomes": outcomes,
            "training": {model: training_summary(root / "train" / model) for model in trained},
            "models": trained,
            "selection_seed": SELECTION_SEED, "selection": selection,
            **({"collapse_diagnostic": diagnostic} if preset.diagnose else {}),
        }  # fmt: skip
        # after every chunk, as peers does: a run cut short (or still running) leaves the report of its complete
        # seeds, which says it is partial and decides nothing; the last one is the command's to write (write_report)
        result = json.loads(json.dumps(save(result, output_dir)))  # as --report_only reads it back
        if done != list(preset.seeds):
            write_options_report(result, output_dir)
    return result


def diagnose_models(models: list[Model], preset: OptionsPreset, data: dict[str, tuple[Path, int]], root: Path,
                    launcher: str) -> dict[str, dict[str, Any]]:  # fmt: skip
    """Per model name, the collapse diagnostic of it and its snapshots on the held-out episodes of its training data
    (those its plateau read), and its task-free switch signals on its first `DIAGNOSED_TRAIN_EPISODES` training
    episodes, cached under `root/diagnostic`."""
    jobs = []
    for m in models:
        root_of, n_episodes = data[m.data]
        held_out = held_out_episodes(preset.protocol, n_episodes)
        seen = list(range(min(DIAGNOSED_TRAIN_EPISODES, n_episodes - len(held_out))))  # the first training episodes
        jobs.append((root / "train" / m.name, REPO_ID, root_of, held_out, root / "diagnostic" / f"{m.name}.json", seen))
    found = run_jobs(collapse_diagnostic, jobs, preset.workers, launcher, "collapse diagnostic")
    return {m.name: d for m, d in zip(models, found, strict=True)}


def labels(named: dict[str, Arm], preset: OptionsPreset) -> dict[str, str]:
    """Report name → model label of every arm, and of each arm's closed-loop-selected twins."""
    out = {name: arm.label for name, arm in named.items()}
    if preset.snapshot_every:
        out.update({name + suffix: arm.label + suffix for suffix in twins(preset) for name, arm in named.items()})
    return out


def model_arms(named: dict[str, Arm], seeds: list[int]) -> dict[str, str]:
    """Model name → the first arm that trains it (an execution-only arm shares its model), over `seeds`."""
    out: dict[str, str] = {}
    for s in seeds:
        for name, a in named.items():
            out.setdefault(a.model.with_seed(s).name, name)
    return out

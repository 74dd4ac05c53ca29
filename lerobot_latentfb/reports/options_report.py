"""RESULTS.md and results.png of the FetchPush options benchmarks (`benchmarks/fetchpush_options.py`: P vs PI, the
reliability candidates), from their results.json alone, so `--report_only=true` re-renders them. Every interval is at
the training-seed level (`paired.compare`), each arm against the first (the shipped LatentFB)."""

from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from lerobot_latentfb.evaluation.paired import (
    FIX_MARGIN,
    auc_of_curves,
    best_point_rule,
    collapse_fix_rule,
    compare,
    same_models_difference,
    sd_interval,
)
from lerobot_latentfb.provenance import header
from lerobot_latentfb.reports.collapse_report import collapse_lines
from lerobot_latentfb.reports.intervals import (
    CAPPED,
    NOTE,
    detectable,
    difference,
    interval,
    target_verdict,
    tuning_decision,
    verdict_of,
)  # fmt: skip

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

P, PI, EXPERT = "LatentFB-P", "LatentFB-PI", "scripted expert"
SELECTED = "+closed-loop"  # the name suffix of an arm's twin with closed-loop checkpoint selection (fetchpush_options)
BUDGET = "@"  # SELECTED + BUDGET + n: a further twin, chosen on n selection episodes per σ (a selection budget)
KIND_AXIS = {
    "gauss": "iid Gaussian sensor noise per step, std σ × data std",
    "bias": "a constant sensor bias per episode: one N(0, (σ × data std)²) offset drawn at its start",
}
BIAS_TARGET = (0.2, 0.15)  # issue 18: under a bias of 0.2 × std, PI success ≥ P + 15 points, seed-level CI above 0
SEED_SD_TARGET = 0.03  # issue 17 §2: the training-seed SD of LatentFB's FetchPush AUC ≤ 3 points
# Issue 44's margin for a candidate that changes the numerics (bf16), fixed before its run: over the tuning seeds the
# seed-paired held-out action error (at the kept step) is within 2% on average, and σ=0 success not lower by more than
# 3 points on average.
NUMERICS_MSE_MARGIN, NUMERICS_SUCCESS_MARGIN = 0.02, 0.03


def reference(result: dict[str, Any]) -> str:
    """The arm every other is compared with: the first (the shipped LatentFB; P in the PI run)."""
    return next(iter(result["arms"]))


def arrays(result: dict[str, Any], kind: str) -> dict[str, np.ndarray]:
    """{arm: success[T, S, E]} of one noise kind, training seeds in order (the expert: T = 1)."""
    return {arm: np.asarray([seeds[s]["episode_success"] for s in sorted(seeds, key=int)], float)
            for arm, seeds in result["outcomes"][kind].items()}  # fmt: skip


def missing_seeds(result: dict[str, Any]) -> list[int]:
    """The preset's training seeds not yet trained and evaluated (a run cut short or still running; a results.json
    from before `seeds_done` is a finished run)."""
    if "seeds_done" not in result:
        return []
    return [s for s in result["preset_config"]["seeds"] if s not in result["seeds_done"]]


def capped(result: dict[str, Any]) -> list[str]:
    """The models that stopped at the step cap (not at their plateau)."""
    return sorted(name for name, t in result["training"].items() if t["plateau_step"] is None)


def comparisons(result: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per noise kind, `paired.compare` of every arm and the expert with the reference arm."""
    return {kind: compare(arrays(result, kind), result["scales"][kind], reference(result), fixed=[EXPERT])
            for kind in result["outcomes"]}  # fmt: skip


def kind_table(c: dict[str, Any], is_capped: bool) -> list[str]:
    scales = c["scales"]
    lines = ["| arm | training seeds | " + " | ".join(f"success σ={s:g} [95% CI]" for s in scales)
             + f" | AUC [95% CI] | AUC seed SD | ΔAUC vs {c['reference']} [95% CI] | detectable | verdict |",
             "|---" * (len(scales) + 7) + "|"]  # fmt: skip
    for arm, row in c["arms"].items():
        cells = [interval(r["mean"], r["low"], r["high"]) for r in row["rows"]]
        auc = row["auc"]
        sd = "—" if auc["seed_sd"] is None else f"{100 * auc['seed_sd']:.1f}"
        cells += [interval(auc["mean"], auc["low"], auc["high"]), sd]
        d = c["comparisons"].get(arm)
        cells += ["—", "—", "reference"] if d is None else \
            [difference(d["auc"]), detectable(d["auc"]), verdict_of(d["auc"], is_capped and arm != EXPERT)]  # fmt: skip
        seeds = "— (not trained)" if row["fixed"] else str(row["n_training_seeds"])
        lines.append(f"| {arm} | {seeds} | " + " | ".join(cells) + " |")
    return lines


def per_seed_auc(c: dict[str, Any], arm: str, result: dict[str, Any], kind: str) -> list[float]:
    """The arm's AUC of each training seed (in seed order), on `kind`'s σ grid."""
    return [float(auc_of_curves(c["scales"], np.mean(x, axis=-1))) for x in arrays(result, kind)[arm]]


def reliability_targets(result: dict[str, Any], comps: dict[str, dict[str, Any]]) -> list[str]:
    """Issue 17 §2, for every arm of a run without a PI arm: the training-seed SD of its Gaussian AUC ≤ 3 points
    (with the SD's chi-square 95% interval: 4 seeds pin an SD only to within a factor of ~3), and whether an option
    replaces the shipped setting: the seed-level interval of its AUC gain over the reference lies above 0
    (`tuning_decision`). No verdict where a model hit the cap."""
    c, cap, missing = comps["gauss"], capped(result), missing_seeds(result)
    if result.get("preset_config", {}).get("best_rule"):
        return best_lines(result, c, cap, missing)
    lines = []
    for arm, row in c["arms"].items():
        if row["fixed"]:
            continue
        aucs = per_seed_auc(c, arm, result, "gauss")
        sd, low, high = row["auc"]["seed_sd"], *sd_interval(aucs)
        shown = "—" if sd is None else f"{100 * sd:.1f} [{100 * low:.1f}, {100 * high:.1f}]"
        met = target_verdict(sd is not None and sd <= SEED_SD_TARGET, cap, missing)
        lines.append(f"- {arm}: per-seed AUC {', '.join(f'{100 * a:.1f}' for a in aucs)}; seed SD {shown} ≤ "
                     f"{100 * SEED_SD_TARGET:.0f} → {met}")  # fmt: skip
    for arm, d in c["comparisons"].items():
        if c["arms"][arm]["fixed"]:
            continue
        if result.get("preset_config", {}).get("numerics_rule"):
            if arm in result["models"].values():  # a closed-loop twin trains nothing: the margin reads trained models
                lines.append(numerics_decision(result, arm, c["reference"], bool(cap), missing))
        elif result.get("preset_config", {}).get("fix_rule"):
            lines.append(fix_decision(result, arm, c["reference"], bool(cap), missing))
        else:
            lines.append(tuning_decision(arm, c["reference"], d["auc"], bool(cap), missing))
    return lines + budget_decisions(result, bool(cap), missing)


def best_lines(result: dict[str, Any], c: dict[str, Any], cap: list[str], missing: list[int]) -> list[str]:
    """Baselines at their best (`paired.best_point_rule`): per baseline head, every candidate's mean tuning AUC and
    the best, which its shipped defaults should take; LatentFB's candidates are departures, each decided against
    the shipped LatentFB by its seed-level interval (`tuning_decision`). No verdict for a head with a model at the
    step cap, and no decision while seeds of the design are missing."""
    options, x = result["preset_config"]["arms"], arrays(result, "gauss")
    heads: dict[str, list[str]] = {}
    for arm in options:
        heads.setdefault(options[arm].get("head", "latentfb"), []).append(arm)
    lines = []
    for head, names in heads.items():
        if head == "latentfb":
            lines += [tuning_decision(arm, c["reference"], c["comparisons"][arm]["auc"], bool(cap), missing)
                      for arm in names if arm != c["reference"]]  # fmt: skip
            continue
        rule = best_point_rule({arm: x[arm] for arm in names}, result["scales"]["gauss"])
        head_capped = [m for m in cap if result["models"].get(m) in names]
        best = rule["chosen"]
        settings = {k: v for k, v in options[best].items() if k != "head"} or "nothing new"
        if head_capped:
            told = f"no verdict ({CAPPED})"
        elif missing:
            told = f"no decision (a partial run: seeds {missing} not done)"
        else:
            told = f"{best}: {head}'s shipped defaults take {settings}"
        aucs = ", ".join(f"{arm} {100 * row['auc']:.1f}" for arm, row in rule["rows"].items())
        lines.append(f"- {head} at its best (the highest mean tuning AUC, no tie rule): {aucs} → {told}")
    return lines


def fix_decision(result: dict[str, Any], arm: str, ref: str, is_capped: bool, missing: list[int]) -> str:
    """A collapse fix's line (`paired.collapse_fix_rule`, the Gaussian grid): fewer collapsed tuning seeds than the
    shipped setting, and its good seeds' AUC not worse (the lower seed-level CI of the difference ≥ −3 points)."""
    x = arrays(result, "gauss")
    rule = collapse_fix_rule(x[arm], x[ref], result["scales"]["gauss"])
    (k, k_ref), (n, n_ref) = rule["collapsed"], rule["good_seeds"]
    told = ("no verdict (" + CAPPED + ")" if is_capped else f"no decision (a partial run: seeds {missing} not done)"
            if missing else f"adopt {arm}" if rule["adopted"] else f"keep {ref}")  # fmt: skip
    return (f"- {arm} vs {ref} (the collapse-fix rule): collapsed {k} vs {k_ref} of {len(x[arm])} / {len(x[ref])} "
            f"tuning seeds; good-seed AUC {arm} − {ref} {difference(rule)} over {n} and {n_ref} good seeds, lower "
            f"bound ≥ {-100 * FIX_MARGIN:.0f} needed → {told}")  # fmt: skip


def kept_action_errors(result: dict[str, Any], arm: str) -> dict[int, float]:
    """Each seed's held-out action error at its kept step (training curves in results.json), for one arm's models."""
    out = {}
    for name, training in result["training"].items():
        if result["models"].get(name) == arm:
            kept_row = next(r for r in training["curve"] if r["step"] == training["kept_step"])
            out[seed_of(name)] = kept_row["val_action_mse"]
    return out


def numerics_decision(result: dict[str, Any], arm: str, ref: str, is_capped: bool, missing: list[int]) -> str:
    """A numerics candidate's line (issue 44's margin, `NUMERICS_*`): the mean seed-paired held-out action error ratio
    − 1 and the mean σ=0 success difference against the reference's."""
    mse, ref_mse = kept_action_errors(result, arm), kept_action_errors(result, ref)
    seeds = sorted(set(mse) & set(ref_mse))
    ratio = float(np.mean([mse[s] / ref_mse[s] for s in seeds])) - 1
    success = result["outcomes"]["gauss"]
    gap = float(np.mean([success[arm][str(s)]["success"][0] - success[ref][str(s)]["success"][0] for s in seeds]))
    ok = ratio <= NUMERICS_MSE_MARGIN and gap >= -NUMERICS_SUCCESS_MARGIN
    told = ("no verdict (" + CAPPED + ")" if is_capped else f"no decision (a partial run: seeds {missing} not done)"
            if missing else f"keep {arm} (within the margin)" if ok else f"reject {arm} (outside it)")  # fmt: skip
    return (f"- {arm} vs {ref} (the numerics margin, fixed before the run): seed-paired held-out action error "
            f"{100 * ratio:+.1f}% (≤ {100 * NUMERICS_MSE_MARGIN:+.0f}% needed), σ=0 success {100 * gap:+.1f} points "
            f"(≥ {-100 * NUMERICS_SUCCESS_MARGIN:.0f} needed) over seeds {seeds} → {told}")  # fmt: skip


def budget_decisions(result: dict[str, Any], is_capped: bool, missing: list[int]) -> list[str]:
    """Each selection-budget twin (name + SELECTED + BUDGET + n) against its arm's SELECTED twin, the shipped budget:
    the same trained models and episodes, so the interval pairs each model with itself (`same_models_difference`:
    the seed spread both share cancels) and the difference is the budget's alone; the tuning rule decides."""
    scales, x = result["scales"]["gauss"], arrays(result, "gauss")
    lines = []
    for twin in (arm for arm in result["arms"] if SELECTED + BUDGET in arm):
        base = twin.split(BUDGET)[0]
        d = same_models_difference(x[twin], x[base], scales)["auc"]
        lines.append(tuning_decision(twin, base, d, is_capped, missing) + " (paired by model)")
    return lines


def targets(result: dict[str, Any], comps: dict[str, dict[str, Any]]) -> list[str]:
    """Issue 18's FetchPush targets (a run with a PI arm) or issue 17's (any other), checked at the training-seed
    level; no verdict where a model hit the cap or seeds of the design are not done."""
    if PI not in result["arms"]:
        return reliability_targets(result, comps)
    missing = missing_seeds(result)
    told = ("no verdict (" + CAPPED + ")" if capped(result)
            else f"no verdict (a partial run: seeds {missing} not done)" if missing else None)  # fmt: skip
    lines = []
    level, need = BIAS_TARGET
    if "bias" in comps and level in comps["bias"]["scales"]:
        d = comps["bias"]["comparisons"][PI]["success"][comps["bias"]["scales"].index(level)]
        ok = d["difference"] >= need and d["low"] is not None and d["low"] > 0
        lines.append(f"- Under a sensor bias of {level:g} × std, PI success ≥ P + {100 * need:.0f} points with the "
                     f"seed-level CI above 0: {difference(d)} → {told or ('met' if ok else 'NOT met')}")  # fmt: skip
    if "gauss" in comps:
        d = comps["gauss"]["comparisons"][PI]["auc"]
        ok = d["difference"] >= 0 and d["verdict"] != "worse"
        lines.append(f"- Under Gaussian noise, PI AUC ≥ P AUC (read as: the difference is ≥ 0 and not detectably "
                     f"negative): {difference(d)} → {told or ('met' if ok else 'NOT met')}")  # fmt: skip
    return lines


def plot(result: dict[str, Any], comps: dict[str, dict[str, Any]], path: Path) -> None:
    """One panel per noise kind: mean success over training seeds vs σ, with the seed-level 95% band."""
    fig, axes = plt.subplots(1, len(comps), figsize=(5 * len(comps), 3.8), squeeze=False)
    for ax, (kind, c) in zip(axes[0], comps.items(), strict=True):
        for arm, row in c["arms"].items():
            mean = [100 * r["mean"] for r in row["rows"]]
            style = {"color": "k", "linestyle": "--"} if row["fixed"] else {}
            (line,) = ax.plot(c["scales"], mean, marker="o", label=arm, **style)
            if not row["fixed"] and row["rows"][0]["low"] is not None:
                ax.fill_between(c["scales"], [100 * r["low"] for r in row["rows"]],
                                [100 * r["high"] for r in row["rows"]], color=line.get_color(), alpha=0.15)  # fmt: skip
        ax.set(xlabel=f"σ: {KIND_AXIS.get(kind, kind)}", ylabel="success (%)", title=f"FetchPush, {kind}")
        ax.xaxis.label.set_fontsize(8)
        ax.set_ylim(0, 100)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def selected_model(result: dict[str, Any], key: str) -> tuple[str, str]:
    """The model and the arm of one closed-loop selection; results from before selections were kept per arm key them
    by model name, one arm per model."""
    chosen = result["selection"][key]
    model = chosen.get("model", key)
    return model, chosen.get("arm", result["models"][model])


def twin_of(result: dict[str, Any], key: str) -> str:
    """The report arm that executes one closed-loop selection's pick; results from before selection budgets have
    one twin per arm, its name + SELECTED."""
    return result["selection"][key].get("twin", selected_model(result, key)[1] + SELECTED)


def plot_curves(result: dict[str, Any], path: Path) -> None:
    """Learning curves of every model: closed-loop AUC of each snapshot on the selection episodes (the chosen one
    starred) and the held-out action error the plateau reads (the kept step crossed), coloured by arm; a model that
    arms share (an execution-only arm) has one held-out curve, in the colour of the arm that trains it."""
    fig, (closed, held) = plt.subplots(1, 2, figsize=(11, 3.8))
    colours = {name: f"C{i}" for i, name in enumerate(result["arms"])}
    for key, chosen in result["selection"].items():
        twin = twin_of(result, key)
        closed.plot(chosen["steps"], [100 * a for a in chosen["auc"]], color=colours[twin], alpha=0.7, lw=1)
        closed.plot(chosen["chosen_step"], 100 * max(chosen["auc"]), marker="*", ms=10, color=colours[twin])
    for model, arm in result["models"].items():
        colour, curve = colours[arm], result["training"][model]["curve"]
        held.plot([r["step"] for r in curve], [r["val_action_mse"] for r in curve], color=colour, alpha=0.7, lw=1)
        kept = next(r for r in curve if r["step"] == result["training"][model]["kept_step"])
        held.plot(kept["step"], kept["val_action_mse"], marker="x", ms=8, color=colour)
    for name in dict.fromkeys(twin_of(result, key) for key in result["selection"]):
        closed.plot([], [], color=colours[name], label=name)
    closed.set(xlabel="training step", ylabel="AUC on the selection episodes (%)", ylim=(0, 100),
               title="closed loop, every snapshot (★ chosen)")  # fmt: skip
    held.set(xlabel="training step", ylabel="held-out action MSE (normalised)", yscale="log",
             title="held-out demos, the plateau's criterion (× kept)")  # fmt: skip
    closed.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def selection_execution(result: dict[str, Any]) -> str:
    """How the selections swept and executed the snapshots: under each arm's execution (kept per arm), or, in runs
    before that, each snapshot as saved, which for FetchPush's LatentFB is the mean z (its training config's), not
    the sampled z its plateau arm executes."""
    if all("arm" in chosen for chosen in result["selection"].values()):
        return "Each arm's snapshots are swept, chosen and executed under that arm's execution."
    return (
        "In this run each snapshot was swept, chosen and executed as saved: for LatentFB, with the mean z (the "
        "saved config's sample_latent=false), not the sampled z of its plateau arm, so a +closed-loop row differs "
        "from its arm in the execution too (fixed after this run: `fetchpush_options.select_snapshots`)."
    )


def selection_lines(result: dict[str, Any]) -> list[str]:
    """Each model's closed-loop checkpoint selection: the step it chose against the step the plateau kept."""
    p = result["preset_config"]
    lines = ["## Closed-loop checkpoint selection", "",
             f"Every model saved its weights every {p['snapshot_every']} steps; the twin arm (name{SELECTED}) executes "
             f"the snapshot with the best Gaussian AUC on {p['selection_episodes']} episodes per σ of seeds "
             f"{result['selection_seed']}… (apart from the episodes above, which score the pick)"
             + "".join(f"; the twin name{SELECTED}{BUDGET}{n} chooses the same way on the first {n} episodes per σ"
                       for n in p.get("more_selection_episodes", ()))
             + f". The plateau's model is the one with the best held-out action error. {selection_execution(result)}",
             "",
             "| model | steps run | plateau's kept step | chosen step | selection AUC of the chosen snapshot | "
             "selection AUC, every snapshot |", "|---|---|---|---|---|---|"]  # fmt: skip
    for name, chosen in result["selection"].items():
        t = result["training"][selected_model(result, name)[0]]
        every = " ".join(f"{100 * a:.0f}" for a in chosen["auc"])
        lines.append(f"| {name} | {t['steps']} | {t['kept_step']} | {chosen['chosen_step']} | "
                     f"{100 * max(chosen['auc']):.1f} | {every} |")  # fmt: skip
    return [*lines, "", *noise_lines(result["selection"])]


def noise_lines(selection: dict[str, dict[str, Any]]) -> list[str]:
    """Each model's selection success without noise and at the largest σ, every snapshot: whether a collapse shows
    without noise too, or only under it (selection files from before `success_per_scale` have none)."""
    if not all("success_per_scale" in chosen for chosen in selection.values()):
        return []
    top = next(iter(selection.values()))["scales"][-1]
    lines = [f"Selection success at σ = 0 and at σ = {top:g} (%), every snapshot in step order:", "",
             f"| model | σ = 0 | σ = {top:g} |", "|---|---|---|"]  # fmt: skip
    for name, chosen in selection.items():
        rows = chosen["success_per_scale"]
        lines.append(f"| {name} | {' '.join(f'{100 * r[0]:.0f}' for r in rows)} | "
                     f"{' '.join(f'{100 * r[-1]:.0f}' for r in rows)} |")  # fmt: skip
    return [*lines, ""]


def seed_of(key: str) -> int:
    """The training seed of a selection key (`fetchpush_options.selection_name`: `<model or arm>_s<seed>`)."""
    return int(key.rsplit("_s", 1)[1])


def kept(pair: tuple[int, int], picked: dict[int, float], auc: dict[int, float]) -> float:
    """The AUC of the seed of `pair` whose closed-loop pick scored higher in selection (`picked`); a tie: the lower
    seed, as `evaluation.selection.best` keeps the first."""
    return auc[max(pair, key=lambda seed: (picked[seed], -seed))]


def spread(values: list[float]) -> str:
    """The sample SD (ddof = 1) in points, or — for fewer than 2 values."""
    return f"{100 * np.std(values, ddof=1):.1f}" if len(values) > 1 else "—"


def two_seed_lines(result: dict[str, Any], comps: dict[str, dict[str, Any]]) -> list[str]:
    """The recipe the README gives a LatentFB user, measured: train two seeds with snapshots and keep the snapshot
    with the best selection AUC of both (a tie: the lower seed), scored on this run's episodes. Per +closed-loop
    arm: its disjoint pairs of consecutive seeds (independent replicates of the recipe) and every pair (more of
    them, not independent), beside one seed's closed-loop pick."""
    c = comps["gauss"]
    arms = [arm for arm in c["arms"] if SELECTED in arm]
    if not arms:
        return []
    lines = ["## Two seeds, the better one kept in closed loop", "",
             "Each pair of training seeds keeps the seed whose chosen snapshot scored the higher selection AUC (the "
             "selection episodes above); the cells are that model's AUC on this run's episodes, as in the "
             "+closed-loop rows. A screen of the recipe, not a replicated comparison: only the disjoint pairs are "
             "independent replicates.",
             ""]  # fmt: skip
    for arm in arms:
        picked = {seed_of(key): max(chosen["auc"]) for key, chosen in result["selection"].items()
                  if twin_of(result, key) == arm}  # fmt: skip
        seeds = sorted(int(s) for s in result["outcomes"]["gauss"][arm])
        auc = dict(zip(seeds, per_seed_auc(c, arm, result, "gauss"), strict=True))
        if len(seeds) < 2:  # a partial run's first chunk of one seed: no pair yet
            lines.append(f"- {arm}: {len(seeds)} training seed done, no pair yet")
            continue
        disjoint = [kept(pair, picked, auc) for pair in zip(seeds[::2], seeds[1::2], strict=False)]
        every = [kept((a, b), picked, auc) for i, a in enumerate(seeds) for b in seeds[i + 1 :]]
        one = list(auc.values())
        lines.append(f"- {arm}, best of two seeds: disjoint pairs {', '.join(f'{100 * a:.1f}' for a in disjoint)} "
                     f"(SD {spread(disjoint)} over {len(disjoint)}); all {len(every)} pairs mean "
                     f"{100 * np.mean(every):.1f}, SD {spread(every)}, lowest {100 * min(every):.1f}; one seed mean "
                     f"{100 * np.mean(one):.1f}, SD {spread(one)}, lowest {100 * min(one):.1f}")  # fmt: skip
    return [*lines, ""]


def batched_note(result: dict[str, Any]) -> str:
    """How many models trained in seed-batched runs, as their training logs say (logs before `seed_batched` logged
    it say nothing, and then neither does this)."""
    batched = [t["seed_batched"] for t in result["training"].values() if "seed_batched" in t]
    if not batched:
        return ""
    return (f" ({len(batched)} of {len(result['training'])} models in `seed_batched` runs of {max(batched)} seeds at "
            "most: the same training, vectorised)")  # fmt: skip


def write_options_report(result: dict[str, Any], output_dir: Path) -> Path:
    p, comps = result["preset_config"], comparisons(result)
    n_train = result["n_train_episodes"]
    cap = capped(result)
    steps = [t["steps"] for t in result["training"].values()]
    is_pi = PI in result["arms"]
    options = {name: extra for name, extra in p.get("arms", {}).items() if extra}
    options.update({name: "closed-loop checkpoint selection" + (f" on {name.split(BUDGET)[1]} episodes per σ"
                                                                 if BUDGET in name else "")
                    for name in result["arms"] if SELECTED in name})  # fmt: skip
    lines = [
        "# FetchPush: LatentFB with the P law (eq. 2) vs the latent PI controller"
        if is_pi
        else "# FetchPush: every head on the same tuning grid, each baseline at its best"
        if p.get("best_rule")
        else f"# FetchPush: LatentFB at its shipped defaults vs {', '.join(options) or 'its options'}",
        "",
        *header(result),
        f"- data: {n_train['dart']} DART demos kept of {p['n_demos']} (execution noise {p['dart_noise']}, clean "
        f"actions recorded; seeds 0…), the last {p['val_fraction']:.0%} held out for the plateau; the noise std is σ ×"
        f" the per-dimension std of the clean demos ({n_train['clean']} kept), for both arms, the expert and every "
        "kind",
        f"- arms: LatentFB at its shipped defaults (`HEAD_DEFAULTS`), C = {p['n_skills']}; "
        + (
            f"PI differs only in `controller=pi` ({result['pi_settings']})"
            if is_pi
            else "; ".join(f"{name} differs in {extra}" for name, extra in options.items())
        )
        + f"; the same data, training seeds {result.get('seeds_done', list(p['seeds']))} and protocol",
        f"- training: `training.train_in_memory`{batched_note(result)}, batch {p['batch_size']}, to the held-out "
        f"plateau (`training.Plateau`"
        f" {p['plateau']}): {len(steps) - len(cap)} of {len(steps)} models reached it (steps {min(steps)}–"
        f"{max(steps)}, mean {np.mean(steps):.0f})",
        f"- evaluation: {p['n_episodes']} episodes per σ on seeds {result['eval_seed']}…"
        + (" (the TUNING episodes: this run decides an option)" if result.get("decides") else "")
        + ", the same episodes and noise draws for every arm (salted per-episode streams); the scripted expert's row "
        "is the reference, not a ceiling",
        "",
    ]
    if missing := missing_seeds(result):
        lines += [f"> **A partial run: training seeds {missing} of {list(p['seeds'])} are not done** (cut short or "
                  "still running): a screen, no option is decided; rerun the same command with the same --work_dir "
                  "to finish it (what is done is cached).", ""]  # fmt: skip
    if cap:
        lines += [f"> **{len(cap)} models stopped at the step cap** ({', '.join(cap)}): a comparison with them "
                  "gets no verdict.", ""]  # fmt: skip
    lines += ["## Goals (each computed from the tables below)", "", *targets(result, comps), ""]
    for kind, c in comps.items():
        lines += [f"## {kind}: {KIND_AXIS.get(kind, kind)}", "", *kind_table(c, bool(cap)), ""]
        if kind == "bias" and is_pi:
            rows = c["comparisons"][PI]["success"]
            lines += ["PI − P success per σ: " + ", ".join(f"σ={r['scale']:g}: {difference(r)} ({r['verdict']})"
                                                          for r in rows), ""]  # fmt: skip
    if result.get("selection"):
        lines += [*selection_lines(result), *two_seed_lines(result, comps)]
    if result.get("collapse_diagnostic"):
        lines += collapse_lines(result, output_dir)
    lines += [NOTE, "", "![success vs σ per noise kind](results.png)"]
    plot(result, comps, output_dir / "results.png")
    if result.get("selection"):
        plot_curves(result, output_dir / "curves.png")
        lines += ["", "![learning curves: closed loop and held-out demos](curves.png)"]
    path = output_dir / "RESULTS.md"
    path.write_text("\n".join(lines) + "\n")
    return path

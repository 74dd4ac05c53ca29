"""RESULTS.md and PNGs of the FetchPush benchmark, from its results.json (written by `benchmarks/fetchpush.py`)."""

from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from lerobot_latentfb.evaluation.paired import auc_of_curves, compare
from lerobot_latentfb.provenance import header
from lerobot_latentfb.reports.action_error_table import action_error_lines
from lerobot_latentfb.reports.intervals import CAPPED, NOTE, detectable, difference, interval, verdict_of

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

NAMES = {"bc": "BC", "mdn": "MDN", "mdn_fb": "MDN+FB", "latentfb": "LatentFB (MDN+FB+SW)"}


def sample_sd_tables(result: dict[str, Any]) -> dict[str, Any]:
    """The tables with their SDs over training seeds as sample SDs (ddof = 1). results.json files written before
    `std_ddof` was recorded hold population SDs (ddof = 0) of n_models values: × sqrt(n / (n − 1)) converts them
    exactly, so a re-rendered old report says the same thing as a new one."""
    if result.get("std_ddof") == 1:
        return result["tables"]
    tables = {}
    for exp, table in result["tables"].items():
        tables[exp] = {}
        for key, row in table.items():
            n = row["n_models"]
            scale = (n / (n - 1)) ** 0.5 if n > 1 else None
            sd = {k: [row[k][0], None if scale is None else row[k][1] * scale] for k in ("success0", "auc")}
            tables[exp][key] = {**row, **sd}
    return tables


def pct(mean_sd: list[float | None]) -> str:
    """'mean ± SD' over training seeds, in %; the SD is a sample SD (ddof = 1), absent for one seed."""
    return f"{100 * mean_sd[0]:.1f}" + ("" if mean_sd[1] is None else f" ± {100 * mean_sd[1]:.1f}")


def cell(table: dict[str, Any], key: str) -> str:
    row = table.get(key)
    return f"{pct(row['success0'])} / {pct(row['auc'])}" if row else "—"


def grid_table(table: dict[str, Any], rows: list[tuple[str, str]], cols: list[Any], col_name) -> list[str]:
    lines = ["| model | " + " | ".join(col_name(c) for c in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for label, prefix in rows:
        lines.append(f"| {label} | " + " | ".join(cell(table, f"{prefix}/{c}") for c in cols) + " |")
    return lines


def seed_level_gap(result: dict[str, Any], arm: str, reference: str) -> dict[str, Any] | None:
    """The seed-level AUC comparison of the runs named `arm…` against `reference…` (None without per-episode
    outcomes or runs), and whether a model in it stopped at the step cap."""
    runs = result["runs"]
    members = {p: [r for name, r in runs.items() if name.startswith(p)] for p in (arm, reference)}
    if not all(members.values()) or not all("episode_success" in r for rs in members.values() for r in rs):
        return None
    arrays = {p: np.asarray([r["episode_success"] for r in rs], float) for p, rs in members.items()}
    d = compare(arrays, result["noise_scales"], reference=reference)["comparisons"][arm]["auc"]
    return {**d, "capped": any(r.get("plateau_step") is None for rs in members.values() for r in rs)}


def gap_target(result: dict[str, Any], name: str, arm: str, reference: str, need: float) -> str | None:
    """'AUC arm − reference ≥ need with the seed-level CI above 0': met / NOT met, or no verdict among capped."""
    d = seed_level_gap(result, arm, reference)
    if d is None:
        return None
    ok = d["difference"] >= need and d["low"] is not None and d["low"] > 0
    told = CAPPED if d["capped"] else "met" if ok else "NOT met"
    return f"- AUC {name} ≥ +{100 * need:.0f} points with the seed-level 95% CI above 0: {difference(d)} → {told}"


def targets(result: dict[str, Any]) -> list[str]:
    """The issue's targets, checked on whatever experiments this preset ran, at the training-seed level."""
    t = result["tables"]
    lines = []
    full = t.get("fractions", {})
    lfb = full.get("latentfb/1.0") or t.get("demo", {}).get("latentfb") or t.get("headline", {}).get("latentfb")
    if lfb:
        s0 = lfb["success0"][0]
        lines.append(f"- LatentFB(20) success at σ=0 ≥ 95%: {100 * s0:.1f}% → {'met' if s0 >= 0.95 else 'NOT met'}")
    if "headline" in t:  # issue 17's targets: the seed spread, and the gaps at the seed level
        sd = lfb["auc"][1]
        capped = any(r.get("plateau_step") is None for name, r in result["runs"].items() if name.startswith("latentfb"))
        told = CAPPED if capped else "met" if sd is not None and sd <= 0.03 else "NOT met"
        shown = "— (one seed)" if sd is None else f"{100 * sd:.1f}"
        lines.append(f"- LatentFB(20) training-seed SD of the AUC ≤ 3 points: {shown} → {told}")
        lines.append(f"- a stretch goal, LatentFB(20) AUC ≥ 90: {100 * lfb['auc'][0]:.1f} → "
                     f"{'met' if lfb['auc'][0] >= 0.9 else 'NOT met'}")  # fmt: skip
    # Each experiment's gap targets (name, arm prefix, reference prefix, needed AUC gap); the first one this preset ran.
    gaps = {
        "demo": [("LatentFB(20) − MDN(20)", "latentfb_C20_", "mdn_C20_", 0.08)],
        "headline": [
            ("LatentFB(20) − MDN+FB(20)", "latentfb_C20_f100", "mdn_fb_C20_f100", 0.0),
            ("LatentFB(20) − MDN(20)", "latentfb_C20_f100", "mdn_C20_f100", 0.05),
        ],
    }
    pairs = next((gaps[e] for e in gaps if e in t), [
        ("LatentFB(20) − MDN(10)", "latentfb_C20_f100", "mdn_C10_f100", 0.08),
        ("LatentFB(20) − BC", "latentfb_C20_f100", "bc_C1_f100", 0.08),
        ("LatentFB(20) − MDN+FB(20)", "latentfb_C20_f100", "mdn_fb_C20_f100", 0.0),
        ("LatentFB − MDN at 25% data", "latentfb_C20_f25", "mdn_C10_f25", 0.10),
    ])  # fmt: skip
    lines += [line for name, arm, ref, need in pairs if (line := gap_target(result, name, arm, ref, need))]
    return lines


COLLAPSE_NOTE = (
    "Collapsed: a training seed with success at σ=0 below 90% or AUC below 60% (`paired.collapse_summary`), with "
    "the exact (Clopper–Pearson) 95% interval of the collapse rate; 'AUC of the other seeds' is their mean. A mean "
    "over seeds of which some collapsed lies between the two groups, where no seed lies."
)


def paired_lines(result: dict[str, Any], heads: dict[str, str], reference: str) -> list[str]:
    """Success at σ=0 and AUC with 95% seed-level intervals per model, and each model's paired AUC difference to
    `reference` with its interval, the difference the design detects, and the verdict. A comparison with a model
    that stopped at the step cap gets no verdict: it would favour the faster learner, not the more robust head."""
    runs = result["runs"]
    if not all("episode_success" in r for r in runs.values()):
        return []  # results.json written before per-episode outcomes were kept
    members = {label: [r for name, r in runs.items() if name.startswith(prefix)] for label, prefix in heads.items()}
    arms = {label: np.asarray([r["episode_success"] for r in rs], float) for label, rs in members.items()}
    capped = {label for label, rs in members.items() if any(r.get("plateau_step") is None for r in rs)}
    fixed = []
    if result.get("expert"):
        arms["scripted expert"] = np.asarray([result["expert"]["episode_success"]], float)
        fixed.append("scripted expert")  # not trained: no training-seed variance
    c = compare(arms, result["noise_scales"], reference=reference, fixed=fixed)
    lines = ["| model | training seeds | success σ=0 [95% CI] | AUC [95% CI] | AUC seed SD | collapsed (σ=0 < 90% "
             "or AUC < 60) [95% CI of the rate] | AUC of the other seeds | ΔAUC vs " + reference + " [95% CI] | "
             "detectable | verdict |", "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for label, arm in c["arms"].items():
        s0, auc = arm["rows"][0], arm["auc"]
        d = c["comparisons"].get(label)
        sd = "—" if auc["seed_sd"] is None else f"{100 * auc['seed_sd']:.1f}"
        cells = [interval(s0["mean"], s0["low"], s0["high"]), interval(auc["mean"], auc["low"], auc["high"]), sd,
                 *collapse_cells(arm["collapse"])]  # fmt: skip
        if d:
            is_capped = bool({label, reference} & capped)
            cells += [difference(d["auc"]), detectable(d["auc"]), verdict_of(d["auc"], is_capped)]
        else:
            cells += ["—", "—", "reference"]
        lines.append(f"| {label} | {arm['n_training_seeds']} | " + " | ".join(cells) + " |")
    return [*lines, "", NOTE, COLLAPSE_NOTE, ""]


def collapse_cells(collapse: dict[str, Any] | None) -> list[str]:
    """`k of n [low, high]` (the Clopper–Pearson interval of the collapse rate, in %) and the other seeds' mean AUC:
    a bimodal arm as its two groups (`paired.collapse_summary`); dashes for the scripted expert."""
    if collapse is None:
        return ["—", "—"]
    good = collapse["good_seed_auc"]
    return [f"{collapse['collapsed']} of {collapse['n_seeds']} [{100 * collapse['rate_low']:.0f}, "
            f"{100 * collapse['rate_high']:.0f}]", "—" if good is None else f"{100 * good:.1f}"]  # fmt: skip


def failure_lines(result: dict[str, Any]) -> list[str]:
    """Per model and σ: failed episodes, how many of them had brought the block to the goal and lost it, and their
    median last block–goal distance (`fetchpush.failure_modes`: the same episodes, swept again with states kept)."""
    scales = result["noise_scales"]
    lines = ["## How the episodes fail (the same episodes, their states kept)", "",
             "Per model and σ: failed episodes of the run's episodes / of those, how many had the block within 5 cm "
             "of the goal (the env's threshold) at some step and lost it / their median last block–goal distance, "
             "cm (read from the row before the last action). A diagnostic: it enters no comparison.", "",
             "| model | " + " | ".join(f"σ={s}" for s in scales) + " |", "|---|" + "---|" * len(scales)]  # fmt: skip
    for name, rows in sorted(result["failures"].items()):
        cells = [f"{r['failed']} / {r['left_goal']} / "
                 f"{'—' if r['median_final_distance'] is None else f'{100 * r['median_final_distance']:.0f}'}"
                 for r in rows]  # fmt: skip
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def held_out_lines(result: dict[str, Any]) -> list[str]:
    """Per model: its closed-loop AUC beside where its held-out action error comes from (`fetchpush.action_errors`)."""
    errors = dict(sorted(result["action_error"].items()))
    scales, runs = result["noise_scales"], result["runs"]
    aucs = {name: f"{100 * auc_of_curves(scales, np.mean(runs[name]['episode_success'], -1)):.1f}" for name in errors}
    return ["## Where the held-out action error comes from (the held-out demos the plateau read)", "",
            *action_error_lines(errors, aucs, "AUC"), ""]  # fmt: skip


def plot_curves(result: dict[str, Any], rows: dict[str, str], path: Path, title: str) -> None:
    """Per arm: the mean success over its training seeds vs σ, its seed-level 95% band (`paired.compare`, where the
    runs kept their per-episode outcomes and there are ≥ 2 seeds) and each seed as a thin line, so a collapsed seed
    shows as what it is rather than as a dip of the mean."""
    scales = result["noise_scales"]
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, run_prefix in rows.items():
        runs = [r for name, r in result["runs"].items() if name.startswith(run_prefix)]
        if not runs:
            continue
        per_seed = 100 * np.asarray([r["success"] for r in runs], float)
        (line,) = ax.plot(scales, per_seed.mean(axis=0), marker="o", label=f"{label} ({len(runs)} seeds)")
        for curve in per_seed:
            ax.plot(scales, curve, color=line.get_color(), lw=0.7, alpha=0.35)
        if len(runs) > 1 and all("episode_success" in r for r in runs):
            arm = np.asarray([r["episode_success"] for r in runs], float)
            band = compare({label: arm}, scales, reference=label)["arms"][label]["rows"]
            ax.fill_between(scales, [100 * r["low"] for r in band], [100 * r["high"] for r in band],
                            color=line.get_color(), alpha=0.15)  # fmt: skip
    if result.get("expert"):
        ax.plot(scales, [100 * v for v in result["expert"]["success"]], "k--", marker="o", label="scripted expert")
    ax.set(xlabel="observation noise scale σ (× training-data std)", ylabel="success rate (%)", title=title)
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, title="mean, seed-level 95% band; thin: each seed", title_fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def convergence(result: dict[str, Any]) -> str:
    """How many models reached their plateau before the step cap, and the mean steps run."""
    runs = list(result["runs"].values())
    done = sum(r.get("plateau_step") is not None for r in runs)
    steps = np.mean([r["steps"] for r in runs])
    others = "" if done == len(runs) else " (the others stopped at it)"
    return f"{done}/{len(runs)} models reached it before the cap{others}, mean {steps:.0f} steps"


def head_settings(result: dict[str, Any]) -> str:
    return "; ".join(f"{NAMES[h]} {', '.join(f'{k}={v}' for k, v in d.items())}"
                     for h, d in result["head_defaults"].items())  # fmt: skip


def demo_lines(result: dict[str, Any]) -> list[str]:
    """Where the demo's models come from (the committed checkpoints), in the header's list."""
    made = result["models_made_by"]
    seeds = sorted({r["seed"] for r in result["runs"].values()})
    return [f"- models: LatentFB(20) and MDN(20) of training seeds {', '.join(map(str, seeds))}, trained (the data "
            f"and training lines below) by `{made['command']}` at commit {made['commit']} and committed in "
            "`benchmarks/fetchpush/demo_models/checkpoints/`; evaluated here on the headline benchmark's (and quick's) "
            "episode seeds, σ grid and noise reference, so each model's row is its row there"] + [
        f"- **{NAMES[h]}'s shipped defaults changed since these models were made** (in {', '.join(keys)}): its "
        "rows are the committed models at the settings below, not today's defaults; `--preset=demo_models` "
        "retrains them" for h, keys in result.get("defaults_changed_since", {}).items()]  # fmt: skip


def live_lines(result: dict[str, Any]) -> list[str]:
    """The model trained live by the demo: how training went and how it does, compared with nothing."""
    live, p = result["live"], result["live_preset_config"]
    first, last = live["curve"][0], live["curve"][-1]
    kept = next(row for row in live["curve"] if row["step"] == live["kept_step"])
    stop = (f"reached its held-out plateau at step {live['plateau_step']}" if live["plateau_step"] is not None
            else f"**stopped at the {p['plateau']['max_steps']}-step cap, still improving**")  # fmt: skip
    return [
        f"## Trained live: {live['name']} on {live['n_train_episodes']} fresh DART demos",
        "",
        f"To show training work on this machine: LatentFB(20) at its shipped defaults, batch {p['batch_size']}, "
        f"trained until the held-out demos stopped improving (`training.Plateau` {p['plateau']}). It {stop}. "
        f"Held-out action error (normalised units) {first['val_action_mse']:.3f} at step {first['step']} → "
        f"{last['val_action_mse']:.3f} at step {last['step']}; the weights of step {live['kept_step']} "
        f"({kept['val_action_mse']:.3f}) are kept.",
        "",
        "| σ | " + " | ".join(f"{s:g}" for s in result["noise_scales"]) + " | AUC |",
        "|---" * (len(result["noise_scales"]) + 2) + "|",
        "| success (%) | " + " | ".join(f"{100 * v:.0f}" for v in live["success"]) + f" | {100 * live['auc']:.1f} |",
        "",
        f"It has fewer demos ({live['n_train_episodes']} vs {result['n_train_episodes']}) and a lower step cap than "
        "the committed models, so it is compared with nothing; the comparison above is the benchmark's.",
        "",
    ]


def write_results(result: dict[str, Any], output_dir: Path) -> Path:
    t, p = sample_sd_tables(result), result["preset_config"]
    lines = [
        f"# FetchPush benchmark ({result['preset']} preset)",
        "",
        *header(result, "results.json", f" (training {result['train_seconds']:.0f} s)"),
        *(demo_lines(result) if "models_made_by" in result else []),
        f"- data: {result['n_train_episodes']} DART demos kept of {p['n_demos']} (scripted expert, execution noise "
        f"{p['execution_noise']}, clean actions recorded; seeds 0…), the last {p['val_fraction']:.0%} held out for "
        f"the plateau; evaluation: {p['n_eval_episodes']} episodes per scale on seeds {result['episode_seeds'][0]}…"
        f"{result['episode_seeds'][-1]}, the same for every model and scale",
        f"- training: `training.train_in_memory` (lerobot-train's policy, processors, optimizer preset and "
        f"checkpoint format), batch {p['batch_size']}, training seeds {list(p['seeds'])}, until the held-out "
        f"plateau (`training.Plateau` {p['plateau']}): {convergence(result)}",
        f"- settings: each head at its shipped defaults when the models were trained "
        f"(`configuration_latentfb.HEAD_DEFAULTS`, chosen on the study's tuning seeds): {head_settings(result)}",
        "- cells: success at σ=0 / robustness AUC over σ ∈ "
        f"{result['noise_scales']}, in %, mean ± sample SD (ddof = 1) over training seeds",
    ]
    if "noise_reference" in result:
        lines.append(f"- noise std: σ × the per-dimension std of `{result['noise_reference']['source']}` for every "
                     f"model; unperturbed dims {result['noise_reference']['unperturbed_dims']}")  # fmt: skip
    if result.get("expert"):
        e = result["expert"]
        lines.append(f"- scripted expert under the same noise (reference row, not a ceiling): success "
                     f"{' / '.join(f'{100 * v:.0f}' for v in e['success'])} %, AUC {100 * e['auc']:.1f}")  # fmt: skip
    lines.append("")
    capped = sorted(name for name, r in result["runs"].items() if r.get("plateau_step") is None)
    if capped:
        lines += [f"> **{len(capped)} of {len(result['runs'])} models stopped at the step cap, still improving** "
                  f"({', '.join(capped[:6])}{'…' if len(capped) > 6 else ''}): a comparison among them favours the "
                  "head that learns faster at its learning rate, not the more robust one.", ""]  # fmt: skip
    if "demo" in t:
        lines += ["## LatentFB(20) vs MDN(20)", ""]
        lines += paired_lines(result, {"LatentFB(20)": "latentfb_C20", "MDN(20)": "mdn_C20"}, "MDN(20)")
        plot_curves(result, {"LatentFB(20)": "latentfb_C20", "MDN(20)": "mdn_C20"}, output_dir / "robustness.png",
                    "FetchPush: success vs observation noise")  # fmt: skip
        lines += live_lines(result) if "live" in result else []
    if "skills" in t:
        lines += ["## (a) by number of skills (paper Table IV a)", ""]
        lines += grid_table(t["skills"], [("MDN", "mdn"), ("LatentFB", "latentfb")], p["skills_grid"], str)
        lines.append("")
    if "fractions" in t:
        lines += ["## (b) by training-set fraction (paper Table IV b)", ""]
        rows = [("BC", "bc"), ("MDN(10)", "mdn"), ("LatentFB(20)", "latentfb")]
        lines += grid_table(t["fractions"], rows, p["fractions"], lambda f: f"{int(100 * f)}%")
        lines.append("")
        plot_curves(result, {"BC": "bc_C1_f100", "MDN(10)": "mdn_C10_f100", "LatentFB(20)": "latentfb_C20_f100"},
                    output_dir / "robustness.png", "FetchPush, 100% data: success vs observation noise")  # fmt: skip
    if "ablation" in t:
        lines += [
            "## (c) ablation at 20 skills (paper Table VI)",
            "",
            "| model | success σ=0 | AUC |",
            "|---|---|---|",
        ]
        for head in ("mdn", "mdn_fb", "latentfb"):
            row = t["ablation"][head]
            lines.append(f"| {NAMES[head]} | {pct(row['success0'])} | {pct(row['auc'])} |")
        lines.append("")
        lines += paired_lines(result, {NAMES[h]: f"{h}_C20_f100" for h in ("mdn", "mdn_fb", "latentfb")}, "MDN")
        plot_curves(result, {NAMES[h]: f"{h}_C20_f100" for h in ("mdn", "mdn_fb", "latentfb")},
                    output_dir / "ablation.png", "FetchPush ablation (20 skills)")  # fmt: skip
    if "headline" in t:
        heads = {"LatentFB(20)": "latentfb_C20_f100", "MDN+FB(20)": "mdn_fb_C20_f100", "MDN(20)": "mdn_C20_f100",
                 "BC": "bc_C1_f100"}  # fmt: skip
        lines += [f"## Every head at its shipped defaults, {len(p['seeds'])} training seeds each", "",
                  *paired_lines(result, heads, "MDN(20)")]  # fmt: skip
        plot_curves(result, heads, output_dir / "robustness.png", "FetchPush: success vs observation noise")
        lines += failure_lines(result) if "failures" in result else []
        lines += held_out_lines(result) if "action_error" in result else []
    lines += ["## Goals (each computed from the tables above)", "", *targets(result), ""]
    path = output_dir / "RESULTS.md"
    path.write_text("\n".join(lines))
    return path

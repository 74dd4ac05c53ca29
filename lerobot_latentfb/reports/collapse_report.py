"""The collapse diagnostic's section of an options report (`fetchpush_options` presets with `diagnose`): each model's
signals (`evaluation.collapse`) beside its closed-loop outcome, how well each signal separates the collapsed models
(AUROC), and the signals over training snapshots beside each snapshot's closed-loop selection AUC."""

from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from lerobot_latentfb.evaluation.collapse import PROBE_OFFSETS, auroc, youden_threshold
from lerobot_latentfb.evaluation.paired import COLLAPSE_AUC, COLLAPSE_SUCCESS0

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PAST = f"{PROBE_OFFSETS[-1]:+.2f}"  # the probe's offset past the goal
# what policy.switch_miss_warning reads during training (a running mean over training batches, at μ(o))
TRAIN_SIGNAL = "switch miss, training frames (what policy.switch_miss_warning reads)"
# Each signal: (its name in the report, how to read it from one diagnosis); a higher value is read as more
# collapse-prone.
SIGNALS = {
    f"executed action along u at {100 * PROBE_OFFSETS[-1]:+.0f} cm": lambda d: d["probe"][PAST]["executed"],
    f"push skill executed at {100 * PROBE_OFFSETS[-1]:+.0f} cm": lambda d: d["probe"][PAST]["push_skill_executed"],
    "near-goal switch miss rate": lambda d: d["near_goal_miss_rate"],
    # task-free (`collapse.switch_signals`): the switcher's argmax against the posterior's on the demo's actions
    "switch miss, held-out frames": lambda d: d.get("switch_miss", {}).get("all"),
    "switch miss, held-out frames where the posterior's skill changes": lambda d: d.get("switch_miss", {}).get(
        "changes"
    ),
    "switch miss, held-out rare-skill frames": lambda d: d.get("switch_miss", {}).get("rare"),
    TRAIN_SIGNAL: lambda d: d.get("switch_miss_train", {}).get("all"),
}


def models(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Per diagnosed model: its arm, training seed, closed-loop success at σ=0 and AUC (Gaussian grid), whether it
    collapsed, and its diagnosis."""
    rows = []
    for name, diagnosis in sorted(result["collapse_diagnostic"].items()):
        arm, seed = result["models"][name], name.rsplit("_s", 1)[1]  # the arm that trains the model
        outcome = result["outcomes"]["gauss"][arm][seed]
        s0, auc = outcome["success"][0], outcome["auc"]
        rows.append({"name": name, "arm": arm, "seed": int(seed), "success0": s0, "auc": auc,
                     "collapsed": s0 < COLLAPSE_SUCCESS0 or auc < COLLAPSE_AUC, "diagnosis": diagnosis})  # fmt: skip
    return rows


def snapshot_points(result: dict[str, Any], row: dict[str, Any]) -> list[tuple[int, dict[str, Any], float]]:
    """(step, diagnosis, closed-loop selection AUC) of each snapshot of one model that both the diagnostic and the
    closed-loop selection read."""
    label = result["arms"][row["arm"]]
    selection = result.get("selection", {}).get(f"{label}_s{row['seed']}")
    snapshots = row["diagnosis"].get("snapshots", {})
    if not selection or "auc" not in selection:
        return []
    scores = dict(zip(selection["steps"], selection["auc"], strict=True))
    return [(int(step), d, scores[int(step)]) for step, d in sorted(snapshots.items(), key=lambda kv: int(kv[0]))
            if int(step) in scores]  # fmt: skip


def number(x: float | None, scale: float = 1.0) -> str:
    return "—" if x is None else f"{scale * x:+.2f}" if scale == 1.0 else f"{scale * x:.0f}"


def collapse_lines(result: dict[str, Any], output_dir: Path) -> list[str]:
    rows = models(result)
    offsets = [f"{o:+.2f}" for o in PROBE_OFFSETS]
    lines = ["## Collapse diagnostic (no rollouts; at the mean latent)", "",
             "Per model, on the held-out DART demos its plateau read (`evaluation/collapse.py`): the push skill (the "
             "skill argmax p(δ|μ(o)) executes most on the frames where the expert pushes), those frames moved along "
             "their push line so the block lies 3 cm before, at and 3 cm past the goal, and there the executed "
             "action and the push skill's along the push direction u (env units; the expert's is ≤ 0 past the "
             "goal), the % of those frames that execute the push skill past the goal, and the near-goal switch miss "
             "rate (% of the frames within 5 cm of the goal where the expert re-approaches that execute the push "
             f"skill). Collapsed: success at σ=0 < {100 * COLLAPSE_SUCCESS0:.0f}% or AUC < {100 * COLLAPSE_AUC:.0f}.",
             "",
             "| model | success σ=0 | AUC | collapsed | executed along u at " + " / ".join(offsets) + " m | push skill "
             "along u at " + " / ".join(offsets) + f" m | push skill executed at {PAST} m (%) | near-goal miss (%) |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        d = r["diagnosis"]["final"]
        executed = " / ".join(number(d["probe"][o]["executed"]) for o in offsets)
        push = " / ".join(number(d["probe"][o]["push_skill"]) for o in offsets)
        lines.append(f"| {r['name']} | {100 * r['success0']:.0f} | {100 * r['auc']:.1f} | "
                     f"{'yes' if r['collapsed'] else 'no'} | {executed} | {push} | "
                     f"{number(d['probe'][PAST]['push_skill_executed'], 100)} | "
                     f"{number(d['near_goal_miss_rate'], 100)} |")  # fmt: skip
    collapsed = np.array([r["collapsed"] for r in rows])
    lines += ["", f"{int(collapsed.sum())} of {len(rows)} models collapsed. How well each signal of the final model "
              "separates them (AUROC: the chance that a collapsed model scores higher than a good one; 0.5 is "
              "none):", ""]  # fmt: skip
    for name, read in SIGNALS.items():
        values = [read(r["diagnosis"]["final"]) for r in rows]
        known = [v is not None for v in values]
        a = auroc(np.array([v for v in values if v is not None]), collapsed[known])
        lines.append(f"- {name}: AUROC {'—' if a is None else f'{a:.2f}'} over {sum(known)} models")
    lines += warning_lines(rows, collapsed)
    points = [(r, p) for r in rows for p in snapshot_points(result, r)]
    if points:
        first = next(iter(SIGNALS))
        low = np.array([auc < COLLAPSE_AUC for _, (_, _, auc) in points])
        a = auroc(np.array([SIGNALS[first](d) for _, (_, d, _) in points]), low)
        lines += ["", f"Over the {len(points)} training snapshots of these models: the {first} separates the "
                  f"snapshots whose closed-loop selection AUC is below {100 * COLLAPSE_AUC:.0f} "
                  f"({int(low.sum())} of them) from the others with AUROC {'—' if a is None else f'{a:.2f}'} "
                  "(selection episodes, 10 per σ: a noisy label).", "",
                  "![the probe and the closed-loop AUC over training](collapse_snapshots.png)"]  # fmt: skip
        plot_snapshots(result, rows, output_dir / "collapse_snapshots.png", first)
    return [*lines, ""]


def warning_lines(rows: list[dict[str, Any]], collapsed: np.ndarray) -> list[str]:
    """Each model's training-frame switch miss beside its outcome, and the cut that separates the collapsed models
    best (`collapse.youden_threshold`): the value `policy.switch_miss_warning` may take."""
    values = [SIGNALS[TRAIN_SIGNAL](r["diagnosis"]["final"]) for r in rows]
    if any(v is None for v in values):
        return []
    per_model = ", ".join(f"{100 * v:.1f}{'*' if c else ''}" for v, c in sorted(zip(values, collapsed, strict=True)))
    cut = youden_threshold(np.array(values), collapsed)
    told = ("no cut: one class, or one value" if cut is None else
            f"the best cut (Youden's J) flags a model above {100 * cut[0]:.1f}%: {100 * cut[1]:.0f}% of the collapsed "
            f"and {100 * cut[2]:.0f}% of the others")  # fmt: skip
    return ["", f"The {TRAIN_SIGNAL}, per model in % (sorted; * collapsed): {per_model}. On these models {told}.",
            "This is the training-time warning's evidence: a model flagged here is one to select in closed loop or "
            "retrain, not a proof that it collapses."]  # fmt: skip


def plot_snapshots(result: dict[str, Any], rows: list[dict[str, Any]], path: Path, signal: str) -> None:
    """Per model: the signal and the snapshot's closed-loop selection AUC over training steps (red: collapsed)."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for r in rows:
        points = snapshot_points(result, r)
        if not points:
            continue
        steps = [s for s, _, _ in points]
        color, width = ("tab:red", 1.4) if r["collapsed"] else ("tab:blue", 0.8)
        top.plot(steps, [SIGNALS[signal](d) for _, d, _ in points], color=color, lw=width, alpha=0.7)
        bottom.plot(steps, [100 * auc for _, _, auc in points], color=color, lw=width, alpha=0.7)
    top.axhline(0, color="k", lw=0.6)
    top.set(ylabel=signal, title="red: collapsed at the plateau; blue: not")
    bottom.set(xlabel="training step", ylabel="closed-loop AUC (selection episodes)", ylim=(0, 100))
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

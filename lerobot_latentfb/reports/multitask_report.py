"""The multi-task benchmark's report (`benchmarks/multitask.py`): RESULTS.md and skill_usage.png from
results.json alone, so `latentfb-bench --benchmark=multitask --report_only=true` re-renders it."""

from pathlib import Path
from typing import Any

import numpy as np

from lerobot_latentfb.evaluation.paired import compare, same_models_difference, verdict
from lerobot_latentfb.evaluation.stats import robustness_auc, wilson_interval
from lerobot_latentfb.provenance import header, reuse_lines
from lerobot_latentfb.reports.action_error_table import action_error_lines
from lerobot_latentfb.reports.intervals import (
    NOTE,
    detectable,
    difference,
    target_verdict,
    tuning_decision,
    verdict_of,
)
from lerobot_latentfb.reports.skill_table import skill_difference, table_iii_lines

LINE_STYLES = ("-", "--", ":", "-.")  # curves.png: one per training seed (the colour is the row)


def pct(x: float) -> str:
    return f"{100 * x:.1f}"


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    """RESULTS.md and skill_usage.png from results.json alone."""
    settings, tasks = result["settings"], result["tasks"]
    scales = list(settings["scales"])  # a tuple in a fresh run, a list from results.json: one way in the report
    arms = {label: np.array(s, dtype=bool) for label, s in result["success"].items()}  # (seeds, tasks, σ, ep)
    n_ep = next(iter(arms.values())).shape[-1]
    camera, noise_keys = settings.get("image_size", 0), settings.get("noise_keys")  # absent: the state variant
    title = (f"{camera}² camera + 4-d agent_pos + task string (the smaller image variant)" if camera
             else "state + task string")  # fmt: skip
    noise = (
        "Gaussian on " + ", ".join(noise_keys) + ", σ × the training frames' per-channel std, clamped to [0, 1]"
        if noise_keys
        else "Gaussian on the whole 39-d state, σ × the clean training demos' per-dimension std"
    )
    lines = [f"# Multi-task MetaWorld ({settings['tasks']}): one policy per head, {title}", "", *header(result), "",
             f"- tasks: {len(tasks)} ({settings['tasks']}); demos: {result['demos']['train']} training, "
             f"{result['demos']['held_out']} held-out (successful expert episodes); training seeds "
             f"{', '.join(f'{label} {len(a)}' for label, a in arms.items())}; {n_ep} episodes per task, seed and σ "
             f"(episode seeds {settings['eval_seed']}…, the same for every head)",
             f"- noise: {noise}",
             *training_lines(result["training"], settings["plateau"]["max_steps"]), *reuse_lines(result),
             "", "## Table I: success at σ = 0, per task (pooled over seeds; Wilson 95% CI)", "",
             "| task | " + " | ".join(arms) + " |", "|---|" + "---:|" * len(arms)]  # fmt: skip
    for k, task in enumerate(tasks):
        cells = []
        for a in arms.values():
            wins, n = int(a[:, k, 0].sum()), a[:, k, 0].size
            low, high = wilson_interval(wins, n)
            cells.append(f"{pct(wins / n)} [{pct(low)}, {pct(high)}]")
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    means = {label: a[:, :, 0].mean() for label, a in arms.items()}
    lines.append("| **average** | " + " | ".join(f"**{pct(m)}**" for m in means.values()) + " |")
    aucs = {label: np.mean([[robustness_auc(scales, a[s, k].mean(-1)) for k in range(len(tasks))]
                            for s in range(len(a))], axis=0) for label, a in arms.items()}  # fmt: skip
    # The seed-level comparisons with the reference row (MDN; a tuning run's shipped default): per task, and with the
    # tasks' episodes pooled (each (task, episode) pair is one episode of the crossed seeds × episodes design).
    # Table II contrasts the first other row with it.
    reference = settings.get("reference", "MDN")
    contrast = next(label for label in arms if label != reference)
    per_task = {task: compare({label: a[:, k] for label, a in arms.items()}, scales, reference)["comparisons"]
                for k, task in enumerate(tasks)}  # fmt: skip
    pooled = {label: a.transpose(0, 2, 1, 3).reshape(a.shape[0], a.shape[2], -1) for label, a in arms.items()}
    comparison = compare(pooled, scales, reference)
    capped = {name.rsplit("_s", 1)[0] for name, t in result["training"].items() if t["plateau_step"] is None}
    variants = settings.get("variants", [])  # (row label, trained row's label, overrides); absent before them
    capped |= {name for name, row, _ in variants if row in capped}  # a variant runs its row's weights
    lines += [
        "",
        f"## Table II: robustness AUC over σ ∈ {scales} (percent; mean over seeds)",
        "",
        "| task | " + " | ".join(arms) + f" | {contrast} − {reference} [95% CI] |",
        "|---|" + "---:|" * (len(arms) + 1),
    ]
    for k, task in enumerate(tasks):
        d = per_task[task][contrast]["auc"]
        lines.append(f"| {task} | " + " | ".join(pct(aucs[label][k]) for label in arms) + f" | {difference(d)} |")
    lines.append("| **average** | " + " | ".join(f"**{pct(comparison['arms'][label]['auc']['mean'])}**"
                                               for label in arms) + " | |")  # fmt: skip
    lines += [
        "",
        f"## Paired comparisons with {reference} (all tasks pooled; same episode seeds)",
        "",
        "| arm | ΔAUC [95% CI] | detectable | verdict | Δ success at σ=0 [95% CI] | verdict |",
        "|---|---:|---:|---|---:|---|",
    ]
    for label, c in comparison["comparisons"].items():
        auc, s0, is_capped = c["auc"], c["success"][0], bool({label, reference} & capped)
        lines.append(f"| {label} | {difference(auc)} | {detectable(auc)} | {verdict_of(auc, is_capped)} | "
                     f"{difference(s0)} | {verdict_of(s0, is_capped)} |")  # fmt: skip
    lines += ["", NOTE]
    if variants:
        lines += ["", "## Execution variants against their trained row (same weights, same episodes)", "",
                  *variant_lines(pooled, scales, variants, capped)]  # fmt: skip
    lines += [
        "",
        "## Table III: skills on the held-out demos (skill posterior q(δ|z,u))",
        "",
        *table_iii_lines(result["skills"]),
    ]
    if "action_error" in result:  # results.json files written before it have no Table IV
        lines += [
            "",
            "## Table IV: where the held-out action error comes from (offline, the held-out demos)",
            "",
            *action_error_lines(result["action_error"], success_at_zero(result["action_error"], arms)),
        ]
    if "curves" in result:  # results.json files written before it have no Table V
        lines += [
            "",
            "## Table V: training, at the held-out evaluations (every `eval_every` steps)",
            "",
            *curve_lines(result["curves"], result["training"]),
            "",
            "![learning curves](curves.png)",
        ]
        plot_curves(result["curves"], output_dir / "curves.png")
    if result.get("decides"):  # a tuning run (its tuning episodes): the decision, at the training-seed level
        variant_names = {name for name, _, _ in variants}
        lines += ["", f"## Tuning decision (tuning seeds and episodes; each row against {reference})", "",
                  *[tuning_decision(label, reference, d["auc"], bool({label, reference} & capped))
                    for label, d in comparison["comparisons"].items() if label not in variant_names],
                  *[f"- {label}: AUC training-seed SD {100 * a['auc']['seed_sd']:.1f} points"
                    for label, a in comparison["arms"].items() if a["auc"]["seed_sd"] is not None]]  # fmt: skip
    target_lines = [*(targets(means, comparison, result["skills"]) if {"LatentFB", "MDN"} <= set(arms) else []),
                    *(camera_targets(pooled, scales, result["training"]) if camera and {"LatentFB", "BC"} <= set(arms)
                      else [])]  # fmt: skip
    if target_lines:  # the targets read the benchmark's rows (a tuning run has its decision instead)
        lines += ["", "## Goals (each computed from the tables above)", *target_lines]
    lines += ["", "![skill usage per task](skill_usage.png)", ""]
    plot_usage(result["skills"], output_dir / "skill_usage.png")
    path = output_dir / "RESULTS.md"
    path.write_text("\n".join(lines))
    return path


def success_at_zero(names: dict[str, Any], arms: dict[str, np.ndarray]) -> dict[str, str]:
    """Each model's success at σ = 0 over its episodes (Table I's), by model name `<row label>_s<seed>`; a row's
    models come in its seeds' order, as its rows of `arms`."""
    seen: dict[str, int] = {}
    success = {}
    for name in names:
        label = name.rsplit("_s", 1)[0]
        seen[label] = seen.get(label, -1) + 1
        success[name] = pct(arms[label][seen[label]][:, 0].mean())  # (tasks, σ, episodes) → σ = 0
    return success


def training_lines(training: dict[str, Any], cap: int) -> list[str]:
    """Where each model stopped: a model at the step cap was still improving on the held-out demos, and a
    comparison among capped models favours the faster learner, so the report says which they are, in bold."""
    capped = [name for name, t in training.items() if t["plateau_step"] is None]
    steps = ", ".join(f"{name} {t['steps']} (kept {t['kept_step']})" for name, t in training.items())
    line = f"- training steps (the held-out plateau, cap {cap}): {steps}"
    if not capped:
        return [line]
    return [line, f"- **{len(capped)} of {len(training)} models stopped at the {cap}-step cap while still improving on "
                  f"the held-out demos: {', '.join(capped)}.**"]  # fmt: skip


def targets(means: dict[str, float], comparison: dict, skills: dict[str, Any]) -> list[str]:
    """The issue's targets, each with its measured value, its seed-level 95% interval and met / NOT met (on the
    point estimate; the interval says whether the run could tell)."""
    auc, s0 = comparison["comparisons"]["LatentFB"]["auc"], comparison["comparisons"]["LatentFB"]["success"][0]
    gap = means["LatentFB"] - means["MDN"]
    met = {True: "met", False: "NOT met"}
    lines = [
        "",
        "Met / NOT met is judged on the point estimate; the seed-level 95% interval says whether the run could tell "
        "the difference from 0.",
        "",
        f"- LatentFB average success ≥ MDN + 10 points: {difference(s0)} points → {met[gap >= 0.10]}",
        f"- LatentFB average success ≥ 90%: {pct(means['LatentFB'])}% → {met[means['LatentFB'] >= 0.90]}",
        f"- AUC gain ≥ 8 points: {difference(auc)} → {met[auc['difference'] >= 0.08]}",
    ]
    for stat, what in (("skills_used", "more skills used per episode"), ("transition_fraction", "more transitions")):
        d = skill_difference(skills, stat, "LatentFB", "MDN")
        if d is None:
            continue
        told = verdict(d["low"], d["high"])
        ci = "[one seed]" if d["low"] is None else f"[{d['low']:+.3f}, {d['high']:+.3f}]"
        lines.append(f"- Table III direction, {what} than MDN: LatentFB − MDN {d['mean']:+.3f} {ci} (seed-level) → "
                     f"{met[d['mean'] > 0]} on the point estimate (the interval: {told})")  # fmt: skip
    return lines


def variant_lines(pooled: dict[str, np.ndarray], scales: list[float], variants: list, capped: set[str]) -> list[str]:
    """Each execution variant − its trained row, on the same models and episodes (`paired.same_models_difference`).
    A diagnosis on the evaluation models, never a tuning decision."""
    lines = ["| variant | overrides | ΔAUC [95% CI] | verdict | Δ success at σ=0 [95% CI] | verdict |",
             "|---|---|---:|---|---:|---|"]  # fmt: skip
    for name, row, overrides in variants:
        d = same_models_difference(pooled[name], pooled[row], scales)
        auc, s0, is_capped = d["auc"], d["success"][0], bool({name, row} & capped)
        text = ", ".join(f"{k}={v}" for k, v in overrides)
        lines.append(f"| {name} − {row} | {text} | {difference(auc)} | {verdict_of(auc, is_capped)} | "
                     f"{difference(s0)} | {verdict_of(s0, is_capped)} |")  # fmt: skip
    return [*lines, "", "The interval pairs each model with itself (the models' own seed spread cancels; "
            "`paired.same_models_difference`). A variant is a diagnosis on the evaluation models: no default is "
            "chosen from it (a default changes only on tuning seeds, under the tuning rule)."]  # fmt: skip


def camera_targets(pooled: dict[str, np.ndarray], scales: list[float], training: dict[str, Any]) -> list[str]:
    """Issue 17 §3's camera targets, LatentFB against BC at the training-seed level: success at σ=0 ≥ BC − 5 points
    and AUC ≥ BC's, on ≥ 3 training seeds per head (BC too: a BC of one seed has no seed term, so no interval);
    no verdict where one of their models stopped at the step cap."""
    d = compare({label: pooled[label] for label in ("LatentFB", "BC")}, scales, "BC")["comparisons"]["LatentFB"]
    seeds = min(len(pooled["LatentFB"]), len(pooled["BC"]))
    few = f" ({seeds} training seed(s): this goal needs ≥ 3 per head)" if seeds < 3 else ""
    capped = [n for n, t in training.items() if n.startswith(("LatentFB_", "BC_")) and t["plateau_step"] is None]
    s0, auc = d["success"][0], d["auc"]
    return [
        f"- LatentFB success at σ=0 ≥ BC − 5 points: LatentFB − BC {difference(s0)} points → "
        f"{target_verdict(s0['difference'] >= -0.05 and not few, capped)}{few}",
        f"- LatentFB AUC ≥ BC's: LatentFB − BC {difference(auc)} → "
        f"{target_verdict(auc['difference'] >= 0 and not few, capped)}{few}",
    ]


def curve_lines(curves: dict[str, list[dict]], training: dict[str, Any]) -> list[str]:
    """Table V: per model, its held-out numbers at the kept step and, for LatentFB, the ELBO's reconstruction and
    action terms (the training batch of that evaluation's step; nats per frame), and the lowest reconstruction term
    of the run (a spike shows there)."""
    lines = ["| model | steps (kept) | held-out action MSE | held-out loss | recon term | action term | lowest recon "
             "term |", "|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for name, log in curves.items():
        kept = next(row for row in log if row["step"] == training[name]["kept_step"])
        has_recon = "recon" in kept
        recon, action = (f"{kept['recon']:.1f}", f"{kept['action']:.1f}") if has_recon else ("—", "—")
        lowest = f"{min(row['recon'] for row in log):.1f}" if has_recon else "—"
        lines.append(f"| {name} | {training[name]['steps']} ({kept['step']}) | {kept['val_action_mse']:.3f} | "
                     f"{kept['val_loss']:.2f} | {recon} | {action} | {lowest} |")  # fmt: skip
    return [*lines, "", "Held-out: the plateau rule's numbers on the held-out demos (the action MSE of Algorithm 1 in "
            "normalised units, the head's own loss); the kept step is the one with the lowest held-out action MSE. "
            "recon = E_q[log p(o|z)], action = E_q[Σ_c q(δ=c|z,u) log p(u|δ=c,z)] (eq. 14), unweighted."]  # fmt: skip


def plot_curves(curves: dict[str, list[dict]], path: Path) -> None:
    """Held-out action MSE per model, and LatentFB's reconstruction term, against training steps: one colour per row
    (matplotlib's cycle repeats after 10 lines, and a preset has more models than that), one line style per seed."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 4.5))
    mse, recon = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    rows = list(dict.fromkeys(name.rsplit("_s", 1)[0] for name in curves))
    seeds = sorted({int(name.rsplit("_s", 1)[1]) for name in curves})
    for name, log in curves.items():
        label, seed = name.rsplit("_s", 1)
        style = {"color": f"C{rows.index(label) % 10}", "linestyle": LINE_STYLES[seeds.index(int(seed)) % 4]}
        steps = [row["step"] for row in log]
        mse.plot(steps, [row["val_action_mse"] for row in log], label=name, **style)
        if "recon" in log[0]:
            recon.plot(steps, [row["recon"] for row in log], label=name, **style)
    mse.set(xlabel="training step", ylabel="held-out action MSE (normalised)", yscale="log")
    recon.set(xlabel="training step", ylabel="recon term E_q[log p(o|z)] (nats per frame)", yscale="symlog")
    for ax in (mse, recon):
        ax.legend(fontsize="x-small")
    fig.savefig(path, dpi=120, bbox_inches="tight")


def plot_usage(skills: dict[str, Any], path: Path) -> None:
    """Skill usage per task (fraction of each task's held-out steps), one panel per row: its first seed's model."""
    from matplotlib.figure import Figure

    first = min(int(name.rsplit("_s", 1)[1]) for name in skills)  # the first training seed: one panel per row
    panels = {n: s for n, s in skills.items() if n.endswith(f"_s{first}")}
    n_tasks = len(next(iter(panels.values()))["tasks"])
    fig = Figure(figsize=(8 * len(panels), 1.5 + 0.4 * n_tasks))
    fig.subplots_adjust(wspace=0.6)  # room for the next panel's task names
    for i, (name, s) in enumerate(panels.items()):
        usage = np.array(s["usage"])
        ax = fig.add_subplot(1, len(panels), i + 1)
        image = ax.imshow(usage / usage.sum(1, keepdims=True), aspect="auto", cmap="viridis", vmin=0, vmax=1)
        ax.set_yticks(range(len(s["tasks"])), [t[:40] for t in s["tasks"]], fontsize="small")
        ax.set_xticks(range(usage.shape[1]))
        ax.tick_params(axis="x", labelsize="x-small")
        ax.set_xlabel("skill")
        ax.set_title(f"{name}: {s['shared_skills']} skills shared by ≥ 2 tasks")
        fig.colorbar(image, ax=ax, label="fraction of the task's steps")
    fig.savefig(path, dpi=110, bbox_inches="tight")

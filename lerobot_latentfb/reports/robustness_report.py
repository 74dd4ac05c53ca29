"""Write a robustness result as robustness.json, robustness.md (table with Wilson CIs) and robustness.png, and a
multi-kind result as one such report per kind plus the paired report across kinds: every arm's success per kind and
severity and its AUC per kind, each arm against the first at the training-seed level (`evaluation.paired.compare`:
policies given one arm by `--policy_arms` are its training seeds), and one figure with a panel per kind."""

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from lerobot_latentfb.evaluation.noise import CAMERA_KINDS, SEVERITIES
from lerobot_latentfb.evaluation.paired import compare
from lerobot_latentfb.provenance import header
from lerobot_latentfb.reports.intervals import NOTE, detectable, difference, interval

matplotlib.use("Agg")  # headless: no display on CI / servers
import matplotlib.pyplot as plt  # noqa: E402

# Per perturbation kind (`evaluation.noise.NOISE_KINDS`): the symbol of its severity in table columns, and the plot's
# x-axis. σ is a multiple of the reference std for gauss and bias only: a probability or a delay in steps otherwise.
AXES = {
    "gauss": ("σ", "observation noise σ (std = σ × reference std)"),
    "bias": ("σ", "observation offset σ (std = σ × reference std)"),
    "hold": ("p", "hold probability p (per step and key)"),
    "delay": ("k", "observation delay k (steps)"),
    "dropout": ("p", "dropout probability p (per step and dimension)"),
    "action_delay": ("k", "action delay k (steps)"),
    "action_bias": ("σ", "action offset σ (std = σ × the actions' std, one per episode)"),
    "action_drift": ("σ", "action drift σ (random walk, std σ × the actions' std at the episode's end)"),
    **{
        kind: ("s", f"{kind.removeprefix('camera_')} severity s (imagecorruptions; 0 = clean)") for kind in CAMERA_KINDS
    },
}


def severity_of(result: dict[str, Any]) -> tuple[str, str, str, str]:
    """(kind, symbol, axis label, what a severity means) of a sweep; results written before the kinds existed
    were gauss sweeps without `noise_kind` / `noise_severity`."""
    kind = result.get("noise_kind", "gauss")
    symbol, axis = AXES[kind]
    return kind, symbol, axis, result.get("noise_severity") or SEVERITIES[kind]


def noise_lines(result: dict[str, Any]) -> list[str]:
    """How the noise was defined: its std reference, the dimensions left unperturbed, the task tokens left
    clean by default, and how noise and arms were seeded (results written before these keys: nothing)."""
    ref = result.get("noise_reference")
    if ref is None:
        return []
    skipped = "; ".join(f"`{k}` dims {dims}" for k, dims in ref["unperturbed_dims"].items() if dims) or "none"
    tokens = ", ".join(f"`{k}`" for k in result.get("token_keys", [])) or "none declared by the env"
    return [
        f"Noise std reference (every row): {ref['kind']} `{ref['source']}`; per-key std vectors in "
        f"robustness.json. Unperturbed dimensions (std < 1e-8): {skipped}. Task-token keys not noised by "
        f"default: {tokens}.",
        "",
        f"Noise seeding: {result['noise_seeding']}. Arms: {result['arm_seeding']}.",
        "",
    ]


def _row_label(name: str, p: dict[str, Any]) -> str:
    reference = " (scripted expert, reference)" if p.get("type") == "scripted_expert" else ""
    return f"{name}{reference} (n={p['n_episodes']})"


def markdown(result: dict[str, Any]) -> str:
    """A policy × severity table of success % [95% Wilson CI], with the AUC and the run's provenance; the columns
    are named by the kind's severity (σ, p or k steps, `AXES`), which the text spells out."""
    scales = result["noise_scales"]
    kind, symbol, _, severity = severity_of(result)
    lines = [
        f"# Robustness on `{result['env']}` ({result['env_task']})",
        "",
        *header(result, "robustness.json"),
        "",
        f"Episode seeds {result['episode_seeds'][0]}–{result['episode_seeds'][-1]} at every {symbol} "
        f"({result['n_episodes_per_task']} per task, tasks {', '.join(result['tasks'])}); perturbation "
        f"`{kind}`, {severity}; plant noise σ = {result['plant_noise_scale']:g} (× action std). "
        f"Cells: success % [95% Wilson interval]; AUC: trapezoid area of success over the {symbol} range / range.",
        "",
        *noise_lines(result),
        "| policy | " + " | ".join(f"{symbol}={s:g}" for s in scales) + " | AUC |",
        "|---|" + "---|" * (len(scales) + 1),
    ]
    for name, p in result["policies"].items():
        cells = [
            f"{100 * s:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"
            for s, lo, hi in zip(p["success"], p["ci_low"], p["ci_high"], strict=True)
        ]
        auc = "–" if p["auc"] is None else f"{100 * p['auc']:.1f}"
        lines.append(f"| {_row_label(name, p)} | " + " | ".join(cells) + f" | {auc} |")
    checkpoints = {n: p["path"] for n, p in result["policies"].items() if p["path"] is not None}
    lines += [
        "",
        "Checkpoints: " + "; ".join(f"{n}: `{path}`" for n, path in checkpoints.items()),
        "",
    ]
    return "\n".join(lines)


def plot(result: dict[str, Any], path: Path) -> None:
    """Success vs the kind's severity (`AXES`), one curve per policy with its Wilson 95% band."""
    fig, ax = plt.subplots(figsize=(6, 4))
    scales = result["noise_scales"]
    kind, _, axis, _ = severity_of(result)
    for name, p in result["policies"].items():
        auc = "" if p["auc"] is None else f" (AUC {100 * p['auc']:.1f}%)"
        (line,) = ax.plot(scales, [100 * s for s in p["success"]], marker="o", label=name + auc)
        ax.fill_between(
            scales,
            [100 * v for v in p["ci_low"]],
            [100 * v for v in p["ci_high"]],
            color=line.get_color(),
            alpha=0.2,
        )
    ax.set(
        xlabel=axis,
        ylabel="success (%)",
        ylim=(0, 100),
        title=f"{result['env']}: success vs {kind} ({result['n_episodes_per_task']} episodes/scale)",
    )
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_json_md_png(
    result: dict[str, Any], output_dir: str | Path, stem: str, to_markdown: Callable, to_plot: Callable
) -> dict[str, Path]:
    """Write `<stem>.json`, `<stem>.md` and `<stem>.png` into `output_dir` (created if needed)."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {ext: out / f"{stem}.{ext}" for ext in ("json", "md", "png")}
    paths["json"].write_text(json.dumps(result, indent=2) + "\n")
    paths["md"].write_text(to_markdown(result))
    to_plot(result, paths["png"])
    return paths


def write_report(result: dict[str, Any], output_dir: str | Path) -> dict[str, Path]:
    """robustness.json / .md / .png; returns their paths."""
    return write_json_md_png(result, output_dir, "robustness", markdown, plot)


def kinds_markdown(result: dict[str, Any]) -> str:
    """The AUC of every policy (rows) under every kind (columns), and where each kind's full report is."""
    kinds = result["noise_kinds"]
    first = result["kinds"][kinds[0]]
    lines = [
        f"# Robustness per perturbation kind on `{first['env']}` ({first['env_task']})",
        "",
        f"One sweep per kind on episode seeds {result['episode_seeds'][0]}–{result['episode_seeds'][-1]}. Cells: "
        "AUC (%), the trapezoid area of success over the kind's severity grid / the grid's range. Command: "
        f"`{result['command']}`.",
        "",
        "| policy | " + " | ".join(kinds) + " |",
        "|---|" + "---|" * len(kinds),
    ]
    for name, p in first["policies"].items():
        aucs = [result["kinds"][kind]["policies"][name]["auc"] for kind in kinds]
        cells = ["–" if auc is None else f"{100 * auc:.1f}" for auc in aucs]
        lines.append(f"| {name} (n={p['n_episodes']}) | " + " | ".join(cells) + " |")
    lines += ["", "Severity of each kind, its grid and its report:", ""]
    lines += [
        f"- `{kind}`: {result['kinds'][kind]['noise_severity']}; {result['kinds'][kind]['noise_scales']}; "
        f"[{kind}/robustness.md]({kind}/robustness.md)"
        for kind in kinds
    ]
    return "\n".join(lines) + "\n"


def arm_comparison(sweep: dict[str, Any], policy_arms: dict[str, str]) -> dict[str, Any]:
    """One kind's arms (`policy_arms`: policy name → arm; a policy not in it is an arm of its own), each a
    success[T, S, E] of its policies' episode successes, compared with the first arm at the training-seed level. A
    scripted expert is an untrained arm: no training-seed variance (`compare`'s `fixed`)."""
    groups: dict[str, list] = {}
    fixed = set()
    for name, p in sweep["policies"].items():
        arm = policy_arms.get(name, name)
        groups.setdefault(arm, []).append(p["episode_success"])
        if p.get("type") == "scripted_expert":
            fixed.add(arm)
    arms = {arm: np.asarray(x, dtype=float) for arm, x in groups.items()}
    return compare(arms, sweep["noise_scales"], reference=next(iter(arms)), fixed=fixed)


def arm_comparisons(result: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Every kind's `arm_comparison` of a multi-kind result, its arms from `result["policy_arms"]`."""
    arms = result.get("policy_arms") or {}
    return {kind: arm_comparison(result["kinds"][kind], arms) for kind in result["noise_kinds"]}


def arm_lines(result: dict[str, Any]) -> list[str]:
    """The paired report across kinds from `result["arm_comparisons"]`: AUC per arm and kind, each arm − the
    reference per kind with its verdict, and every arm's success per kind and severity."""
    kinds, comparisons = result["noise_kinds"], result["arm_comparisons"]
    first = comparisons[kinds[0]]
    reference = first["reference"]
    lines = ["## Arms at the training-seed level", "", NOTE, "",
             "Robustness AUC (%) [95% CI] per kind; policies given one arm by `--policy_arms` are its training seeds.",
             "", "| arm | seeds | " + " | ".join(kinds) + " |", "|---|---|" + "---|" * len(kinds)]  # fmt: skip
    for arm, a in first["arms"].items():
        seeds = "— (not trained)" if a["fixed"] else str(a["n_training_seeds"])
        cells = [interval(*(comparisons[k]["arms"][arm]["auc"][x] for x in ("mean", "low", "high"))) for k in kinds]
        lines.append(f"| {arm} | {seeds} | " + " | ".join(cells) + " |")
    if first["comparisons"]:
        lines += ["", f"### Each arm − {reference}: AUC difference (points) [95% CI], detectable, verdict", "",
                  "| arm | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds)]  # fmt: skip
        for arm in first["comparisons"]:
            cells = [f"{difference(comparisons[k]['comparisons'][arm]['auc'])}; "
                     f"{detectable(comparisons[k]['comparisons'][arm]['auc'])}; "
                     f"{comparisons[k]['comparisons'][arm]['auc']['verdict']}" for k in kinds]  # fmt: skip
            lines.append(f"| {arm} | " + " | ".join(cells) + " |")
    for kind in kinds:
        c, (symbol, _) = comparisons[kind], AXES[kind]
        lines += ["", f"### `{kind}`: success (%) [95% CI] per severity", "",
                  "| arm | " + " | ".join(f"{symbol}={s:g}" for s in c["scales"]) + " |",
                  "|---|" + "---|" * len(c["scales"])]  # fmt: skip
        for arm, a in c["arms"].items():
            lines.append(f"| {arm} | " + " | ".join(interval(r["mean"], r["low"], r["high"]) for r in a["rows"]) + " |")
    return [*lines, "", "![success per kind](robustness_kinds.png)", ""]


def plot_kinds(result: dict[str, Any], path: Path) -> None:
    """One panel per kind: each arm's mean success vs the kind's severity, with its seed-level 95% band."""
    kinds = result["noise_kinds"]
    fig, axes = plt.subplots(1, len(kinds), figsize=(4 * len(kinds), 3.6), sharey=True, squeeze=False)
    for ax, kind in zip(axes[0], kinds, strict=True):
        c = result["arm_comparisons"][kind]
        for arm, a in c["arms"].items():
            mean = [100 * r["mean"] for r in a["rows"]]
            (line,) = ax.plot(c["scales"], mean, marker="o", label=f"{arm} ({100 * a['auc']['mean']:.1f})")
            if all(r["low"] is not None for r in a["rows"]):
                ax.fill_between(c["scales"], [100 * r["low"] for r in a["rows"]],
                                [100 * r["high"] for r in a["rows"]], color=line.get_color(), alpha=0.15)  # fmt: skip
        ax.set(xlabel=AXES[kind][1], title=kind, ylim=(0, 100))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, title="arm (AUC)", title_fontsize=7)
    axes[0][0].set_ylabel("success (%)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_kinds_report(result: dict[str, Any], output_dir: str | Path) -> dict[str, Path]:
    """Each kind's robustness.json / .md / .png into `<output_dir>/<kind>/`; the whole result, with every kind's
    arm comparison (`arm_comparison`), as `<output_dir>/robustness.json`, the AUC table and the paired report across
    kinds as `<output_dir>/robustness.md` and its figure as `robustness_kinds.png`; returns their paths."""
    out = Path(output_dir)
    paths = {f"{kind}/{ext}": path for kind in result["noise_kinds"]
             for ext, path in write_report(result["kinds"][kind], out / kind).items()}  # fmt: skip
    result["arm_comparisons"] = arm_comparisons(result)
    paths["json"], paths["md"] = out / "robustness.json", out / "robustness.md"
    paths["png"] = out / "robustness_kinds.png"
    paths["json"].write_text(json.dumps(result, indent=2) + "\n")
    paths["md"].write_text(kinds_markdown(result) + "\n" + "\n".join(arm_lines(result)))
    plot_kinds(result, paths["png"])
    return paths

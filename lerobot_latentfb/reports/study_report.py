"""STUDY.md, study_report.json and PNGs of the FetchPush study, from its study.json (written by study.py).

Every number here is computed from the per-episode outcomes in study.json: seed-level intervals and the McNemar
screen from `paired`, verdicts from the intervals (none where a model stopped at its step cap), targets from the
comparisons.
"""

import json
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from lerobot_latentfb.evaluation.paired import compare, tuning_rule
from lerobot_latentfb.provenance import header
from lerobot_latentfb.reports.intervals import CAPPED, NOTE, detectable, difference, interval, verdict_of

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SECTIONS = {
    "coverage": ("(a) Demonstration coverage: DART demos vs clean demos, per head", "DART − clean"),
    "heads_dart": (
        "Heads on DART demos, each with its execution tuned on the tuning seeds: LatentFB vs each "
        "baseline and the scripted expert",
        "LatentFB − other",
    ),
    "heads_clean": ("Heads on clean demos: LatentFB vs each baseline", "LatentFB − other"),
    "elbo": ("(c) ELBO balance: other loss weights vs the chosen LatentFB", "other − chosen"),
    "execution": ("(d) Execution: variants vs Algorithm 1 (mean z, argmax skill)", "variant − Algorithm 1"),
    "fractions": ("25% of the DART demos: LatentFB vs MDN", "LatentFB − MDN"),
}


def pct(x: float) -> str:
    return f"{100 * x:.1f}"


def arm_array(result: dict[str, Any], label: str) -> np.ndarray:
    return np.asarray(result["arms"][label]["episode_success"], dtype=float)  # (T, S, E)


def pair_comparison(result: dict[str, Any], arm: str, ref: str) -> dict[str, Any]:
    arrays = {arm: arm_array(result, arm), ref: arm_array(result, ref)}
    return compare(arrays, result["noise_scales"], reference=ref, fixed=[x for x in (arm, ref) if x == "expert"])


def capped(result: dict[str, Any], label: str) -> bool:
    """Did a model behind arm `label` stop at its step cap? An arm is a model (the label before any '+', which
    names an execution variant) at each of its training seeds; the scripted expert is not trained."""
    if label == "expert":
        return False
    model = label.split("+")[0]
    seeds = result["arms"][label]["training_seeds"]
    return any(result["training"][f"{model}_s{seed}"]["plateau_step"] is None for seed in seeds)


def switches(result: dict[str, Any], label: str) -> list[float] | None:
    """Mean executed-skill switches per episode at each σ (over seeds and episodes), when recorded."""
    per_seed = result["arms"][label].get("skill_switches") or []
    if not per_seed or any(s is None for s in per_seed):
        return None
    return np.asarray(per_seed, dtype=float).mean(axis=(0, 2)).tolist()


def switch_diagnosis(result: dict[str, Any], labels: list[str]) -> list[str]:
    """Does failing go with skill chattering? Mean executed-skill switches per episode in successful vs failed
    episodes, at each σ, pooled over training seeds."""
    scales = result["noise_scales"]
    lines = ["Skill switches per episode, successful / failed episodes (pooled over training seeds):", "",
             "| arm | " + " | ".join(f"σ={s:g}" for s in scales) + " |", "|---" * (len(scales) + 1) + "|"]  # fmt: skip
    for label in labels:
        per_seed = result["arms"].get(label, {}).get("skill_switches") or []
        if not per_seed or any(s is None for s in per_seed):
            continue
        counts, success = np.asarray(per_seed, float), arm_array(result, label).astype(bool)  # (T, S, E)
        cells = []
        for i in range(len(scales)):
            won, lost = counts[:, i][success[:, i]], counts[:, i][~success[:, i]]
            cells.append(" / ".join(f"{v.mean():.1f}" if v.size else "—" for v in (won, lost)))
        lines.append(f"| `{label}` | " + " | ".join(cells) + " |")
    return [*lines, ""]


def section(result: dict[str, Any], key: str, pairs: list[list[str]]) -> tuple[list[str], list[dict[str, Any]]]:
    title, direction = SECTIONS[key]
    scales = result["noise_scales"]
    lines = [f"## {title}", ""]
    comparisons = [(arm, ref, pair_comparison(result, arm, ref)) for arm, ref in pairs]
    head = "| arm | seeds | " + " | ".join(f"σ={s:g}" for s in scales) + " | AUC | switches/episode |"
    lines += [head, "|---" * (len(scales) + 4) + "|"]
    seen = set()
    for arm, ref, c in comparisons:
        for label in (ref, arm):
            if label in seen:
                continue
            seen.add(label)
            row = c["arms"][label]
            cells = [interval(r["mean"], r["low"], r["high"]) for r in row["rows"]]
            sw = switches(result, label)
            sw_cell = " / ".join(f"{v:.1f}" for v in sw) if sw else "—"
            auc = row["auc"]
            lines.append(
                f"| `{label}` | {row['n_training_seeds']} | " + " | ".join(cells)
                + f" | {interval(auc['mean'], auc['low'], auc['high'])} | {sw_cell} |"
            )  # fmt: skip
    lines += ["", f"Paired differences ({direction}), points, seed-level 95% CIs; in brackets after each σ cell the "
              "pooled McNemar p (Holm-adjusted over the σ grid), a screen only:", ""]  # fmt: skip
    lines += ["| arm | reference | ΔAUC [95% CI] | detectable | verdict | "
              + " | ".join(f"Δσ={s:g} (screen p)" for s in scales) + " |"]  # fmt: skip
    lines += ["|---" * (len(scales) + 5) + "|"]
    out = []
    for arm, ref, c in comparisons:
        d = c["comparisons"][arm]
        cells = [f"{difference(r)} ({r['mcnemar_screen']['p_holm']:.3g})" for r in d["success"]]
        is_capped = capped(result, arm) or capped(result, ref)
        lines.append(f"| `{arm}` | `{ref}` | {difference(d['auc'])} | {detectable(d['auc'])} | "
                     f"**{verdict_of(d['auc'], is_capped)}** | " + " | ".join(cells) + " |")  # fmt: skip
        out.append({"section": key, "arm": arm, "reference": ref, "capped": is_capped, "comparison": c})
    lines.append("")
    if key in ("execution", "heads_dart"):
        lines += switch_diagnosis(result, list(dict.fromkeys(label for pair in pairs for label in pair)))
    return lines, out


def target_lines(result: dict[str, Any], comparisons: list[dict[str, Any]]) -> list[str]:
    """The issue's targets on the DART-trained heads (and 25% data), computed from the comparisons."""

    def find(section_key: str, ref_head: str) -> dict[str, Any] | None:
        for c in comparisons:
            if c["section"] == section_key and c["reference"].startswith(ref_head):
                return c
        return None

    lines = []
    lfb = next((c for c in comparisons if c["section"] == "heads_dart"), None)
    if lfb:
        arm = lfb["arm"]
        row = lfb["comparison"]["arms"][arm]
        s0 = row["rows"][0]["mean"]
        lines.append(f"- LatentFB success at σ=0 ≥ 95%: {pct(s0)}% → {'met' if s0 >= 0.95 else 'NOT met'}")
        auc = row["auc"]["mean"]
        lines.append(f"- a stretch goal, LatentFB AUC ≥ 90%: {pct(auc)}% → {'met' if auc >= 0.9 else 'NOT met'}")
    for ref, need, name in (("mdn_dart", 0.08, "MDN"), ("bc_dart", 0.08, "BC"), ("mdn_fb_dart", 0.0, "MDN+FB")):
        c = find("heads_dart", ref)
        if c:
            d = c["comparison"]["comparisons"][c["arm"]]["auc"]
            ok = d["difference"] >= need and d["low"] is not None and d["low"] > 0
            told = CAPPED if c["capped"] else "met" if ok else "NOT met"
            lines.append(f"- AUC LatentFB − {name} ≥ +{100 * need:.0f} points with the seed-level CI above 0: "
                         f"{difference(d)} → {told}")  # fmt: skip
    c = find("fractions", "mdn_dart")
    if c:
        d = c["comparison"]["comparisons"][c["arm"]]["auc"]
        ok = d["difference"] >= 0.10 and d["low"] is not None and d["low"] > 0
        told = CAPPED if c["capped"] else "met" if ok else "NOT met"
        lines.append(f"- 25% data, AUC LatentFB − MDN ≥ +10 points: {difference(d)} → {told}")
    return lines


def plot_learning_curves(result: dict[str, Any], path: Path) -> None:
    """Held-out executed-action MSE and held-out loss vs step, every main model (one colour per head)."""
    colours = {"bc": "C0", "mdn": "C1", "mdn_fb": "C2", "latentfb": "C3"}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    done = set()
    for name, t in result["training"].items():
        head = next(h for h in ("mdn_fb", "mdn", "bc", "latentfb") if name.startswith(h + "_"))
        steps = [r["step"] for r in t["curve"]]
        style = "-" if "_dart" in name else ":"
        label = head if head not in done else None
        done.add(head)
        axes[0].plot(steps, [r["val_action_mse"] for r in t["curve"]], style, color=colours[head], alpha=0.6,
                     label=label)  # fmt: skip
        axes[1].plot(steps, [r["val_loss"] for r in t["curve"]], style, color=colours[head], alpha=0.6, label=label)
    axes[0].set(xlabel="step", ylabel="held-out executed-action MSE (normalised)", yscale="log",
                title="Algorithm 1 action vs demo action")  # fmt: skip
    axes[1].set(xlabel="step", ylabel="held-out loss (the head's own objective)", yscale="symlog",
                title="held-out objective")  # fmt: skip
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(title="solid: DART, dotted: clean")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_section(result: dict[str, Any], labels: list[str], path: Path, title: str) -> None:
    scales = result["noise_scales"]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label in labels:
        a = arm_array(result, label)
        ax.plot(scales, 100 * a.mean(axis=(0, 2)), marker="o", label=label, ls="--" if label == "expert" else "-")
    ax.set(xlabel="observation noise σ (× clean-demo std)", ylabel="success (%)", title=title, ylim=(0, 100))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def convergence_lines(result: dict[str, Any]) -> list[str]:
    groups: dict[str, list[dict[str, Any]]] = {}
    for name, t in result["training"].items():
        groups.setdefault(name.rsplit("_s", 1)[0], []).append(t)
    cap = result["preset_config"]["plateau"]["max_steps"]
    lines = [
        "## Convergence (every model trained to its held-out plateau)",
        "",
        f"Criterion: `training.Plateau` {result['preset_config']['plateau']}. Kept weights: best held-out "
        "executed-action error. A model that hit the cap had not plateaued.",
        "",
        "| arm | models | steps run (mean) | plateau reached | kept step (mean) | final held-out action MSE (mean) |",
        "|---|---|---|---|---|---|",
    ]
    for label, ts in sorted(groups.items()):
        reached = sum(t["plateau_step"] is not None for t in ts)
        mse = np.mean([min(r["val_action_mse"] for r in t["curve"]) for t in ts])
        lines.append(
            f"| `{label}` | {len(ts)} | {np.mean([t['steps'] for t in ts]):.0f} | {reached}/{len(ts)}"
            f"{' (cap ' + str(cap) + ')' if reached < len(ts) else ''} | {np.mean([t['kept_step'] for t in ts]):.0f}"
            f" | {mse:.4f} |"
        )  # fmt: skip
    return [*lines, "", "![learning curves](learning_curves.png)", ""]


def rule_default(key: str, head: str, labels: list[str], recorded: str | None) -> str:
    """The default a tuning comparison is judged against: as recorded, or for study.json files written before the
    rule, the first configuration listed (execution: Algorithm 1's, sampled z for latentfb)."""
    if recorded:
        return recorded
    sampled = f"{labels[0]}+sample_latent=True"
    return sampled if key == "chosen_execution" and head == "latentfb" and sampled in labels else labels[0]


def tuning_lines(result: dict[str, Any], key: str, what: str) -> list[str]:
    """Per head and candidate: tuning AUC, gain over the default with its episode-level interval, the resolution,
    the study's choice when it ran, and the tuning rule's choice (recomputed from the tuning outcomes)."""
    lines = [f"| head | {what} | tuning AUC | gain vs default [95% CI] | detectable | when run | rule |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for head, c in result.get(key, {}).items():
        labels = list(c["scores"])
        default = rule_default(key, head, labels, c.get("default"))
        outcomes = {label: np.asarray(result["tuning"][label]["episode_success"], float) for label in labels}
        rule = tuning_rule(outcomes, result["noise_scales"], default, baseline=head != "latentfb")
        for label in labels:
            row = rule["rows"][label]
            gain = "default" if label == default else difference({"difference": row["gain"], **row})
            res = "—" if row["detectable"] is None else f"{100 * row['detectable']:.1f}"
            marks = ["✓" if label == chosen else "" for chosen in (c["label"], rule["chosen"])]
            lines.append(f"| {head} | `{label}` | {pct(row['auc'])} | {gain} | {res} | {marks[0]} | {marks[1]} |")
    return lines


def write_study(result: dict[str, Any], output_dir: Path) -> Path:
    p = result["preset_config"]
    arms = result["arms"]
    any_arm = next(a for label, a in arms.items() if label != "expert")
    noise = any_arm.get("noise", {})
    lines = [
        "# FetchPush study: why LatentFB trails, and what changes that",
        "",
        *header(result, "study.json"),
        f"- data: {p['n_demos']} scripted-expert episodes attempted per dataset (seeds 0…); kept: "
        f"{result['n_train_episodes']}; DART execution noise {p['dart_noise']}; the last {p['val_fraction']:.0%} "
        "of each dataset's episodes are held out for the plateau criterion",
        f"- tuning: {len(next(iter(p['tuning'].values())))} configurations per head (the same budget for every "
        f"head), training seed 0, DART demos, {p['tune_episodes']} episodes per σ on TUNING seeds "
        f"{result['tuning_seed']}…; chosen by AUC",
        f"- evaluation: {p['eval_episodes']} episodes per σ on EVAL seeds {result['eval_seed']}… (never used for a "
        f"decision), the same for every arm, σ and training seed; training seeds {tuple(p['seeds'])} (clean-demo arms: "
        f"the first {p.get('clean_seeds') or len(p['seeds'])}; the ELBO-weights arm: the first only); batch "
        f"{p['batch_size']}",
        f"- noise: observation noise std = σ × the per-dimension std of `{noise['reference_stats']['source']}` for "
        f"every arm; perturbed keys {noise['noise_keys']}; unperturbed (std < 1e-8) dims "
        f"{noise['reference_stats']['unperturbed_dims']}; per-episode, per-key streams "
        "(`noise.noise_generator`), independent of the env's reset RNG",
        f"- {NOTE} The 'detectable' column is each comparison's resolution.",
        "",
        "## Tuning (tuning seeds)",
        "",
        "The tuning rule (`paired.tuning_rule`): a baseline head (BC, MDN, MDN+FB) takes its configuration with the "
        "best tuning AUC, a point estimate with no tie rule; LatentFB's default stays unless a candidate's gain has "
        "its interval above 0 (one training seed: the paired episode-level interval; 'detectable' is its "
        "resolution at 80% power, never a threshold). 'when run': what the study chose when it ran (by AUC alone "
        "before any rule, for study.json files without `rule`; later by an earlier rule that asked a gain to "
        "exceed 'detectable'); 'rule': what today's rule chooses from the same outcomes. One tuning seed: "
        "`HEAD_DEFAULTS` follows the 3-seed `--preset=baselines` run instead, once it is complete.",
        "",
        *tuning_lines(result, "chosen", "configuration"),
        "",
        "Execution options, same budget per mixture head (the default: Algorithm 1's execution, sampled z for "
        "LatentFB as Algorithm 1 prints it, argmax skill and the mean action for the others; vs two variants), on "
        "the chosen DART model of training seed 0, tuning seeds:",
        "",
        *tuning_lines(result, "chosen_execution", "execution"),
    ]
    lines += ["", *convergence_lines(result)]
    comparisons: list[dict[str, Any]] = []
    for key, pairs in result["hypotheses"].items():
        if not pairs:
            continue
        sec_lines, sec = section(result, key, pairs)
        lines += sec_lines
        labels = list(dict.fromkeys(label for pair in pairs for label in pair))
        plot_section(result, labels, output_dir / f"{key}.png", SECTIONS[key][0].split(":")[0])
        lines += [f"![{key}]({key}.png)", ""]
        comparisons += sec
    lines += ["## Goals (each computed from the comparisons above)", "", *target_lines(result, comparisons), ""]
    plot_learning_curves(result, output_dir / "learning_curves.png")
    (output_dir / "study_report.json").write_text(json.dumps(comparisons, indent=1))
    path = output_dir / "STUDY.md"
    path.write_text("\n".join(lines))
    return path

"""The segmentation benchmark's report (`benchmarks/segmentation.py`): RESULTS.md and segmentation.png from
results.json alone, so `latentfb-bench --benchmark=segmentation --report_only=true` re-renders it.

Intervals are 95% at the training-seed level (`paired.crossed_interval`) on (training seeds × members) tables: the
members play the episodes' part, so a family-level interval also counts how much the effect varies from member to
member, and seed t of a head on two members are two independent models (the design's estimate stays unbiased
without a shared seed effect). A per-member interval is over that member's seeds alone.
"""

from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from lerobot_latentfb.evaluation.paired import crossed_interval
from lerobot_latentfb.evaluation.paired import verdict as verdict_of_interval
from lerobot_latentfb.provenance import header, reuse_lines
from lerobot_latentfb.reports.intervals import CAPPED, target_verdict

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

NAMES = {"latentfb": "LatentFB", "mdn_fb": "MDN+FB", "mdn": "MDN", "latentfb_paper": "LatentFB paper preset",
         "latentfb_pruned": "LatentFB pruned"}  # fmt: skip
ARI_MARGIN = 0.15  # issue 21: LatentFB's posterior ARI ≥ MDN's + 0.15 over the family, seed-level CI above 0
TWO_SKILL_ARI = 0.9  # issue 21: LatentFB's posterior ARI on the 2-skill system
GOAL_ERROR = 0.10  # issue 21: goal recovery error ≤ 10% of the goals' spread
SKILL_GAP = 1  # issue 21: skills used within ±1 of the truth on every member
Metric = Callable[[dict[str, Any]], float]
CHOICES = [
    "- The held-out demos pick each model's stopping step and kept weights (by the held-out action error, never a "
    "segmentation score) and are also the demos the posterior is scored on, as in the LASA benchmark; the normaliser "
    "stats are LeRobot's over all of a member's episodes (per-dimension mean and std, no labels).",
    "- ARI, NMI and skills used pool every held-out frame of a member (closed loop: every step of its rollouts); a "
    "model is one value, and the training seed is the unit of every interval.",
    "- Goals: only the goals of skills the posterior uses (≥ the skills-used share of the held-out frames) are "
    "candidates, since an unused skill's goal is never pulled toward a state. Observation space, not state space: "
    "for a nonlinear member the true goals are pushed through its known observation map rather than the decoded "
    "goals through an inverse it does not have; the spread is the true goals' in that space.",
    "- The 2-skill system of the goals above is the family's C = 2 member(s) here (`datasets/switching_system.py` "
    "writes no sidecar, so it cannot run in the closed loop).",
    "- Closed-loop truth: LeRobot's rollout returns no `info`, so each step's true skill is the env's `info` of a "
    "replay of the recorded actions from the same reset seed (the plant is deterministic).",
]


def head_of(run: str) -> str:
    """`latentfb_s3` → `latentfb`."""
    return run.rsplit("_s", 1)[0]


def runs(result: dict[str, Any], member: str, head: str) -> list[str]:
    """`head`'s model names on `member`, in training-seed order."""
    return [r for r in result["results"][member] if head_of(r) == head]


def seed_table(result: dict[str, Any], head: str, metric: Metric, members: list[str]) -> np.ndarray:
    """(training seeds, members): row t holds seed t's model of every member."""
    per_member = [[metric(result["results"][m][r]) for r in runs(result, m, head)] for m in members]
    return np.array(per_member, dtype=float).T


def capped(result: dict[str, Any], heads: tuple[str, ...], members: list[str]) -> list[str]:
    """The models of `heads` on `members` that stopped at the step cap (had not plateaued)."""
    return [f"{m}/{r}" for m in members for r, t in result["training"][m].items()
            if head_of(r) in heads and t["plateau_step"] is None]  # fmt: skip


def cell(d: dict[str, Any]) -> str:
    """'mean [low, high]' with three decimals, or '[one seed]'."""
    if d["low"] is None:
        return f"{d['mean']:.3f} [one seed]"
    return f"{d['mean']:.3f} [{d['low']:.3f}, {d['high']:.3f}]"


def interval_of(result: dict[str, Any], head: str, metric: Metric, members: list[str],
                bounds: tuple[float, float] = (-1.0, 1.0)) -> dict[str, Any]:  # fmt: skip
    return crossed_interval(seed_table(result, head, metric, members), bounds=bounds)


def posterior_ari(r: dict[str, Any]) -> float:
    return r["posterior"]["ari"]


METRICS: dict[str, tuple[Metric, tuple[float, float]]] = {  # column → (per-model score, the range it can take)
    "posterior ARI": (posterior_ari, (-1.0, 1.0)),
    "posterior NMI": (lambda r: r["posterior"]["nmi"], (0.0, 1.0)),
    "closed-loop ARI": (lambda r: r["closed_loop"]["ari"], (-1.0, 1.0)),
    "closed-loop NMI": (lambda r: r["closed_loop"]["nmi"], (0.0, 1.0)),
    "skills used − true (posterior)": (lambda r: r["posterior"]["skills_used_gap"], (-np.inf, np.inf)),
    "closed-loop success": (lambda r: r["closed_loop"]["success"], (0.0, 1.0)),
}


def goal_error(r: dict[str, Any]) -> float:
    """Mean over the true goals of the distance to the nearest decoded used-skill goal, ÷ the goals' spread."""
    return r["goals"]["mean"]


def family_table(result: dict[str, Any], members: list[str]) -> list[str]:
    cols = [*METRICS, "goal error ÷ spread"]
    lines = ["| head | models | capped | " + " | ".join(cols) + " |", "|---" * (3 + len(cols)) + "|"]
    for head in result["heads"]:
        n = sum(len(runs(result, m, head)) for m in members)
        cells = [cell(interval_of(result, head, f, members, b)) for f, b in METRICS.values()]
        has_goals = all(result["results"][m][r]["goals"] is not None for m in members for r in runs(result, m, head))
        cells.append(
            cell(interval_of(result, head, goal_error, members, (0.0, np.inf))) if has_goals else "— (no decoder)"
        )
        lines.append(f"| {NAMES[head]} | {n} | {len(capped(result, (head,), members))} | " + " | ".join(cells) + " |")
    return lines


def member_table(result: dict[str, Any], members: list[str]) -> list[str]:
    lines = ["| member | C | D | noise | observed | head | posterior ARI | posterior NMI | closed-loop ARI | skills "
             "used (posterior: seeds' values; true) | goal error ÷ spread | capped |", "|---" * 12 + "|"]  # fmt: skip
    for m in members:
        spec = result["members"][m]["spec"]
        for head in result["heads"]:
            rs = [result["results"][m][r] for r in runs(result, m, head)]
            used = ", ".join(str(r["posterior"]["skills_used"]) for r in rs)
            goals = cell(interval_of(result, head, goal_error, [m], (0.0, np.inf))) if rs[0]["goals"] else "—"
            lines.append(f"| {m} | {spec['n_skills']} | {spec['state_dim']} | {spec['action_noise']:g} | "
                         f"{spec['observed']} | {NAMES[head]} | {cell(interval_of(result, head, posterior_ari, [m]))} "
                         f"| {cell(interval_of(result, head, METRICS['posterior NMI'][0], [m], (0.0, 1.0)))} | "
                         f"{cell(interval_of(result, head, METRICS['closed-loop ARI'][0], [m]))} | {used}; "
                         f"{rs[0]['posterior']['true_skills_used']} | {goals} | "
                         f"{len(capped(result, (head,), [m]))}/{len(rs)} |")  # fmt: skip
    return lines


def arms(result: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Each arm's head and settings over its head's shipped defaults (a result from before the arms: one per head)."""
    return result.get("arms", {h: {"head": h, "settings": {}} for h in result["heads"]})


def paired_verdict(d: dict[str, Any], capped_models: list[str]) -> str:
    """better / worse / no detectable difference of a seed-level difference, or no verdict with capped models."""
    if capped_models:
        return f"{CAPPED} ({len(capped_models)} models): no verdict"
    return verdict_of_interval(d["low"], d["high"])


def targets(result: dict[str, Any], members: list[str]) -> list[str]:
    """The issue's four segmentation targets for every LatentFB arm (the shipped preset, the paper one,
    pruning), each computed from the per-model scores."""
    lines = []
    for arm, spec in arms(result).items():
        if spec["head"] == "latentfb":
            title = f"**{NAMES[arm]}** (settings {spec['settings'] or 'shipped'}):"
            lines += [title, "", *arm_targets(result, arm, members), ""]
    return lines


def arm_targets(result: dict[str, Any], arm: str, members: list[str]) -> list[str]:
    name, lines = NAMES[arm], []
    if "mdn" in result["heads"]:
        d = crossed_interval(seed_table(result, arm, posterior_ari, members),
                             seed_table(result, "mdn", posterior_ari, members), bounds=(-2.0, 2.0))  # fmt: skip
        met = d["mean"] >= ARI_MARGIN and d["low"] is not None and d["low"] > 0
        lines.append(f"- {name} posterior ARI − MDN's over the family ≥ {ARI_MARGIN}, seed-level CI above 0: "
                     f"{cell(d)} → {target_verdict(met, capped(result, (arm, 'mdn'), members))}")  # fmt: skip
    two = [m for m in members if result["members"][m]["spec"]["n_skills"] == 2]
    if two:
        d = interval_of(result, arm, posterior_ari, two)
        lines.append(f"- {name} posterior ARI on the 2-skill system ({', '.join(two)}) ≥ {TWO_SKILL_ARI}: {cell(d)} "
                     f"→ {target_verdict(d['mean'] >= TWO_SKILL_ARI, capped(result, (arm,), two))}")  # fmt: skip
    d = interval_of(result, arm, goal_error, members, (0.0, np.inf))
    met = d["mean"] <= GOAL_ERROR
    lines.append(f"- {name} goal recovery error ≤ {GOAL_ERROR:.0%} of the goals' spread (mean over true goals, "
                 f"members and seeds): {cell(d)} → {target_verdict(met, capped(result, (arm,), members))}")  # fmt: skip
    gaps = {m: [result["results"][m][r]["posterior"]["skills_used_gap"] for r in runs(result, m, arm)]
            for m in members}  # fmt: skip
    means = {m: float(np.mean(g)) for m, g in gaps.items()}
    worst = max(means, key=lambda m: abs(means[m]))
    met = abs(means[worst]) <= SKILL_GAP
    lines.append(f"- {name} skills used within ±{SKILL_GAP} of the truth on every member (seed mean of the "
                 f"posterior's skills used − the true count): {', '.join(f'{m} {g:+.1f}' for m, g in means.items())}; "
                 f"worst {worst} → {target_verdict(met, capped(result, (arm,), members))}")  # fmt: skip
    if arm != "latentfb" and "latentfb" in result["heads"]:  # an option against the shipped LatentFB
        d = crossed_interval(seed_table(result, arm, posterior_ari, members),
                             seed_table(result, "latentfb", posterior_ari, members), bounds=(-2.0, 2.0))  # fmt: skip
        lines.append(f"- {name} posterior ARI − shipped LatentFB's over the family (not a goal): {cell(d)} → "
                     f"{paired_verdict(d, capped(result, (arm, 'latentfb'), members))}")  # fmt: skip
    exact = [g == 0 for g in sum(gaps.values(), [])]
    lines.append(
        f"- {name} recovers the true count exactly (skills used = true count) in {sum(exact)} of "
        f"{len(exact)} models (members × seeds)"
    )
    return lines


def training_lines(result: dict[str, Any], members: list[str]) -> list[str]:
    p = result["preset_config"]["plateau"]
    lines = [f"Plateau: held-out evaluation every {p['eval_every']} steps, stop after {p['patience']} without a "
             f"{p['rel_tol']:.0%} improvement of the held-out loss or action error, from {p['min_steps']} steps, cap "
             f"{p['max_steps']}; the weights with the best held-out action error are kept.", "",
             "| head | steps (min / median / max) | kept step (median) | stopped at the cap |",
             "|---|---|---|---|"]  # fmt: skip
    for head in result["heads"]:
        logs = [result["training"][m][r] for m in members for r in runs(result, m, head)]
        steps = [t["steps"] for t in logs]
        lines.append(f"| {NAMES[head]} | {min(steps)} / {int(np.median(steps))} / {max(steps)} | "
                     f"{int(np.median([t['kept_step'] for t in logs]))} | "
                     f"{len(capped(result, (head,), members))}/{len(logs)} |")  # fmt: skip
    return lines


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    output_dir.mkdir(parents=True, exist_ok=True)
    p, members = result["preset_config"], list(result["members"])
    split = next(iter(result["members"].values()))["split"]
    lines = [
        "# Segmentation benchmark: do the learned skills mean something?",
        "",
        *header(result),
        *reuse_lines(result),
        "",
        f"Data: {len(members)} members of the switching family (`datasets/switching_family.py`: C skills, each a "
        "linear feedback law toward its goal, switched by a rule on the state), each a LeRobotDataset with the "
        f"per-frame truth; episodes {split['train'][0]}–{split['train'][-1]} train, {split['held_out'][0]}–"
        f"{split['held_out'][-1]} are held out (the plateau's and the posterior's). Heads "
        f"{', '.join(NAMES[h] for h in result['heads'])} "
        f"at their shipped defaults (HEAD_DEFAULTS; an arm's settings over them: "
        f"{ {a: spec['settings'] for a, spec in arms(result).items() if spec['settings']} or 'none' }), all with "
        f"{p['n_skills']} skills, batch {p['batch_size']}, "
        f"training seeds {p['seeds']}. Posterior: argmax q(δ|z,u) on the held-out frames. Closed loop: "
        f"`--env.type=switching` through the project's rollout loop, the head's shipped execution, "
        f"{p['closed_loop_episodes']} episodes per model from the demos' start region (seeds "
        f"{result['episode_seed']} …), "
        "the executed argmax p(δ|z) against the rule on the visited true states. ARI: adjusted Rand index (1 = the "
        "true segmentation under any names, 0 = chance); NMI: normalised mutual information. Skills used: labels "
        f"holding ≥ {result['min_skill_fraction']:.0%} of the frames. Goal error: each true goal's distance to the "
        "nearest decoded goal of a used skill, in observation space (the true goals pushed through the member's "
        "observation map where it is nonlinear), ÷ the true goals' mean pairwise distance there.",
        "",
        "## Heads over the family",
        "",
        "Mean over members and seeds [95% CI at the training-seed level].",
        "",
        *family_table(result, members),
        "",
        "## Goals (each computed from the per-model scores)",
        "",
        *targets(result, members),
        "",
        "## Per member",
        "",
        *member_table(result, members),
        "",
        "## Training",
        "",
        *training_lines(result, members),
        "",
        "![held-out trajectories coloured by true and by inferred skill](segmentation.png)",
        "",
        "## Choices and shortfalls",
        "",
        *CHOICES,
        "",
    ]
    plot(result, output_dir / "segmentation.png")
    path = output_dir / "RESULTS.md"
    path.write_text("\n".join(lines))
    return path


def plot(result: dict[str, Any], path: Path) -> None:
    """The figure member's held-out trajectories (x_0, x_1) coloured by the true skill and by each figure run's
    posterior skill; true goals as stars, the run's decoded used-skill goals as crosses. Inferred label names are
    arbitrary (ARI ignores them), so their colours need not match the true ones."""
    figure = result["figure"]
    panels = [("true skill", figure["true"], None), *((f"{NAMES[head_of(r)]} seed {r.rsplit('_s', 1)[1]}, posterior",
              run["skills"], run["goals"]) for r, run in figure["runs"].items())]  # fmt: skip
    goals = np.asarray(result["members"][figure["member"]]["goals"])
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4), sharex=True, sharey=True, squeeze=False)
    for ax, (title, labels, learned) in zip(axes[0], panels, strict=True):
        for states, skill in zip(figure["states"], labels, strict=True):
            x = np.asarray(states)
            ax.plot(x[:, 0], x[:, 1], color="0.8", lw=0.8, zorder=1)
            ax.scatter(x[:, 0], x[:, 1], c=np.asarray(skill) % 10, cmap="tab10", vmin=0, vmax=9, s=8, zorder=2)
        ax.scatter(goals[:, 0], goals[:, 1], marker="*", s=220, c="k", zorder=3, label="true goals")
        if learned is not None:
            g = np.asarray(learned)
            ax.scatter(g[:, 0], g[:, 1], marker="x", s=120, c="r", zorder=4, label="decoded goals (used skills)")
        ax.set(title=title, xlabel="x0")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("x1")
    for ax in axes[0]:
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"{figure['member']}: held-out demos", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

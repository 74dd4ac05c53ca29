"""`latentfb-skills` report: skill statistics of a policy over a dataset as skills.json, skills.md and PNGs.

The statistics are those of §IV-A.3 / Table III (per episode and per task), the transition matrix, the
skill usage per task and the Appendix C topic table; see `skill_stats` for the definitions.
"""

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation import skill_stats as ss
from lerobot_latentfb.evaluation.latents import EpisodeLatents
from lerobot_latentfb.reports import skill_plots

EPISODE_STATS = {
    "skills_used": ss.skills_used,
    "skill_duration": ss.skill_duration,
    "stay_fraction": ss.stay_fraction,
    "transition_fraction": ss.transition_fraction,
}


FETCH_PUSH_DIM = 28  # FetchPush observation (25) ⊕ desired goal (3): gripper xyz at 0:3, block xyz at 3:6


def trajectory_views(names: Sequence[str], xy_dims: Sequence[int] | None) -> list[tuple[str, int, int]]:
    """(title, x dim, y dim) panels of the observation vector for the trajectory figure.

    Given `xy_dims` (flat pairs, e.g. [0, 1, 3, 4]) those pairs; else FetchPush's gripper and block xy
    (found by the dataset names grip_pos_* / block_pos_*, or by the 28-d layout: [0:2] and [3:5]); else
    the xy of 2-D / 3-D position states (the writing task); else none.
    """
    dim = len(names)
    if xy_dims is not None:
        if len(xy_dims) % 2 or not xy_dims or not all(0 <= d < dim for d in xy_dims):
            raise LatentFBError(
                "xy_dims",
                f"pairs of observation dims in [0, {dim})",
                repr(list(xy_dims)),
                "pass e.g. --xy_dims='[0,1]' (x dim, y dim, ...)",
            )
        pairs = list(zip(xy_dims[::2], xy_dims[1::2], strict=True))
        return [(f"{names[i]} vs {names[j]}", i, j) for i, j in pairs]
    position = {n: i for i, n in enumerate(names)}
    if all(n in position for n in ("grip_pos_x", "grip_pos_y", "block_pos_x", "block_pos_y")):
        return [
            ("gripper xy", position["grip_pos_x"], position["grip_pos_y"]),
            ("block xy", position["block_pos_x"], position["block_pos_y"]),
        ]
    if dim == FETCH_PUSH_DIM:
        return [("gripper xy (dims 0, 1)", 0, 1), ("block xy (dims 3, 4)", 3, 4)]
    if dim in (2, 3):
        return [("position xy", 0, 1)]
    return []


def episode_row(e: EpisodeLatents) -> dict:
    """Per-episode statistics and the skill sequence as runs [[skill, length], ...]."""
    lengths = ss.run_lengths(e.skills)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    runs = [[int(e.skills[s]), int(n)] for s, n in zip(starts, lengths, strict=True)]
    row = {"episode_index": e.episode_index, "task": e.task, "length": len(e.skills)}
    row.update({name: fn(e.skills) for name, fn in EPISODE_STATS.items()})
    return {**row, "runs": runs}


def skill_summary(episodes: Sequence[EpisodeLatents], n_skills: int, n_words: int = 5) -> dict:
    """All statistics as a JSON-ready dict (see the module docstring)."""
    sequences = ss.check_sequences([e.skills for e in episodes], n_skills)
    rows = [episode_row(e) for e in episodes]
    tasks, usage = ss.usage_by_task(sequences, [e.task for e in episodes], n_skills)
    per_task = {}
    for k, task in enumerate(tasks):
        task_rows = [r for r in rows if r["task"] == task]
        per_task[task] = {
            "n_episodes": len(task_rows),
            "skills_used_in_task": int((usage[k] > 0).sum()),
            **{name: ss.mean_over_episodes([r[name] for r in task_rows])[0] for name in EPISODE_STATS},
            "usage": usage[k].tolist(),
        }
    counts, probabilities = ss.transition_matrix(sequences, n_skills)
    return {
        "n_skills": n_skills,
        "n_episodes": len(episodes),
        "n_steps": int(sum(len(s) for s in sequences)),
        "skills_used_overall": [int(c) for c in np.flatnonzero(usage.sum(0))],
        "per_episode_mean_std": {name: ss.mean_over_episodes([r[name] for r in rows]) for name in EPISODE_STATS},
        "per_task_mean_std": {
            name: ss.mean_over_episodes([t[name] for t in per_task.values()])
            for name in ("skills_used_in_task", *EPISODE_STATS)
        },
        "per_task": per_task,
        "usage_overall": usage.sum(0).tolist(),
        "transition_counts": counts.tolist(),
        "transition_probabilities": probabilities.tolist(),
        "topics": {str(c): words for c, words in ss.topic_table(tasks, usage, n_words).items()},
        "per_episode": rows,
    }


def pm(pair: Sequence[float]) -> str:
    return f"{pair[0]:.3f} ± {pair[1]:.3f}"


def skills_markdown(summary: dict, header: dict[str, str], figures: dict[str, Path]) -> str:
    """The report as Markdown: Table III-style summary, per-task table, topics, transitions, figures."""
    lines = ["# Skill analysis", ""]
    lines += [f"- {key}: `{value}`" for key, value in header.items()]
    lines += [
        f"- {summary['n_episodes']} episodes, {summary['n_steps']} steps; skills used: "
        f"{summary['skills_used_overall']} of C = {summary['n_skills']}",
        "",
        "## Skill transitions (Table III)",
        "",
        "skill duration = mean over episodes of (mean run length / episode length) = mean of 1/R; "
        "stay fraction = 1 − transition fraction (the quantity Table III's durations match); "
        "transition fraction = share of steps t ≥ 1 with c_t ≠ c_{t−1}. Mean ± std.",
        "",
        "| statistic | per episode | per task |",
        "|---|---|---|",
        f"| skills used | {pm(summary['per_episode_mean_std']['skills_used'])} | "
        f"{pm(summary['per_task_mean_std']['skills_used_in_task'])} (union over the task's episodes) |",
    ]
    for name in ("skill_duration", "stay_fraction", "transition_fraction"):
        lines.append(
            f"| {name.replace('_', ' ')} | {pm(summary['per_episode_mean_std'][name])} | "
            f"{pm(summary['per_task_mean_std'][name])} |"
        )
    lines += ["", "## Per task", "", "| task | episodes | skills used | duration | transition fraction |"]
    lines.append("|---|---|---|---|---|")
    for task, t in summary["per_task"].items():
        lines.append(
            f"| {task} | {t['n_episodes']} | {t['skills_used_in_task']} | {t['skill_duration']:.3f} | "
            f"{t['transition_fraction']:.3f} |"
        )
    lines += [
        "",
        "## Skill interpretation (Appendix C topic table)",
        "",
        "| skill | steps | top task words |",
    ]
    lines.append("|---|---|---|")
    for c, words in summary["topics"].items():
        lines.append(f"| {c} | {summary['usage_overall'][int(c)]} | {', '.join(words)} |")
    used = summary["skills_used_overall"]
    probabilities = np.asarray(summary["transition_probabilities"])
    lines += ["", "## Transition probabilities p(c_t = j | c_{t−1} = i), used skills", ""]
    lines.append("| i \\ j | " + " | ".join(str(j) for j in used) + " |")
    lines.append("|---" * (len(used) + 1) + "|")
    for i in used:
        lines.append(f"| {i} | " + " | ".join(f"{probabilities[i, j]:.2f}" for j in used) + " |")
    lines += ["", "## Figures", ""]
    lines += [f"- {name}: ![{name}]({path.name})" for name, path in figures.items()]
    return "\n".join(lines) + "\n"


def write_skill_report(
    episodes: Sequence[EpisodeLatents],
    n_skills: int,
    goals: np.ndarray,
    output_dir: Path,
    views: Sequence[tuple[str, int, int]],
    header: dict[str, str],
    max_plot_episodes: int = 12,
    n_words: int = 5,
) -> dict[str, Path]:
    """Write skills.json, skills.md and the PNGs into `output_dir`; returns their paths by name."""
    output_dir.mkdir(parents=True, exist_ok=True)
    summary = skill_summary(episodes, n_skills, n_words)
    shown = list(episodes[:max_plot_episodes])
    figures = {
        "timeline": skill_plots.plot_timeline(shown, n_skills, output_dir / "skills_timeline.png"),
        "latent_pca": skill_plots.plot_latent_pca(episodes, goals, n_skills, output_dir / "skills_latent_pca.png"),
        "transitions": skill_plots.plot_transition_matrix(
            np.asarray(summary["transition_probabilities"]),
            summary["skills_used_overall"],
            output_dir / "skills_transitions.png",
        ),
    }
    if views:
        figures["trajectories"] = skill_plots.plot_trajectories(
            episodes, views, n_skills, output_dir / "skills_trajectories.png", max_plot_episodes
        )
    paths = {"json": output_dir / "skills.json", "md": output_dir / "skills.md", **figures}
    paths["json"].write_text(json.dumps({"header": header, **summary}, indent=2))
    paths["md"].write_text(skills_markdown(summary, header, figures))
    return paths

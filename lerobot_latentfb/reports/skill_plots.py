"""Figures of the learned skills: a skill timeline per episode (Fig. 5 style), latent states in a 2-D PCA
with the goals g_c, trajectories coloured by the active skill (Appendix C) and the transition matrix.

Every function writes one PNG and returns its path. Figures are built with matplotlib's object API
(`matplotlib.figure.Figure`, rendered by the Agg canvas), never pyplot, so no display or global backend
is involved. One colour per skill index, the same in every figure.
"""

from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from lerobot_latentfb.evaluation.latents import EpisodeLatents


def skill_colors(n_skills: int) -> np.ndarray:
    """(C, 4) RGBA: tab10 / tab20 for up to 10 / 20 skills, evenly spaced hues beyond."""
    if n_skills <= 10:
        return matplotlib.colormaps["tab10"](np.arange(n_skills))
    if n_skills <= 20:
        return matplotlib.colormaps["tab20"](np.arange(n_skills))
    return matplotlib.colormaps["hsv"](np.linspace(0, 1, n_skills, endpoint=False))


def save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return path


def skill_legend(ax: Axes, skills: Sequence[int], colors: np.ndarray) -> None:
    handles = [Line2D([], [], color=colors[c], marker="s", ls="", label=f"skill {c}") for c in skills]
    ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small", frameon=False)


def plot_timeline(episodes: Sequence[EpisodeLatents], n_skills: int, path: Path) -> Path:
    """One row per episode, one cell per time step, coloured by the active skill."""
    length = max(len(e.skills) for e in episodes)
    grid = np.full((len(episodes), length), np.nan)
    for row, e in enumerate(episodes):
        grid[row, : len(e.skills)] = e.skills
    colors = skill_colors(n_skills)
    fig = Figure(figsize=(9, 0.35 * len(episodes) + 1.2))
    ax = fig.subplots()
    cmap = ListedColormap(colors)
    ax.imshow(grid, aspect="auto", interpolation="nearest", cmap=cmap, vmin=-0.5, vmax=n_skills - 0.5)
    ax.set_yticks(range(len(episodes)), [f"ep {e.episode_index}: {e.task[:30]}" for e in episodes])
    ax.set_xlabel("time step")
    ax.set_title("Active skill per time step")
    skill_legend(ax, sorted({int(c) for e in episodes for c in np.unique(e.skills)}), colors)
    return save(fig, path)


def pca_projection(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean (S,), the top-2 principal axes (2, S) (zero-padded when S < 2) and explained variance ratios."""
    mean = z.mean(0)
    _, singular, axes = np.linalg.svd(z - mean, full_matrices=False)
    components = np.zeros((2, z.shape[1]))
    components[: min(2, len(axes))] = axes[:2]
    var = singular**2
    ratio = np.zeros(2)
    ratio[: min(2, len(var))] = (var / var.sum())[:2] if var.sum() > 0 else 0.0
    return mean, components, ratio


def plot_latent_pca(episodes: Sequence[EpisodeLatents], goals: np.ndarray, n_skills: int, path: Path) -> Path:
    """Latent states z_t of all steps in their first two principal components, coloured by skill; each
    used skill's goal g_c projected with the same axes and marked with a star."""
    z = np.concatenate([e.z for e in episodes])
    skills = np.concatenate([e.skills for e in episodes])
    mean, components, ratio = pca_projection(z)
    points, goal_points = (z - mean) @ components.T, (goals - mean) @ components.T
    colors = skill_colors(n_skills)
    used = sorted(int(c) for c in np.unique(skills))
    fig = Figure(figsize=(7, 6))
    ax = fig.subplots()
    ax.scatter(points[:, 0], points[:, 1], c=colors[skills], s=6, alpha=0.6, linewidths=0)
    for c in used:
        ax.scatter(*goal_points[c], marker="*", s=260, color=colors[c], edgecolors="black", zorder=3)
        ax.annotate(f"g{c}", goal_points[c], xytext=(6, 6), textcoords="offset points", fontsize="small")
    ax.set_xlabel(f"PC 1 ({100 * ratio[0]:.0f}% of latent variance)")
    ax.set_ylabel(f"PC 2 ({100 * ratio[1]:.0f}%)")
    ax.set_title("Latent states by active skill; ★ = skill goals g_c")
    skill_legend(ax, used, colors)
    return save(fig, path)


def plot_trajectories(
    episodes: Sequence[EpisodeLatents],
    views: Sequence[tuple[str, int, int]],
    n_skills: int,
    path: Path,
    max_episodes: int = 12,
    max_tasks: int = 8,
) -> Path:
    """One row per view (title, x dim, y dim) of the raw observation vector and one column per task (the
    first `max_tasks`), `max_episodes` episodes shared among them; every segment t → t+1 is coloured by
    the skill active at t and a dot marks the start."""
    colors = skill_colors(n_skills)
    tasks = list(dict.fromkeys(e.task for e in episodes))[:max_tasks]
    per_task = max(1, max_episodes // len(tasks))
    fig = Figure(figsize=(3.2 * len(tasks) + 1.5, 3.2 * len(views) + 0.5), layout="constrained")
    axes = fig.subplots(len(views), len(tasks), squeeze=False)
    shown = [e for task in tasks for e in [e for e in episodes if e.task == task][:per_task]]
    for row, (label, i, j) in enumerate(views):
        for col, task in enumerate(tasks):
            ax = axes[row, col]
            for e in (e for e in shown if e.task == task):
                xy = e.states[:, [i, j]]
                segments = np.stack([xy[:-1], xy[1:]], axis=1)
                ax.add_collection(LineCollection(segments, colors=colors[e.skills[:-1]], linewidths=1.5))
                ax.plot(*xy[0], "o", color="black", ms=3)
            ax.autoscale()
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"{task[:40]}\n{label}", fontsize="small")
    skill_legend(axes[0, -1], sorted({int(c) for e in shown for c in np.unique(e.skills)}), colors)
    fig.suptitle("Trajectories coloured by active skill")
    return save(fig, path)


def plot_transition_matrix(probabilities: np.ndarray, used: Sequence[int], path: Path) -> Path:
    """Row-normalised skill transition matrix P[i, j] = p(c_t = j | c_{t−1} = i) over the used skills."""
    sub = probabilities[np.ix_(used, used)]
    fig = Figure(figsize=(1.5 + 0.45 * len(used), 1 + 0.45 * len(used)))
    ax = fig.subplots()
    image = ax.imshow(sub, vmin=0, vmax=1, cmap="viridis")
    ax.set_xticks(range(len(used)), used)
    ax.set_yticks(range(len(used)), used)
    ax.set_xlabel("skill at t")
    ax.set_ylabel("skill at t − 1")
    fig.colorbar(image, ax=ax, fraction=0.046)
    ax.set_title("Skill transitions")
    return save(fig, path)

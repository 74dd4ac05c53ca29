"""Skill-transition statistics of §IV-A.3 ("Skill Transitions"), Table III and the Appendix C topic table.

Pure functions on integer skill sequences: one 1-D array of skill indices (one per time step) per
episode. Nothing here knows about policies or datasets.
"""

import re
from collections.abc import Sequence

import numpy as np

from lerobot_latentfb.errors import LatentFBError

# Left out of the topic table's words (the paper's Appendix C table has none of them).
STOP_WORDS = frozenset(
    {"a", "an", "the", "of", "on", "in", "into", "onto", "to", "and", "or", "at", "with", "from", "it", "is"}
)


def check_sequences(sequences: Sequence[np.ndarray], n_skills: int | None = None) -> list[np.ndarray]:
    """Each sequence as a 1-D int64 array; raises a LatentFBError for an empty list, an empty or
    non-1-D sequence, non-integer values, or a skill index outside [0, n_skills)."""
    if len(sequences) == 0:
        raise LatentFBError("skills", "at least one episode", "no sequences", "pass one array per episode")
    checked = []
    for i, seq in enumerate(sequences):
        arr = np.asarray(seq)
        if arr.ndim != 1 or arr.size == 0:
            raise LatentFBError(
                f"skills[{i}]", "a non-empty 1-D array of skill indices", f"shape {arr.shape}", "pass (T,)"
            )
        if not np.issubdtype(arr.dtype, np.integer):
            raise LatentFBError(
                f"skills[{i}]", "integer skill indices", f"dtype {arr.dtype}", "pass argmax skill indices"
            )
        high = n_skills if n_skills is not None else np.iinfo(np.int64).max
        if arr.min() < 0 or arr.max() >= high:
            raise LatentFBError(
                f"skills[{i}]",
                f"indices in [0, {n_skills})",
                f"values in [{arr.min()}, {arr.max()}]",
                "pass n_skills = the policy's number of skills C",
            )
        checked.append(arr.astype(np.int64))
    return checked


def run_lengths(seq: np.ndarray) -> np.ndarray:
    """Lengths of the maximal runs of one skill: [0, 0, 1, 1, 1, 0] → [2, 3, 1]."""
    change = np.flatnonzero(seq[1:] != seq[:-1]) + 1
    bounds = np.concatenate([[0], change, [len(seq)]])
    return np.diff(bounds)


def skills_used(seq: np.ndarray) -> int:
    """Number of distinct skills in one episode (Table III, "number of used skills")."""
    return len(np.unique(seq))


def skill_duration(seq: np.ndarray) -> float:
    """Skill duration of one episode: mean run length / episode length (§IV-A.3).

    The paper defines it as "the average fraction of time steps spent consecutively executing a given
    skill": for an episode of T steps split into R maximal single-skill runs of lengths ℓ_1..ℓ_R,

        duration = (1/R) Σ_r ℓ_r / T = 1 / R,

    which is 1 for an episode that never switches. The dataset value is the mean over episodes
    (`mean_over_episodes`).

    Note: Table III's numbers (duration 0.88 / 0.75 with transition fraction 0.12 / 0.25, equal stds)
    fit `stay_fraction` = 1 − transition fraction, not 1/R (which would be ≈ 0.02 for 25% switching
    over ~200 steps); both are reported.
    """
    return float(run_lengths(seq).mean() / len(seq))


def stay_fraction(seq: np.ndarray) -> float:
    """Fraction of the steps t = 1..T−1 with skill_t = skill_{t−1}, i.e. 1 − `transition_fraction`."""
    return 1.0 - transition_fraction(seq)


def transition_fraction(seq: np.ndarray) -> float:
    """Fraction of the steps t = 1..T−1 with skill_t ≠ skill_{t−1} (Table III); 0 for T = 1."""
    if len(seq) < 2:
        return 0.0
    return float(np.mean(seq[1:] != seq[:-1]))


def mean_over_episodes(values: Sequence[float]) -> tuple[float, float]:
    """(mean, population std) of per-episode (or per-task) values, as the paper's "x ± y"."""
    arr = np.asarray(values, dtype=float)
    return float(arr.mean()), float(arr.std())


def transition_matrix(sequences: Sequence[np.ndarray], n_skills: int) -> tuple[np.ndarray, np.ndarray]:
    """C×C transition counts N[i, j] = #{(episode, t ≥ 1): skill_{t−1} = i, skill_t = j}, self-transitions
    included, and the row-normalised matrix P[i, j] = N[i, j] / Σ_j N[i, j] (an all-zero row for a skill
    that is never followed by a step)."""
    counts = np.zeros((n_skills, n_skills), dtype=np.int64)
    for seq in check_sequences(sequences, n_skills):
        np.add.at(counts, (seq[:-1], seq[1:]), 1)
    rows = counts.sum(1, keepdims=True)
    return counts, np.divide(counts, rows, out=np.zeros(counts.shape), where=rows > 0)


def usage_by_task(sequences: Sequence[np.ndarray], tasks: Sequence[str], n_skills: int) -> tuple[list[str], np.ndarray]:
    """Skill usage per task: the sorted distinct tasks and U (n_tasks, C), U[k, c] = number of steps of
    the episodes of task k spent in skill c."""
    sequences = check_sequences(sequences, n_skills)
    if len(tasks) != len(sequences):
        raise LatentFBError(
            "tasks", f"one task per episode ({len(sequences)})", f"{len(tasks)} tasks", "pass episode tasks"
        )
    names = sorted(set(tasks))
    usage = np.zeros((len(names), n_skills), dtype=np.int64)
    for seq, task in zip(sequences, tasks, strict=True):
        usage[names.index(task)] += np.bincount(seq, minlength=n_skills)
    return names, usage


def task_words(task: str) -> list[str]:
    """Distinct lower-case words of a task description, stop words removed; a one-word description
    (e.g. the letter "a" of the writing task) is kept as it is."""
    words = re.findall(r"[a-z0-9]+", task.lower())
    if len(words) <= 1:
        return words
    return sorted({w for w in words if w not in STOP_WORDS})


def topic_table(tasks: Sequence[str], usage: np.ndarray, n_words: int = 5) -> dict[int, list[str]]:
    """For each used skill c, the `n_words` words of the task descriptions in which c is most used
    (the Appendix C "skill interpretation" table).

    The share of task k's steps spent in skill c is r[k, c] = U[k, c] / Σ_c' U[k, c']; a word w scores
    score_c(w) = Σ_{k: w ∈ task k} r[k, c] and the top words are listed, highest first (ties
    alphabetically). This is a deterministic bag-of-words stand-in for the paper's topic modelling.
    """
    totals = usage.sum(1, keepdims=True)
    share = np.divide(usage, totals, out=np.zeros(usage.shape), where=totals > 0)
    words = [task_words(t) for t in tasks]
    table = {}
    for c in np.flatnonzero(usage.sum(0) > 0):
        score: dict[str, float] = {}
        for k, ws in enumerate(words):
            for w in ws:
                score[w] = score.get(w, 0.0) + share[k, c]
        ranked = sorted((w for w in score if score[w] > 0), key=lambda w: (-score[w], w))
        table[int(c)] = ranked[:n_words]
    return table

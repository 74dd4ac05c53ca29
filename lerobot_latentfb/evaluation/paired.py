"""Paired statistics for comparing policies evaluated on the same episode seeds, at the training-seed level.

An "arm" is one policy configuration. Its outcomes are a binary array `success[t, s, e]`: training seed t
(T models trained with different seeds), noise scale s (the σ grid, length S) and episode e (E episode
seeds). Every arm, every σ and every training seed is run on the SAME E episode seeds, so the episodes' common
difficulty (easy vs hard initial states) cancels in a difference between arms: the paired design.

The unit of replication is the training seed. A user trains one model; what they get varies from seed to seed
more than from episode to episode. The interval of a mean (one arm) or of a difference (two arms) therefore comes
from the crossed seeds × episodes design (`crossed_interval`):

    Var(mean) = S²_seeds / T + S²_episodes / E − MS_residual / (T·E)

per arm: the spread of the per-seed means, the spread of the per-episode means, and the correction for the
residual both contain (two-way random-effects ANOVA of a T × E table with one outcome per cell). For a
difference B − A the episode term is the spread of the per-episode DIFFERENCES (the pairing), and the two arms'
seed terms add (seed t of A and seed t of B are independent models that share only the episode seeds, so
pairing them by index would be arbitrary). The interval is mean ± t_{df, 1−α/2}·sqrt(Var) with
Satterthwaite's df, which is about T − 1 when the seeds dominate: a t with 2 degrees of freedom at T = 3, not a
normal quantile.

Why this and not the alternatives (measured by simulation in tests/test_paired_coverage.py):
- the hierarchical bootstrap used before resamples T = 3 models, which shrinks the seed variance by (T − 1)/T
  and takes normal-like quantiles: its 95% interval of a difference covers the truth in well under 93% of
  simulated studies at T = 3;
- a t-interval over the per-seed means alone ignores that all seeds share one episode set: it covers a
  difference (where the episode set cancels) but not an arm's own mean when episodes vary in difficulty.

An arm with one trained seed has no seed-level interval (low = high = None) and its comparisons no verdict.
An arm named in `fixed` (a scripted expert: not trained, so no training-seed variance) enters with its episode
term only. The pooled McNemar test over seed pairs treats all T·E episode pairs as independent; it is kept as a
SCREEN (`mcnemar_screen`), never a verdict.

Pure numpy functions on such arrays; nothing here knows about policies or environments. `compare` puts
them together into one JSON-serialisable dict.
"""

import math
from collections.abc import Collection, Mapping, Sequence

import numpy as np

from lerobot_latentfb.errors import LatentFBError

NO_DIFFERENCE = "no detectable difference"
NO_INTERVAL = "none: one training seed (a seed-level interval needs ≥ 2)"


def check_scales(scales: Sequence[float]) -> np.ndarray:
    """The σ grid as a 1-D float64 array; at least two values, strictly increasing (as `stats.robustness_auc`)."""
    x = np.asarray(scales, dtype=np.float64)
    if x.ndim != 1 or x.size < 2:
        raise LatentFBError("scales", "a 1-D list of at least two noise scales", f"shape {x.shape}", "pass the σ grid")
    if not np.all(np.diff(x) > 0):
        raise LatentFBError("scales", "strictly increasing noise scales", f"{x.tolist()}", "sort the σ grid")
    return x


def check_binary(key: str, values: np.ndarray) -> np.ndarray:
    """`values` as a float64 array of 0.0/1.0; raises a LatentFBError naming `key` for any other value."""
    x = np.asarray(values)
    if x.size == 0:
        raise LatentFBError(key, "at least one outcome", f"shape {x.shape}", "pass one outcome per episode")
    if not np.all((x == 0) | (x == 1)):
        found = np.unique(x[~((x == 0) | (x == 1))])[:5].tolist()
        raise LatentFBError(key, "binary outcomes (0/1 or bool)", f"values {found}", "pass per-episode success")
    return x.astype(np.float64)


def check_arms(arms: Mapping[str, np.ndarray], scales: np.ndarray, reference: str) -> dict[str, np.ndarray]:
    """Each arm as a float64 (T, S, E) array of 0/1, with S = len(scales) and one E shared by all arms.

    Arms may have different numbers of training seeds T, but never different episodes: the paired
    comparison needs episode e to be the same episode seed in every arm.
    """
    if len(arms) == 0:
        raise LatentFBError("arms", "at least one arm", "an empty dict", "pass {name: success[T, S, E]}")
    if reference not in arms:
        raise LatentFBError("reference", f"one of the arms {list(arms)}", repr(reference), "name an arm in `arms`")
    checked = {}
    n_episodes = None
    for name, values in arms.items():
        key = f"arms[{name}]"
        x = check_binary(key, values)
        if x.ndim != 3:
            raise LatentFBError(key, "a 3-D array success[T, S, E]", f"shape {x.shape}", "add a training-seed axis")
        if x.shape[1] != len(scales):
            raise LatentFBError(
                key, f"S = {len(scales)} noise scales (axis 1)", f"shape {x.shape}", "evaluate every σ of the grid"
            )
        if n_episodes is None:
            n_episodes = x.shape[2]
        elif x.shape[2] != n_episodes:
            raise LatentFBError(
                key,
                f"E = {n_episodes} episodes (axis 2) like the other arms",
                f"shape {x.shape}",
                "run every arm on the same episode seeds",
            )
        checked[name] = x
    return checked


def auc_weights(scales: Sequence[float]) -> np.ndarray:
    """(S,) weights w with AUC = Σ_s w_s · success_s: the trapezoid rule over [σ_min, σ_max] divided by that
    range (the same quantity as `stats.robustness_auc`; a flat curve's AUC is its success rate, Σ w = 1).

    The AUC is linear in the curve, so it can be taken of each episode seed's outcomes across σ and then
    averaged, which is how the seed × episode design below treats it."""
    x = check_scales(scales)
    gaps = np.diff(x) / (x[-1] - x[0])
    weights = np.zeros(x.size)
    weights[:-1] += gaps / 2
    weights[1:] += gaps / 2
    return weights


def auc_of_curves(scales: Sequence[float], success_rate: np.ndarray) -> np.ndarray | float:
    """Robustness AUC of success-vs-σ curves, vectorised over the leading axes of `success_rate` (..., S).

    Returns a float for a single curve, else an array of shape success_rate.shape[:-1].
    """
    weights = auc_weights(scales)
    y = np.asarray(success_rate, dtype=np.float64)
    if y.ndim == 0 or y.shape[-1] != weights.size:
        raise LatentFBError(
            "success_rate", f"last axis of length {weights.size} (one value per σ)", f"shape {y.shape}", "pass (..., S)"
        )
    auc = y @ weights
    return float(auc) if auc.ndim == 0 else auc


def t_quantile(q: float, df: float) -> float:
    """The q quantile of Student's t with df degrees of freedom (df may be fractional: Satterthwaite)."""
    from scipy.stats import t  # scipy is a dependency; imported here so that importing paired stays light

    return float(t.ppf(q, df))


def sd_interval(values: Sequence[float], alpha: float = 0.05) -> tuple[float | None, float | None]:
    """The (1 − α) interval of the standard deviation of normal values from n ≥ 2 of them (the sample SD s, ddof = 1):
    [s·sqrt((n − 1) / χ²_{1−α/2, n−1}), s·sqrt((n − 1) / χ²_{α/2, n−1})]; (None, None) for fewer than 2."""
    from scipy.stats import chi2  # as t_quantile

    x = np.asarray(values, dtype=np.float64)
    if len(x) < 2:
        return None, None
    n, s = len(x), float(np.std(x, ddof=1))
    return s * math.sqrt((n - 1) / chi2.ppf(1 - alpha / 2, n - 1)), s * math.sqrt((n - 1) / chi2.ppf(alpha / 2, n - 1))


def crossed_interval(
    b: np.ndarray,
    a: np.ndarray | None = None,
    alpha: float = 0.05,
    b_fixed: bool = False,
    a_fixed: bool = False,
    bounds: tuple[float, float] = (-math.inf, math.inf),
) -> dict:
    """Mean of b (or of the difference b − a) with a (1 − alpha) interval at the training-seed level.

    `b` and `a` are (T, E) outcome tables (training seed × episode, the same E episode seeds in both): successes
    at one σ, per-episode AUCs, or any per-episode statistic (skills used, transition fraction). The variance of
    the mean is that of a crossed two-way random-effects design, estimated from the ANOVA mean squares (one
    outcome per cell):

        per trained arm:  + S²_seeds / T − MS_residual / (T·E)     S²_seeds: variance of the T per-seed means
        once:             + S²_episodes / E                        of the per-episode means of b (of b − a)

    because E[S²_seeds] = σ²_seed + σ²_res / E and E[S²_episodes] = σ²_episode + Σ σ²_res / T each count the
    residual once, and Var(mean) = σ²_seed / T + σ²_episode / E + σ²_res / (T·E). The estimate is kept at least
    as large as its largest positive term (each of those alone is a lower bound of Var in expectation), so a
    noisy negative correction cannot shrink it below what the data show. Degrees of freedom: Satterthwaite's,
    with the arms' summed seed terms given min(T) − 1 (Hsu's conservative Welch df). With T = 3 and unequal seed
    spreads (one head's seeds scatter, the other's do not: LatentFB and MDN on FetchPush), Satterthwaite's own df
    covered 91.9% of 1000 simulated differences, Hsu's 94.7% (tests/test_paired_coverage.py).

    A fixed arm (not trained: a scripted expert) has no seed term. A trained arm with T = 1 has no seed-level
    interval: low = high = df = None. `bounds`: the values the mean can take (a success rate lies in [0, 1], a
    difference of two in [−1, 1]); the interval is clipped to them, which never removes a possible true value.

    Returns {mean, low, high, se, df}: plain floats (None where undefined).
    """
    tables = [(np.asarray(b, dtype=np.float64), b_fixed)]
    if a is not None:
        tables.append((np.asarray(a, dtype=np.float64), a_fixed))
    episode_means = tables[0][0].mean(axis=0) - (tables[1][0].mean(axis=0) if a is not None else 0.0)
    mean = float(episode_means.mean())
    n_episodes = episode_means.size
    terms = []  # (variance contribution, its degrees of freedom)
    seed_variance, seed_df = 0.0, math.inf
    for y, fixed in tables:
        if fixed:
            continue
        n_seeds = y.shape[0]
        if n_seeds < 2:
            return {"mean": mean, "low": None, "high": None, "se": None, "df": None}
        seed_variance += y.mean(axis=1).var(ddof=1) / n_seeds
        seed_df = min(seed_df, n_seeds - 1)
        if n_episodes > 1:
            residual = y - y.mean(axis=1, keepdims=True) - y.mean(axis=0, keepdims=True) + y.mean()
            df_residual = (n_seeds - 1) * (n_episodes - 1)
            terms.append((-(residual**2).sum() / df_residual / (n_seeds * n_episodes), df_residual))
    if seed_variance > 0:
        terms.append((seed_variance, seed_df))
    if n_episodes > 1:
        terms.append((episode_means.var(ddof=1) / n_episodes, n_episodes - 1))
    variance = max(sum(v for v, _ in terms), max((v for v, _ in terms), default=0.0))
    if variance <= 0:  # every outcome equal (e.g. all successes): the data show no spread at all
        return {"mean": mean, "low": mean, "high": mean, "se": 0.0, "df": None}
    df = variance**2 / sum(v**2 / d for v, d in terms if v != 0)
    se = math.sqrt(variance)
    half = t_quantile(1 - alpha / 2, df) * se
    low, high = max(bounds[0], mean - half), min(bounds[1], mean + half)
    return {"mean": mean, "low": low, "high": high, "se": se, "df": float(df)}


# A collapsed training seed (issue "No collapsed seed"): success at σ = 0 below 90% or a robustness AUC below 60%.
COLLAPSE_SUCCESS0, COLLAPSE_AUC = 0.9, 0.6


def clopper_pearson(k: int, n: int, alpha: float = 0.05) -> tuple[float, float]:
    """The exact (Clopper–Pearson) 1 − α interval of a binomial proportion from k of n: the α/2 quantile of
    Beta(k, n − k + 1) and the 1 − α/2 quantile of Beta(k + 1, n − k), 0 at k = 0 and 1 at k = n. It covers the
    true proportion with probability ≥ 1 − α for every proportion and n (conservative: the binomial is discrete)."""
    from scipy.stats import beta  # as t_quantile

    if isinstance(k, bool) or isinstance(n, bool) or not 0 <= k <= n or n < 1:
        raise LatentFBError("k, n", "counts with 0 ≤ k ≤ n and n ≥ 1", f"k={k!r}, n={n!r}", "pass k of n trials")
    low = 0.0 if k == 0 else float(beta.ppf(alpha / 2, k, n - k + 1))
    high = 1.0 if k == n else float(beta.ppf(1 - alpha / 2, k + 1, n - k))
    return low, high


def collapse_summary(success0: Sequence[float], auc: Sequence[float], alpha: float = 0.05) -> dict:
    """An arm's training seeds as the two groups a bimodal arm holds: how many collapsed (`COLLAPSE_SUCCESS0`,
    `COLLAPSE_AUC`), with the Clopper–Pearson interval of the collapse rate, and the mean AUC of the others.

    `success0` and `auc` are per training seed (fractions). A mean ± t interval over such seeds says little: it is
    centred between the two groups, where no seed lies, and covers less than its level (tests/test_paired_coverage).

    Returns {n_seeds, collapsed, collapsed_seeds (indices), rate_low, rate_high, good_seed_auc (None if none)}.
    """
    s0, a = np.asarray(success0, dtype=np.float64), np.asarray(auc, dtype=np.float64)
    if s0.shape != a.shape or s0.ndim != 1 or s0.size == 0:
        raise LatentFBError("success0, auc", "one value per training seed each (equal, non-empty 1-D)",
                            f"shapes {s0.shape} and {a.shape}", "pass per-seed success at σ=0 and AUC")  # fmt: skip
    collapsed = (s0 < COLLAPSE_SUCCESS0) | (a < COLLAPSE_AUC)
    low, high = clopper_pearson(int(collapsed.sum()), s0.size, alpha)
    good = a[~collapsed]
    return {
        "n_seeds": int(s0.size),
        "collapsed": int(collapsed.sum()),
        "collapsed_seeds": np.flatnonzero(collapsed).tolist(),
        "rate_low": low,
        "rate_high": high,
        "good_seed_auc": float(good.mean()) if good.size else None,
    }


FIX_MARGIN = 0.03  # a collapse fix may lose at most 3 AUC points on the good seeds (the lower CI of the difference)


def collapse_fix_rule(candidate: np.ndarray, default: np.ndarray, scales: Sequence[float], alpha: float = 0.05,
                      margin: float = FIX_MARGIN) -> dict:  # fmt: skip
    """Issue "No collapsed seed"'s rule for a fix, on the same tuning episodes: adopt the candidate when it collapses
    on fewer training seeds than the default (`collapse_summary`) and its good seeds' AUC is not worse: the lower
    bound of the seed-level interval of the two arms' good-seed difference (`crossed_interval` over the good seeds of
    each arm) is ≥ −margin, a non-inferiority margin. success[T, S, E] of 0/1 per arm; σ = 0 first.

    Returns {collapsed: (candidate, default), good_seeds: (candidate, default), difference, low, high, adopted}.
    """
    x_scales = check_scales(scales)
    checked = check_arms({"candidate": candidate, "default": default}, x_scales, "default")
    if x_scales[0] != 0:
        raise LatentFBError("scales", "a grid that starts at σ = 0 (collapse reads success at σ = 0)",
                            str(x_scales.tolist()), "evaluate at σ = 0 too")  # fmt: skip
    weights = auc_weights(x_scales)
    good, counts = {}, {}
    for name, x in checked.items():
        per_episode = np.einsum("tse,s->te", x, weights)
        summary = collapse_summary(x[:, 0].mean(axis=1), per_episode.mean(axis=1), alpha)
        keep = np.setdiff1d(np.arange(x.shape[0]), summary["collapsed_seeds"])
        good[name], counts[name] = per_episode[keep], summary["collapsed"]
    d = {"mean": None, "low": None, "high": None}
    if len(good["candidate"]) and len(good["default"]):
        d = crossed_interval(good["candidate"], good["default"], alpha, bounds=(-1.0, 1.0))
    adopted = bool(counts["candidate"] < counts["default"] and d["low"] is not None and d["low"] >= -margin)
    return {"collapsed": (counts["candidate"], counts["default"]),
            "good_seeds": (len(good["candidate"]), len(good["default"])),
            "difference": d["mean"], "low": d["low"], "high": d["high"], "adopted": adopted}  # fmt: skip


def detectable_difference(se: float | None, df: float | None, alpha: float = 0.05, power: float = 0.8) -> float | None:
    """The smallest true difference this design detects (interval excluding 0) with probability `power`:
    (t_{df, 1−α/2} + t_{df, power}) · SE, with the SE and df of the seed-level interval (`crossed_interval`).
    None where there is no seed-level interval; 0 where the data show no spread."""
    if se is None:
        return None
    if df is None:
        return 0.0
    return (t_quantile(1 - alpha / 2, df) + t_quantile(power, df)) * se


def verdict(low: float | None, high: float | None, higher_is_better: bool = True) -> str:
    """Verdict of a difference's interval (arm − reference): "better" if it lies above 0, "worse" if below,
    else "no detectable difference" (it contains 0); `NO_INTERVAL` without one (a trained arm with one seed).
    `higher_is_better=False` swaps better and worse."""
    if low is None or high is None:
        return NO_INTERVAL
    if low > 0:
        return "better" if higher_is_better else "worse"
    if high < 0:
        return "worse" if higher_is_better else "better"
    return NO_DIFFERENCE


def binomial_tail(k: int, n: int) -> float:
    """P(X ≤ k) for X ~ Binomial(n, 1/2), exact: Σ_{i ≤ k} C(n, i) / 2^n in integers, one final division."""
    return sum(math.comb(n, i) for i in range(k + 1)) / 2**n


def mcnemar_exact(a: np.ndarray, b: np.ndarray) -> dict:
    """Exact McNemar test of paired binary outcomes a[i], b[i] on the same episodes.

    Only the discordant pairs carry information: b01 = #(a fails, b succeeds), b10 = #(a succeeds,
    b fails). Under "no difference" each discordant pair is a fair coin, so with X ~ Bin(b01 + b10, 1/2)
    the two-sided p-value is min(1, 2·P(X ≤ min(b01, b10))); it is 1 when there are no discordant pairs.

    Returns {b01, b10, n_discordant, n_pairs, p_value} (plain ints and a float).
    """
    x, y = check_binary("a", a), check_binary("b", b)
    if x.shape != y.shape:
        raise LatentFBError("b", f"the shape of a {x.shape} (paired outcomes)", f"shape {y.shape}", "pair by episode")
    b01 = int(np.sum((x == 0) & (y == 1)))
    b10 = int(np.sum((x == 1) & (y == 0)))
    n = b01 + b10
    p = 1.0 if n == 0 else min(1.0, 2 * binomial_tail(min(b01, b10), n))
    return {"b01": b01, "b10": b10, "n_discordant": n, "n_pairs": int(x.size), "p_value": p}


def mcnemar_seed_pairs(a: np.ndarray, b: np.ndarray) -> dict:
    """McNemar tests of two arms at one σ, a[t, e] and b[t, e] (training seed t, episode e).

    Training seed t of A is paired with training seed t of B for t < min(T_A, T_B) (the extra seeds of
    the larger arm are left out). Returns {"per_seed": [mcnemar_exact of each seed pair], "pooled": ...};
    the pooled test stacks the seed pairs' episodes as additional paired observations and so treats all
    min(T_A, T_B)·E pairs as independent, which they are not (the same episode seed recurs in every seed
    pair, and a seed pair's episodes share two models: it ignores training-seed variance). It is a screen;
    the verdicts come from the seed-level intervals (`crossed_interval`).
    """
    x, y = check_binary("a", a), check_binary("b", b)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
        raise LatentFBError(
            "b", "two (T, E) arrays with the same E", f"shapes {x.shape} and {y.shape}", "pass success[:, s, :]"
        )
    n_pairs = min(x.shape[0], y.shape[0])
    return {
        "per_seed": [mcnemar_exact(x[t], y[t]) for t in range(n_pairs)],
        "pooled": mcnemar_exact(x[:n_pairs].ravel(), y[:n_pairs].ravel()),
    }


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm–Bonferroni adjusted p-values, in the input order.

    With the m p-values sorted ascending, p_(i) (i = 1..m) becomes max_{j ≤ i} min(1, (m − j + 1)·p_(j)):
    monotone in the sorted order and capped at 1. Rejecting where the adjusted p < alpha controls the
    family-wise error rate at alpha (here: across the σ grid).
    """
    p = np.asarray(p_values, dtype=np.float64)
    if p.ndim != 1:
        raise LatentFBError("p_values", "a 1-D list of p-values", f"shape {p.shape}", "pass one p-value per test")
    if p.size and not np.all((p >= 0) & (p <= 1)):
        raise LatentFBError("p_values", "p-values in [0, 1]", f"{p.tolist()}", "pass p-values, not statistics")
    m = p.size
    order = np.argsort(p, kind="stable")
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted = np.empty(m)
    adjusted[order] = np.maximum.accumulate(scaled)
    return [float(v) for v in adjusted]


def compare(
    arms: Mapping[str, np.ndarray],
    scales: Sequence[float],
    reference: str,
    fixed: Collection[str] = (),
    alpha: float = 0.05,
    power: float = 0.8,
) -> dict:
    """Full paired comparison of every arm with `reference`, at the training-seed level, as one JSON-able dict.

    Per arm: mean success per σ and the robustness AUC, each with its seed-level interval (`crossed_interval`),
    and the SD of the per-seed AUCs (ddof = 1). Per arm ≠ reference: the AUC difference (arm − reference) and
    per σ the success difference, each with its seed-level interval and verdict, the difference the design
    detects with probability `power` (`detectable_difference`), and per σ the pooled McNemar test over the seed
    pairs as a screen (`mcnemar_seed_pairs`, a = reference, b = arm: b01 counts episodes only the arm solves;
    p-values Holm-adjusted across the σ grid). A comparison involving a trained arm with one seed has no interval
    and the verdict `NO_INTERVAL`.

    Args:
        arms: {name: success[T, S, E]} of 0/1, the same E episode seeds for every arm; T may differ.
        scales: the σ grid, strictly increasing, len S ≥ 2.
        reference: the arm the others are compared with.
        fixed: arms that are not trained (a scripted expert): no training-seed variance.
        alpha: 1 − confidence level.
        power: the power at which the detectable difference is stated.

    Returns keys reference, scales, alpha, power, n_episodes, interval,
        "arms": {name: {n_training_seeds, fixed, rows: [{scale, mean, low, high}, ...],
                        auc: {mean, low, high, seed_sd}, collapse: `collapse_summary` (None for a fixed arm)}},
        "comparisons": {name ≠ reference: {
            n_seed_pairs,
            auc: {difference, low, high, se, df, detectable, verdict},
            success: [{scale, difference, low, high, verdict,
                       mcnemar_screen: {b01, b10, n_discordant, n_pairs, p_value, p_holm, per_seed_p_values}}]}}.
    """
    x_scales = check_scales(scales)
    checked = check_arms(arms, x_scales, reference)
    if not 0 < alpha < 1 or not 0 < power < 1:
        raise LatentFBError("alpha/power", "values in (0, 1)", f"{alpha}/{power}", "use alpha=0.05, power=0.8")
    unknown = set(fixed) - set(checked)
    if unknown:
        raise LatentFBError("fixed", f"names among the arms {list(checked)}", f"{sorted(unknown)}", "name an arm")
    weights = auc_weights(x_scales)
    per_episode_auc = {name: np.einsum("tse,s->te", x, weights) for name, x in checked.items()}  # (T, E)

    def interval(b: np.ndarray, name: str, a: np.ndarray | None = None, other: str | None = None) -> dict:
        """Arm `name`'s (T, E) table b, or its difference to arm `other`'s table a."""
        bounds = (0.0, 1.0) if a is None else (-1.0, 1.0)  # a success rate (or AUC), or a difference of two
        return crossed_interval(b, a, alpha, name in fixed, other in fixed, bounds)

    result = {
        "reference": reference,
        "scales": x_scales.tolist(),
        "alpha": float(alpha),
        "power": float(power),
        "n_episodes": int(checked[reference].shape[2]),
        "interval": "seed-level: crossed training seeds × episodes, Satterthwaite t (evaluation/paired.py)",
        "arms": {},
        "comparisons": {},
    }
    for name, x in checked.items():
        per_seed_auc = per_episode_auc[name].mean(axis=1)
        rows = []
        for s, scale in enumerate(x_scales):
            row = interval(x[:, s], name)
            rows.append({"scale": float(scale), "mean": row["mean"], "low": row["low"], "high": row["high"]})
        auc = interval(per_episode_auc[name], name)
        result["arms"][name] = {
            "n_training_seeds": int(x.shape[0]),
            "fixed": name in fixed,
            "rows": rows,
            "auc": {
                "mean": auc["mean"],
                "low": auc["low"],
                "high": auc["high"],
                "seed_sd": float(per_seed_auc.std(ddof=1)) if per_seed_auc.size > 1 else None,
            },
            # per-seed success at σ = 0 and AUC; none for a fixed arm, or a grid without σ = 0
            "collapse": None
            if name in fixed or x_scales[0] != 0
            else collapse_summary(x[:, 0].mean(axis=1), per_seed_auc, alpha),
        }
    ref = checked[reference]
    for name, x in checked.items():
        if name == reference:
            continue
        tests = [mcnemar_seed_pairs(ref[:, s, :], x[:, s, :]) for s in range(ref.shape[1])]
        adjusted = holm([t["pooled"]["p_value"] for t in tests])
        rows = []
        for s, (test, p_holm) in enumerate(zip(tests, adjusted, strict=True)):
            d = interval(x[:, s], name, ref[:, s], reference)
            rows.append(
                {
                    "scale": float(x_scales[s]),
                    "difference": d["mean"],
                    "low": d["low"],
                    "high": d["high"],
                    "verdict": verdict(d["low"], d["high"]),
                    "mcnemar_screen": dict(
                        test["pooled"], p_holm=p_holm, per_seed_p_values=[t["p_value"] for t in test["per_seed"]]
                    ),
                }
            )
        auc = interval(per_episode_auc[name], name, per_episode_auc[reference], reference)
        result["comparisons"][name] = {
            "n_seed_pairs": min(ref.shape[0], x.shape[0]),
            "auc": {
                "difference": auc["mean"],
                "low": auc["low"],
                "high": auc["high"],
                "se": auc["se"],
                "df": auc["df"],
                "detectable": detectable_difference(auc["se"], auc["df"], alpha, power),
                "verdict": verdict(auc["low"], auc["high"]),
            },
            "success": rows,
        }
    return result


def same_models_difference(b: np.ndarray, a: np.ndarray, scales: Sequence[float], alpha: float = 0.05) -> dict:
    """b − a where both arms run the SAME trained models (row t of b is model t of a under, e.g., another execution)
    on the same episodes, success[T, S, E] of 0/1 each.

    The per-cell differences b[t, ·, e] − a[t, ·, e] form one crossed seeds × episodes table (`crossed_interval` of
    one arm), so the seed term is the spread of the per-model differences: the models' own seed-to-seed spread,
    common to both arms, cancels. (`compare` treats two arms' seeds as independent draws: right for two trained
    arms, too wide here.) Returns {auc: {difference, low, high, verdict}, success: [{scale, difference, low, high,
    verdict}, ...]} in points of success (fractions); the AUC's row also gives the difference this design detects
    (`detectable_difference`), for the tuning rule."""
    x_scales = check_scales(scales)
    checked = check_arms({"a": a, "b": b}, x_scales, "a")
    if checked["a"].shape != checked["b"].shape:
        raise LatentFBError("b", f"the same models and episodes as a: shape {checked['a'].shape}",
                            f"shape {checked['b'].shape}", "pass both arms' outcomes of the same models")  # fmt: skip
    diff = checked["b"] - checked["a"]  # (T, S, E)

    def row(table: np.ndarray) -> dict:
        d = crossed_interval(table, alpha=alpha, bounds=(-1.0, 1.0))
        return {"difference": d["mean"], "low": d["low"], "high": d["high"], "verdict": verdict(d["low"], d["high"]),
                "se": d["se"], "df": d["df"]}  # fmt: skip

    auc = row(np.einsum("tse,s->te", diff, auc_weights(x_scales)))
    return {
        "auc": {**auc, "detectable": detectable_difference(auc["se"], auc["df"], alpha)},
        "success": [{"scale": float(scale), **row(diff[:, s])} for s, scale in enumerate(x_scales)],
    }


def tuning_rule(
    candidates: Mapping[str, np.ndarray],
    scales: Sequence[float],
    default: str,
    alpha: float = 0.05,
    power: float = 0.8,
    baseline: bool = False,
) -> dict:
    """The configuration a one-seed tuning run picks. A baseline (`baseline`: every head but LatentFB, and the peers)
    takes its best point estimate, the candidate with the highest tuning AUC: no tie rule may handicap it. For
    LatentFB a candidate is a departure: it replaces the default only where the interval of its gain lies above 0.

    A tuning run trains one model per candidate (one training seed) and evaluates every candidate on the same
    tuning episode seeds. With one seed there is no seed-level interval, so the interval is the episode-level one:
    both models are taken as fixed (`crossed_interval` with the episode term only); the seed spread, which such a run
    cannot see, is larger still. 'detectable' (`detectable_difference` at `power`) is reported as the run's
    resolution, never used as a threshold.

    Args:
        candidates: {label: success[1, S, E]}, the same E tuning episode seeds for each.
        scales: the σ grid.
        default: the label of the default configuration, one of `candidates`.
        baseline: pick by point estimate (a baseline) instead of by the interval (a LatentFB departure).

    Returns {"chosen": label, "default": default, "rows": {label: {auc, gain, low, high, detectable, wins}}}, `wins`
    the interval's lying above 0.
    """
    x_scales = check_scales(scales)
    checked = check_arms(candidates, x_scales, default)
    weights = auc_weights(x_scales)
    tables = {name: np.einsum("tse,s->te", x, weights) for name, x in checked.items()}
    rows = {}
    for name, y in tables.items():
        if name == default:
            rows[name] = {"auc": float(y.mean()), "gain": 0.0, "low": None, "high": None, "detectable": None,
                          "wins": False}  # fmt: skip
            continue
        d = crossed_interval(y, tables[default], alpha, b_fixed=True, a_fixed=True, bounds=(-1.0, 1.0))
        resolution = detectable_difference(d["se"], d["df"], alpha, power)
        rows[name] = {"auc": float(y.mean()), "gain": d["mean"], "low": d["low"], "high": d["high"],
                      "detectable": resolution, "wins": bool(d["low"] is not None and d["low"] > 0)}  # fmt: skip
    if baseline:
        chosen = best_point_rule(checked, x_scales)["chosen"]
    else:
        winners = [name for name, row in rows.items() if row["wins"]]
        chosen = max(winners, key=lambda name: rows[name]["auc"]) if winners else default
    return {"chosen": chosen, "default": default, "rows": rows}


def best_point_rule(candidates: Mapping[str, np.ndarray], scales: Sequence[float]) -> dict:
    """A baseline at its best: of one head's candidates, the one with the highest mean AUC over its tuning seeds
    and episodes. A point estimate, with no tie rule and no margin, so that a baseline is never handicapped by the
    rule that picks its settings (LatentFB's departures, in contrast, need their seed-level interval above 0).

    Args:
        candidates: {label: success[T, S, E]}, the same E tuning episode seeds for each (T may differ).
        scales: the σ grid.

    Returns {"chosen": label, "rows": {label: {auc, per_seed_auc}}}, the AUCs as fractions.
    """
    x_scales = check_scales(scales)
    checked = check_arms(candidates, x_scales, next(iter(candidates), ""))
    rows = {}
    for name, x in checked.items():
        per_seed = np.atleast_1d(auc_of_curves(x_scales, x.mean(axis=2)))  # (T,): each seed's success curve's AUC
        rows[name] = {"auc": float(per_seed.mean()), "per_seed_auc": per_seed.tolist()}
    return {"chosen": max(rows, key=lambda name: rows[name]["auc"]), "rows": rows}

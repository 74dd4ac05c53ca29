"""Paired statistics for comparing policies evaluated on the same episode seeds.

An "arm" is one policy configuration. Its outcomes are a binary array `success[t, s, e]`: training seed t
(T ≥ 1 models trained with different seeds), noise scale s (the σ grid, length S) and episode e (E episode
seeds). Every arm, every σ and every training seed is run on the SAME E episode seeds, so two arms can be
compared episode by episode (a paired design), which removes the episode-to-episode variance (easy vs hard
initial states) from their difference.

Pure numpy functions on such arrays; nothing here knows about policies or environments. `compare` puts
them together into one JSON-serialisable dict.
"""

import math
from collections.abc import Mapping, Sequence
from statistics import NormalDist

import numpy as np

from lerobot_latentfb.errors import LatentFBError

NO_DIFFERENCE = "no detectable difference"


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


def auc_of_curves(scales: Sequence[float], success_rate: np.ndarray) -> np.ndarray | float:
    """Robustness AUC of success-vs-σ curves: trapezoid area over [σ_min, σ_max] divided by that range.

    The same quantity as `stats.robustness_auc` (a flat curve's AUC is its success rate), vectorised over
    the leading axes of `success_rate` (..., S) so the bootstrap can take it of every replicate at once.
    Returns a float for a single curve, else an array of shape success_rate.shape[:-1].
    """
    x = check_scales(scales)
    y = np.asarray(success_rate, dtype=np.float64)
    if y.ndim == 0 or y.shape[-1] != x.size:
        raise LatentFBError(
            "success_rate", f"last axis of length {x.size} (one value per σ)", f"shape {y.shape}", "pass (..., S)"
        )
    area = (np.diff(x) * (y[..., 1:] + y[..., :-1]) / 2).sum(axis=-1)
    auc = area / (x[-1] - x[0])
    return float(auc) if auc.ndim == 0 else auc


def resample_counts(rng: np.random.Generator, n: int, n_boot: int) -> np.ndarray:
    """(n_boot, n) counts: how often each of n items is drawn in n draws with replacement, per replicate.

    A weighted mean with these counts equals the mean over resampled indices, without building the
    resampled (n_boot, ..., n) arrays.
    """
    return rng.multinomial(n, np.full(n, 1.0 / n), size=n_boot).astype(np.float64)


def bootstrap_success(arms: Mapping[str, np.ndarray], n_boot: int, seed: int) -> dict[str, np.ndarray]:
    """(n_boot, S) bootstrap replicates of each arm's mean success per σ, resampled jointly.

    Each replicate draws ONE set of E episode indices (with replacement), used for every arm, every σ and
    every training seed: the episode seeds are shared, so resampling them together keeps the pairing and
    the correlation between arms and between σ. Training-seed indices (T of them, with replacement) are
    drawn independently per arm: seed t of arm A and seed t of arm B are different models that share
    nothing but the episode seeds, so the pairing is over episodes only. An arm with T == 1 skips the
    training-seed level (its interval then ignores training-seed variance).

    `arms` must already be checked (`check_arms`); arms are drawn in the dict's order.
    """
    rng = np.random.default_rng(seed)
    n_episodes = next(iter(arms.values())).shape[2]
    episode_counts = resample_counts(rng, n_episodes, n_boot)  # (B, E), shared by all arms
    replicates = {}
    for name, x in arms.items():
        n_seeds = x.shape[0]
        # (B, T) counts of this arm's training seeds only; T == 1: no training-seed level, every replicate 1.
        seed_counts = np.ones((n_boot, 1)) if n_seeds == 1 else resample_counts(rng, n_seeds, n_boot)
        total = np.einsum("bt,tse,be->bs", seed_counts, x, episode_counts, optimize=True)
        replicates[name] = total / (n_seeds * n_episodes)
    return replicates


def percentile_interval(replicates: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Percentile bootstrap interval over axis 0: the alpha/2 and 1 − alpha/2 quantiles of the replicates."""
    low, high = np.quantile(replicates, [alpha / 2, 1 - alpha / 2], axis=0)
    return low, high


def paired_bootstrap(
    arms: Mapping[str, np.ndarray],
    scales: Sequence[float],
    reference: str,
    n_boot: int = 2000,
    seed: int = 0,
    alpha: float = 0.05,
) -> dict:
    """Mean success per σ and robustness AUC of each arm, and each arm's paired difference to `reference`.

    Point estimates are means over training seeds and episodes; intervals are (1 − alpha) percentile
    intervals of a hierarchical bootstrap (`bootstrap_success`): episodes are resampled jointly across
    arms and σ (one index set per replicate, shared by all arms, the paired design), training seeds
    independently per arm (seed t of arm A and of arm B are independent models sharing only the episode
    seeds, so pairing is over episodes only). For arms with T == 1 the training-seed level is skipped and
    the result says so: their intervals then ignore training-seed variance.

    Args:
        arms: {name: success[T, S, E]} of 0/1, the same E episode seeds for every arm; T may differ.
        scales: the σ grid, strictly increasing, len S ≥ 2.
        reference: the arm the others are compared with (difference = arm − reference).
        n_boot: bootstrap replicates.
        seed: seed of the bootstrap's random generator (same seed, same result).
        alpha: 1 − confidence level.

    Returns:
        A JSON-serialisable dict with keys reference, scales, alpha, n_boot, seed, n_episodes,
        "arms": {name: {n_training_seeds, ci_ignores_training_seed_variance,
                        success: [{scale, mean, low, high}, ...], auc: {mean, low, high}}},
        "differences": {name ≠ reference: {auc: {mean, low, high}, success: [{scale, mean, low, high}, ...]}}.
    """
    x_scales = check_scales(scales)
    checked = check_arms(arms, x_scales, reference)
    if n_boot < 1:
        raise LatentFBError("n_boot", "at least 1 replicate", str(n_boot), "use e.g. n_boot=2000")
    if not 0 < alpha < 1:
        raise LatentFBError("alpha", "a value in (0, 1)", str(alpha), "use alpha=0.05 for 95% intervals")
    replicates = bootstrap_success(checked, n_boot, seed)
    points = {name: x.mean(axis=(0, 2)) for name, x in checked.items()}

    def interval(point: np.ndarray, reps: np.ndarray) -> list[dict]:
        low, high = percentile_interval(reps, alpha)
        return [
            {"scale": float(s), "mean": float(m), "low": float(lo), "high": float(hi)}
            for s, m, lo, hi in zip(x_scales, point, low, high, strict=True)
        ]

    def auc_interval(point: np.ndarray, reps: np.ndarray) -> dict:
        low, high = percentile_interval(auc_of_curves(x_scales, reps), alpha)
        return {"mean": auc_of_curves(x_scales, point), "low": float(low), "high": float(high)}

    result = {
        "reference": reference,
        "scales": x_scales.tolist(),
        "alpha": float(alpha),
        "n_boot": int(n_boot),
        "seed": int(seed),
        "n_episodes": int(checked[reference].shape[2]),
        "arms": {},
        "differences": {},
    }
    for name, x in checked.items():
        result["arms"][name] = {
            "n_training_seeds": int(x.shape[0]),
            "ci_ignores_training_seed_variance": bool(x.shape[0] == 1),
            "success": interval(points[name], replicates[name]),
            "auc": auc_interval(points[name], replicates[name]),
        }
        if name != reference:
            point = points[name] - points[reference]
            reps = replicates[name] - replicates[reference]
            result["differences"][name] = {"auc": auc_interval(point, reps), "success": interval(point, reps)}
    return result


def verdict(low: float, high: float, higher_is_better: bool = True) -> str:
    """Verdict of a difference's interval (arm − reference): "better" if it lies above 0, "worse" if below,
    else "no detectable difference" (it contains 0). `higher_is_better=False` swaps better and worse."""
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
    min(T_A, T_B)·E pairs as independent, which they are not quite (the same episode seed recurs in every
    seed pair, and a seed pair's episodes share two models); it is a screen, the bootstrap interval is the
    inference that accounts for training-seed variance.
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


def minimum_detectable_difference(
    p: float, n_pairs: int, discordance: float | None = None, alpha: float = 0.05, power: float = 0.8
) -> float:
    """Smallest difference in success rates d a paired (McNemar) comparison of n_pairs episodes detects.

    Uses the normal approximation of McNemar's test (Connor 1987): with discordant-pair probability ψ,

        sqrt(n)·d = z_{1−α/2}·sqrt(ψ) + z_{power}·sqrt(ψ − d²),

    solved for d by bisection on (0, ψ] (the left side minus the right grows with d; d ≤ ψ always). It
    is somewhat smaller than the common approximation (z_{1−α/2} + z_{power})·sqrt(ψ/n), which drops d².

    Args:
        p: success rate of the reference arm, in (0, 1).
        n_pairs: number of paired episodes.
        discordance: ψ = P(the two arms disagree on an episode). Default: 2p(1 − p), its value for two
            independent arms both at p, which is the pessimistic case; correlated arms disagree less and
            detect smaller differences, so pass the observed discordant fraction where known.
        alpha: two-sided significance level.
        power: probability of detecting a true difference d.

    Returns:
        d, or math.inf when even d = ψ is not detectable with n_pairs episodes (n_pairs ≤ z_{1−α/2}²).
    """
    if not 0 < p < 1:
        raise LatentFBError("p", "a success rate in (0, 1)", str(p), "a rate of 0 or 1 leaves no discordance")
    if n_pairs < 1:
        raise LatentFBError("n_pairs", "at least 1 paired episode", str(n_pairs), "pass the episode count")
    if not 0 < alpha < 1 or not 0 < power < 1:
        raise LatentFBError("alpha/power", "values in (0, 1)", f"{alpha}/{power}", "use alpha=0.05, power=0.8")
    psi = 2 * p * (1 - p) if discordance is None else float(discordance)
    if not 0 < psi <= 1:
        raise LatentFBError("discordance", "a probability in (0, 1]", str(discordance), "pass the discordant fraction")
    z_alpha, z_power = NormalDist().inv_cdf(1 - alpha / 2), NormalDist().inv_cdf(power)

    def excess(d: float) -> float:
        return math.sqrt(n_pairs) * d - z_alpha * math.sqrt(psi) - z_power * math.sqrt(max(0.0, psi - d * d))

    if excess(psi) < 0:
        return math.inf
    low, high = 0.0, psi
    for _ in range(100):
        mid = (low + high) / 2
        low, high = (mid, high) if excess(mid) < 0 else (low, mid)
    return high


def compare(
    arms: Mapping[str, np.ndarray],
    scales: Sequence[float],
    reference: str,
    n_boot: int = 2000,
    seed: int = 0,
    alpha: float = 0.05,
) -> dict:
    """Full paired comparison of every arm with `reference`, as one JSON-serialisable dict.

    Per arm: the table rows (mean success per σ with interval) and the AUC with interval. Per arm ≠
    reference: the AUC difference (arm − reference) with interval and verdict; per σ the success
    difference with interval and verdict, and the pooled McNemar test over the seed pairs
    (`mcnemar_seed_pairs`, a = reference, b = arm: b01 counts episodes only the arm solves) with
    p-values Holm-adjusted across the σ grid (not across arms). Intervals
    come from `paired_bootstrap`; see it for the resampling.

    Returns keys reference, scales, alpha, n_boot, seed, n_episodes,
        "arms": {name: {n_training_seeds, ci_ignores_training_seed_variance,
                        rows: [{scale, mean, low, high}, ...], auc: {mean, low, high}}},
        "comparisons": {name ≠ reference: {
            auc: {difference, low, high, verdict},
            n_seed_pairs,
            success: [{scale, difference, low, high, verdict,
                       mcnemar: {b01, b10, n_discordant, n_pairs, p_value, p_holm, per_seed_p_values}}, ...]}}.
    """
    boot = paired_bootstrap(arms, scales, reference, n_boot=n_boot, seed=seed, alpha=alpha)
    checked = check_arms(arms, check_scales(scales), reference)
    ref = checked[reference]
    result = {key: boot[key] for key in ("reference", "scales", "alpha", "n_boot", "seed", "n_episodes")}
    result["arms"] = {
        name: {
            "n_training_seeds": row["n_training_seeds"],
            "ci_ignores_training_seed_variance": row["ci_ignores_training_seed_variance"],
            "rows": row["success"],
            "auc": row["auc"],
        }
        for name, row in boot["arms"].items()
    }
    result["comparisons"] = {}
    for name, diff in boot["differences"].items():
        tests = [mcnemar_seed_pairs(ref[:, s, :], checked[name][:, s, :]) for s in range(ref.shape[1])]
        adjusted = holm([t["pooled"]["p_value"] for t in tests])
        rows = []
        for row, test, p_holm in zip(diff["success"], tests, adjusted, strict=True):
            mcnemar = dict(test["pooled"], p_holm=p_holm, per_seed_p_values=[t["p_value"] for t in test["per_seed"]])
            rows.append(
                {
                    "scale": row["scale"],
                    "difference": row["mean"],
                    "low": row["low"],
                    "high": row["high"],
                    "verdict": verdict(row["low"], row["high"]),
                    "mcnemar": mcnemar,
                }
            )
        auc = diff["auc"]
        result["comparisons"][name] = {
            "auc": {
                "difference": auc["mean"],
                "low": auc["low"],
                "high": auc["high"],
                "verdict": verdict(auc["low"], auc["high"]),
            },
            "n_seed_pairs": min(ref.shape[0], checked[name].shape[0]),
            "success": rows,
        }
    return result

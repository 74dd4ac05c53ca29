"""Paired statistics for matched episode seeds, each checked against an independent computation (the coverage of
the seed-level intervals is simulated in test_paired_coverage.py)."""

import json
import math

import numpy as np
import pytest

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.paired import (
    NO_INTERVAL,
    auc_of_curves,
    auc_weights,
    best_point_rule,
    clopper_pearson,
    collapse_fix_rule,
    collapse_summary,
    compare,
    crossed_interval,
    detectable_difference,
    holm,
    mcnemar_exact,
    mcnemar_seed_pairs,
    same_models_difference,
    tuning_rule,
    verdict,
)
from lerobot_latentfb.evaluation.stats import robustness_auc

SCALES = [0.0, 0.05, 0.1]


def random_arm(rng: np.random.Generator, rates: list[float], n_episodes: int = 100, n_scales: int = 3) -> np.ndarray:
    """success[T, S, E] with training seed t succeeding independently with probability rates[t]."""
    return (rng.random((len(rates), n_scales, n_episodes)) < np.asarray(rates)[:, None, None]).astype(np.int64)


def width(row: dict) -> float:
    return row["high"] - row["low"]


# --- AUC ---------------------------------------------------------------------------------------------


def test_auc_of_curves_equals_robustness_auc():
    rng = np.random.default_rng(1)
    scales = [0.0, 0.02, 0.05, 0.1, 0.3]  # uneven spacing, so the trapezoid weights differ
    curves = rng.random((3, 4, len(scales)))
    aucs = auc_of_curves(scales, curves)
    assert aucs.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            assert aucs[i, j] == pytest.approx(robustness_auc(scales, curves[i, j].tolist()), abs=1e-12)
    single = auc_of_curves(scales, curves[0, 0])
    assert isinstance(single, float)
    assert single == pytest.approx(robustness_auc(scales, curves[0, 0].tolist()), abs=1e-12)


# --- McNemar -----------------------------------------------------------------------------------------


def paired_outcomes(b01: int, b10: int, n_concordant: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Outcomes a, b with the given discordant counts plus concordant pairs (half both-success)."""
    a = [0] * b01 + [1] * b10 + [1] * (n_concordant // 2) + [0] * (n_concordant - n_concordant // 2)
    b = [1] * b01 + [0] * b10 + [1] * (n_concordant // 2) + [0] * (n_concordant - n_concordant // 2)
    return np.array(a, dtype=bool), np.array(b, dtype=bool)


@pytest.mark.parametrize(
    ("b01", "b10", "p"),
    [
        (0, 6, 2 * 0.5**6),  # 0.03125
        (6, 0, 2 * 0.5**6),
        (1, 6, 2 * (1 + 7) / 2**7),  # P(X <= 1), X ~ Bin(7, 1/2) = 8/128 -> 0.125
        (2, 8, 2 * (1 + 10 + 45) / 2**10),  # 0.109375
        (3, 3, 1.0),  # 2·P(X <= 3) = 2·42/64 > 1, capped
        (0, 0, 1.0),  # no discordant pairs
    ],
)
def test_mcnemar_hand_values(b01, b10, p):
    a, b = paired_outcomes(b01, b10)
    result = mcnemar_exact(a, b)
    assert (result["b01"], result["b10"], result["n_discordant"]) == (b01, b10, b01 + b10)
    assert result["n_pairs"] == b01 + b10 + 10
    assert result["p_value"] == pytest.approx(p, rel=1e-12)


def test_mcnemar_matches_scipy_binomtest():
    stats = pytest.importorskip("scipy.stats")
    for b01, b10 in [(0, 1), (4, 9), (12, 5), (20, 20), (3, 40), (100, 130)]:
        a, b = paired_outcomes(b01, b10)
        expected = stats.binomtest(b01, b01 + b10, 0.5, alternative="two-sided").pvalue
        assert mcnemar_exact(a, b)["p_value"] == pytest.approx(expected, rel=1e-9)


def test_mcnemar_seed_pairs_per_seed_and_pooled():
    a0, b0 = paired_outcomes(0, 3)
    a1, b1 = paired_outcomes(1, 2)
    a = np.stack([a0, a1])  # T_A = 2
    b = np.stack([b0, b1, b1])  # T_B = 3: the third seed has no partner and is left out
    result = mcnemar_seed_pairs(a, b)
    assert [(r["b01"], r["b10"]) for r in result["per_seed"]] == [(0, 3), (1, 2)]
    pooled = result["pooled"]
    assert (pooled["b01"], pooled["b10"], pooled["n_pairs"]) == (1, 5, 2 * len(a0))
    assert pooled["p_value"] == pytest.approx(2 * (1 + 6) / 2**6)  # P(X <= 1), X ~ Bin(6, 1/2)


# --- Holm, verdict ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("p", "adjusted"),
    [
        # sorted 0.01·3 = 0.03, 0.03·2 = 0.06, 0.04·1 = 0.04 -> max(0.06, 0.04) = 0.06
        ([0.01, 0.04, 0.03], [0.03, 0.06, 0.06]),
        ([0.5, 0.01], [0.5, 0.02]),
        ([0.6, 0.7], [1.0, 1.0]),  # 0.6·2 capped at 1; monotone: max(1, 0.7) = 1
        ([0.02], [0.02]),
        ([], []),
    ],
)
def test_holm_hand_examples(p, adjusted):
    assert holm(p) == pytest.approx(adjusted)


def test_verdict():
    assert verdict(0.01, 0.2) == "better"
    assert verdict(-0.2, -0.01) == "worse"
    assert verdict(-0.1, 0.1) == "no detectable difference"
    assert verdict(0.0, 0.1) == "no detectable difference"  # touching 0 is not above it
    assert verdict(0.01, 0.2, higher_is_better=False) == "worse"
    assert verdict(-0.2, -0.01, higher_is_better=False) == "better"


# --- seed-level intervals ------------------------------------------------------------------------------


def two_way_mean_squares(y: np.ndarray) -> tuple[float, float, float]:
    """MS_seeds, MS_episodes, MS_residual of a (T, E) table by explicit loops: the textbook two-way ANOVA
    without replication, written independently of `crossed_interval`'s vectorised form."""
    n_t, n_e = y.shape
    grand = sum(sum(row) for row in y.tolist()) / (n_t * n_e)
    rows = [sum(y[t]) / n_e for t in range(n_t)]
    cols = [sum(y[:, e]) / n_t for e in range(n_e)]
    ms_t = n_e * sum((r - grand) ** 2 for r in rows) / (n_t - 1)
    ms_e = n_t * sum((c - grand) ** 2 for c in cols) / (n_e - 1)
    ss_r = sum((y[t, e] - rows[t] - cols[e] + grand) ** 2 for t in range(n_t) for e in range(n_e))
    return ms_t, ms_e, ss_r / ((n_t - 1) * (n_e - 1))


def test_crossed_interval_of_one_arm_is_the_two_way_anova_estimate():
    rng = np.random.default_rng(3)
    rates = np.clip(np.array([0.3, 0.5, 0.6, 0.8])[:, None] + np.linspace(-0.5, 0.5, 30)[None, :], 0, 1)  # both vary
    y = (rng.random((4, 30)) < rates).astype(float)
    ms_t, ms_e, ms_r = two_way_mean_squares(y)
    assert ms_t > ms_r and ms_e > ms_r  # both effects present: the estimate is not clamped
    n_t, n_e = y.shape
    variance = (ms_t + ms_e - ms_r) / (n_t * n_e)  # σ²_seed/T + σ²_episode/E + σ²_res/(T·E), the textbook form
    terms = [(ms_t / (n_t * n_e), n_t - 1), (ms_e / (n_t * n_e), n_e - 1), (-ms_r / (n_t * n_e), (n_t - 1) * (n_e - 1))]
    df = variance**2 / sum(v**2 / d for v, d in terms)
    result = crossed_interval(y, alpha=0.1)
    stats = pytest.importorskip("scipy.stats")
    half = stats.t.ppf(0.95, df) * math.sqrt(variance)
    assert result["mean"] == pytest.approx(y.mean(), abs=1e-15)
    assert result["se"] == pytest.approx(math.sqrt(variance), rel=1e-12)
    assert result["df"] == pytest.approx(df, rel=1e-12)
    assert (result["low"], result["high"]) == pytest.approx((y.mean() - half, y.mean() + half), rel=1e-12)


def test_crossed_interval_special_cases_match_scipy():
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(4)
    # A fixed arm (a scripted expert, no training seeds): the one-sample t-interval over its episodes.
    expert = (rng.random((1, 50)) < 0.7).astype(float)
    got = crossed_interval(expert, b_fixed=True)
    want = stats.ttest_1samp(expert[0], 0.0).confidence_interval(0.95)
    assert (got["low"], got["high"]) == pytest.approx((want.low, want.high), rel=1e-10)
    # One episode, two trained arms: Welch's standard error, with Hsu's df min(T) − 1.
    a, b = rng.random((3, 1)), rng.random((5, 1))
    got = crossed_interval(b, a)
    welch = stats.ttest_ind(b[:, 0], a[:, 0], equal_var=False)
    assert got["mean"] == pytest.approx(b.mean() - a.mean(), abs=1e-15)
    assert got["se"] == pytest.approx((b.mean() - a.mean()) / welch.statistic, rel=1e-10)
    assert got["df"] == pytest.approx(2.0)
    # One trained seed: no seed-level interval, and no verdict.
    none = crossed_interval(expert, (rng.random((3, 50)) < 0.5).astype(float))
    assert (none["low"], none["high"], none["df"]) == (None, None, None)
    assert verdict(none["low"], none["high"]) == NO_INTERVAL
    # Seeds and episodes indistinguishable from the residual: the estimate is kept at its largest positive term.
    noise = (rng.random((4, 30)) < 0.5).astype(float)
    ms_t, ms_e, ms_r = two_way_mean_squares(noise)
    clamped = max((ms_t + ms_e - ms_r) / noise.size, ms_t / noise.size, ms_e / noise.size)
    assert crossed_interval(noise)["se"] == pytest.approx(math.sqrt(clamped), rel=1e-12)
    # No spread at all: the interval is the point.
    ones = np.ones((3, 20))
    assert crossed_interval(ones, ones) == {"mean": 0.0, "low": 0.0, "high": 0.0, "se": 0.0, "df": None}


def test_detectable_difference_is_t_quantiles_times_se():
    stats = pytest.importorskip("scipy.stats")
    assert detectable_difference(0.05, 4.0) == pytest.approx((stats.t.ppf(0.975, 4) + stats.t.ppf(0.8, 4)) * 0.05)
    assert detectable_difference(None, None) is None
    assert detectable_difference(0.0, None) == 0.0


def test_auc_weights_sum_to_one_and_give_the_trapezoid():
    weights = auc_weights([0.0, 0.1, 0.3])
    assert weights == pytest.approx([0.05 / 0.3, 0.15 / 0.3, 0.1 / 0.3])
    assert weights.sum() == pytest.approx(1.0)


# --- compare -----------------------------------------------------------------------------------------


def flipped_pair(n_flips: int, n_seeds: int = 3, n_episodes: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Arm A failing on episodes 0..49 at every σ (every seed alike), and B = A with episodes 0..n_flips−1 made
    successes, with seed t of B flipping one episode fewer than n_flips for t ≥ 1 so its seeds differ."""
    a = np.ones((n_seeds, 3, n_episodes), dtype=np.int64)
    a[:, :, :50] = 0
    a[:, 1, 90:] = 0  # some σ-dependence in the curves themselves
    b = a.copy()
    for t in range(n_seeds):
        b[t, :, : n_flips - min(t, 1)] = 1
    return a, b


def test_compare_is_json_and_finds_a_large_paired_difference():
    a, b = flipped_pair(30)
    result = compare({"a": a, "b": b, "same": a.copy()}, SCALES, "a")
    json.dumps(result, allow_nan=False)  # plain floats, ints, strings, None and lists only
    assert set(result) == {"reference", "scales", "alpha", "power", "n_episodes", "interval", "arms", "comparisons"}
    assert set(result["comparisons"]) == {"b", "same"}
    assert [row["mean"] for row in result["arms"]["a"]["rows"]] == pytest.approx([0.5, 0.4, 0.5])
    better = result["comparisons"]["b"]
    assert better["auc"]["difference"] == pytest.approx((0.30 + 0.29 + 0.29) / 3)
    assert better["auc"]["verdict"] == "better"
    assert 0 < better["auc"]["detectable"] < better["auc"]["difference"]
    assert better["n_seed_pairs"] == 3
    b01 = 30 + 29 + 29  # episodes only B solves, pooled over the three seed pairs
    for row in better["success"]:
        assert row["verdict"] == "better"
        assert (row["mcnemar_screen"]["b01"], row["mcnemar_screen"]["b10"]) == (b01, 0)
        assert row["mcnemar_screen"]["p_value"] == pytest.approx(2 * 0.5**b01)
    for row in result["comparisons"]["same"]["success"]:
        assert row["verdict"] == "no detectable difference"
        assert row["mcnemar_screen"]["p_value"] == 1.0
    assert result["arms"]["b"]["auc"]["seed_sd"] == pytest.approx(np.std([0.30, 0.29, 0.29], ddof=1) + 0, abs=1e-12)


def test_compare_one_seed_has_no_verdict_and_a_fixed_arm_has_no_seed_term():
    a, b = flipped_pair(30)
    result = compare({"a": a, "one": b[:1], "expert": b[:1]}, SCALES, "a", fixed=["expert"])
    assert result["comparisons"]["one"]["auc"]["verdict"] == NO_INTERVAL
    assert result["arms"]["one"]["rows"][0]["low"] is None
    assert result["arms"]["expert"]["fixed"] is True
    assert result["comparisons"]["expert"]["auc"]["verdict"] == "better"
    with pytest.raises(LatentFBError) as err:
        compare({"a": a, "b": b}, SCALES, "a", fixed=["c"])
    assert err.value.key == "fixed"


def test_training_seed_spread_widens_the_interval():
    rng = np.random.default_rng(7)
    reference = random_arm(rng, [0.5, 0.5, 0.5])
    alike = random_arm(rng, [0.5, 0.5, 0.5])
    scattered = random_arm(rng, [0.9, 0.1, 0.5])  # very different models, same mean 0.5
    result = compare({"ref": reference, "alike": alike, "scattered": scattered}, SCALES, "ref")
    assert width(result["comparisons"]["scattered"]["auc"]) > 2 * width(result["comparisons"]["alike"]["auc"])
    assert width(result["arms"]["scattered"]["auc"]) > 2 * width(result["arms"]["alike"]["auc"])


def test_same_models_difference_is_the_crossed_interval_of_the_difference_table():
    """A variant of the same models: the seed spread both arms share cancels, which compare's crossed design (the
    arms' seeds as independent draws) cannot know, so its interval is the wider."""
    rng = np.random.default_rng(11)
    base = random_arm(rng, [0.9, 0.2, 0.55])  # models that differ a lot
    flips = rng.random(base.shape) < 0.1  # the variant changes a tenth of the episodes' outcomes, up or down
    variant = np.where(flips, 1 - base, base)
    got = same_models_difference(variant, base, SCALES)
    table = np.einsum("tse,s->te", (variant - base).astype(float), auc_weights(SCALES))
    expected = crossed_interval(table, bounds=(-1.0, 1.0))
    assert (got["auc"]["difference"], got["auc"]["low"], got["auc"]["high"]) == pytest.approx(
        (expected["mean"], expected["low"], expected["high"]), rel=1e-12)  # fmt: skip
    s0 = crossed_interval((variant - base)[:, 0].astype(float), bounds=(-1.0, 1.0))
    assert (got["success"][0]["low"], got["success"][0]["high"]) == pytest.approx((s0["low"], s0["high"]), rel=1e-12)
    crossed = compare({"base": base, "variant": variant}, SCALES, "base")["comparisons"]["variant"]["auc"]
    assert width(got["auc"]) < width(crossed) / 3
    # what the paired design detects (the tuning rule's bar): from the same interval's SE and degrees of freedom
    assert got["auc"]["detectable"] == pytest.approx(detectable_difference(expected["se"], expected["df"]), rel=1e-12)
    assert got["auc"]["detectable"] < crossed["detectable"] / 3
    with pytest.raises(LatentFBError, match="b: expected the same models and episodes as a"):
        same_models_difference(variant[:2], base, SCALES)


# --- bad input ---------------------------------------------------------------------------------------


def bad_inputs() -> list:
    good = np.zeros((2, 3, 10), dtype=np.int64)
    half = good.astype(float)
    half[0, 0, 0] = 0.5
    two = good.copy()
    two[1, 2, 3] = 2
    return [
        ({"a": good, "b": np.zeros((2, 4, 10))}, SCALES, "a", "arms[b]"),  # S mismatch
        ({"a": good, "b": np.zeros((2, 3, 11))}, SCALES, "a", "arms[b]"),  # E mismatch
        ({"a": good, "b": half}, SCALES, "a", "arms[b]"),  # non-binary
        ({"a": two, "b": good}, SCALES, "a", "arms[a]"),  # non-binary
        ({"a": good, "b": np.zeros((3, 10))}, SCALES, "a", "arms[b]"),  # no training-seed axis
        ({"a": good, "b": good}, SCALES, "c", "reference"),  # unknown reference
        ({"a": good, "b": good}, [0.0, 0.1, 0.05], "a", "scales"),  # not increasing
    ]


@pytest.mark.parametrize(("arms", "scales", "reference", "key"), bad_inputs())
def test_bad_input_names_the_key(arms, scales, reference, key):
    with pytest.raises(LatentFBError) as err:
        compare(arms, scales, reference)
    assert err.value.key == key


def test_bad_input_of_the_small_functions():
    with pytest.raises(LatentFBError) as err:
        mcnemar_exact(np.zeros(5, dtype=bool), np.zeros(6, dtype=bool))
    assert err.value.key == "b"
    with pytest.raises(LatentFBError) as err:
        mcnemar_exact(np.array([0, 1, 2]), np.array([0, 1, 1]))
    assert err.value.key == "a"
    with pytest.raises(LatentFBError) as err:
        holm([0.1, 1.5])
    assert err.value.key == "p_values"
    with pytest.raises(LatentFBError) as err:
        auc_of_curves(SCALES, np.zeros((2, 4)))
    assert err.value.key == "success_rate"
    with pytest.raises(LatentFBError) as err:
        compare({"a": np.zeros((2, 3, 10))}, SCALES, "a", alpha=1.5)
    assert err.value.key == "alpha/power"


def test_intervals_stay_inside_the_possible_values():
    a = np.ones((3, 3, 20), dtype=np.int64)
    b = a.copy()
    b[0] = 0  # one seed of B fails everything: a huge seed spread, a mean of 2/3
    result = compare({"a": a, "b": b}, SCALES, "a")
    assert result["arms"]["b"]["auc"]["low"] == 0.0  # mean ± t·SE would reach far below 0
    assert result["comparisons"]["b"]["auc"]["low"] == -1.0
    assert crossed_interval(b[:, 0], bounds=(0.0, 1.0))["high"] == 1.0


def test_sd_interval_covers_the_true_sd_of_normal_draws_at_four_seeds():
    """The chi-square interval of an SD from 4 values (the reliability run's seed count) covers the true SD in ~95%
    of simulated runs, and is wide: a factor of > 5 between its ends."""
    from lerobot_latentfb.evaluation.paired import sd_interval

    rng = np.random.default_rng(0)
    true_sd, covered = 0.09, 0
    for _ in range(2000):
        low, high = sd_interval(rng.normal(0.75, true_sd, size=4))
        covered += low <= true_sd <= high
    assert 0.93 <= covered / 2000 <= 0.97
    low, high = sd_interval([0.1, 0.2, 0.3, 0.4])
    assert high / low > 5 and low < np.std([0.1, 0.2, 0.3, 0.4], ddof=1) < high
    assert sd_interval([0.5]) == (None, None)


# a bimodal arm: its collapse count with the exact interval of the rate, and the other seeds' mean


@pytest.mark.parametrize("k,n", [(0, 8), (1, 8), (2, 8), (8, 8), (3, 14), (0, 16), (5, 5)])
def test_clopper_pearson_matches_scipy_exact_interval(k, n):
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    assert clopper_pearson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


def test_zero_collapsed_of_sixteen_bounds_the_rate_at_seventeen_percent():
    """The issue's "0 in 16 bounds the collapse rate at 17%": the one-sided 95% upper bound (the two-sided
    interval at alpha = 0.1) is 1 − 0.05^(1/16) ≈ 17.1%."""
    assert clopper_pearson(0, 16, alpha=0.1)[1] == pytest.approx(1 - 0.05 ** (1 / 16), rel=1e-9)
    assert clopper_pearson(0, 16, alpha=0.1)[1] == pytest.approx(0.171, abs=5e-4)


def test_collapse_summary_splits_an_arm_into_its_two_groups():
    success0 = [1.0, 0.95, 0.6, 0.99, 0.92]
    auc = [0.85, 0.58, 0.3, 0.9, 0.8]  # seed 1: success fine but AUC below 60; seed 2: both below
    s = collapse_summary(success0, auc)
    assert (s["n_seeds"], s["collapsed"], s["collapsed_seeds"]) == (5, 2, [1, 2])
    assert s["good_seed_auc"] == pytest.approx((0.85 + 0.9 + 0.8) / 3)
    assert (s["rate_low"], s["rate_high"]) == clopper_pearson(2, 5)
    assert collapse_summary([0.5], [0.2])["good_seed_auc"] is None
    with pytest.raises(LatentFBError, match="success0, auc"):
        collapse_summary([1.0, 1.0], [0.9])
    with pytest.raises(LatentFBError, match="k, n"):
        clopper_pearson(3, 2)


def test_compare_reports_each_trained_arm_collapse_count():
    rng = np.random.default_rng(0)
    good = (rng.random((3, 3, 50)) < 0.95).astype(float)
    arm = good.copy()
    arm[1] = 0.0  # one collapsed seed
    c = compare({"a": arm, "b": good, "expert": good[:1]}, [0.0, 0.1, 0.2], reference="b", fixed=["expert"])
    assert c["arms"]["a"]["collapse"]["collapsed_seeds"] == [1]
    assert c["arms"]["b"]["collapse"]["collapsed"] == 0 and c["arms"]["expert"]["collapse"] is None
    assert compare({"a": arm, "b": good}, [0.1, 0.2, 0.3], reference="b")["arms"]["a"]["collapse"] is None  # no σ=0
    json.dumps(c)


def seeds_at(rates: list[float], n_scales: int = 4, episodes: int = 200, seed: int = 0) -> np.ndarray:
    """success[T, S, E]: training seed t succeeds with probability rates[t] at every σ of the grid."""
    rng = np.random.default_rng(seed)
    return (rng.random((len(rates), n_scales, episodes)) < np.asarray(rates)[:, None, None]).astype(float)


def test_the_collapse_fix_rule_adopts_fewer_collapses_at_a_good_seed_auc_not_worse():
    grid = [0.0, 0.1, 0.2, 0.3]
    default = seeds_at([0.3, 0.95, 0.96, 0.94, 0.2, 0.95, 0.96, 0.95])  # 2 of 8 collapsed
    fixed = seeds_at([0.95, 0.96, 0.94, 0.95, 0.96, 0.95, 0.94, 0.96], seed=1)
    rule = collapse_fix_rule(fixed, default, grid)
    assert rule["collapsed"] == (0, 2) and rule["good_seeds"] == (8, 6) and rule["adopted"]
    assert rule["low"] <= rule["difference"] <= rule["high"] and abs(rule["difference"]) < 0.02
    worse = fixed.copy()  # no collapse, and about 8 points worse on the noisy part of the grid
    worse[:, 1:] = seeds_at([0.85] * 8, n_scales=3, seed=2)
    rule_worse = collapse_fix_rule(worse, default, grid)
    assert rule_worse["collapsed"][0] < 2 and rule_worse["low"] < -0.03 and not rule_worse["adopted"]
    same = seeds_at([0.3, 0.95, 0.96, 0.94, 0.2, 0.95, 0.96, 0.95], seed=3)  # as many collapses
    assert collapse_fix_rule(same, default, grid)["collapsed"] == (2, 2)
    assert not collapse_fix_rule(same, default, grid)["adopted"]
    with pytest.raises(LatentFBError, match=r"scales.*starts at σ = 0"):
        collapse_fix_rule(fixed, default, [0.1, 0.2, 0.3, 0.4])


def test_a_baseline_takes_its_best_point_estimate_with_no_tie_rule():
    """The chosen candidate has the highest mean AUC (trapezoid over σ, by hand in float64), even by a hair and with
    an interval that overlaps the others' widely: no margin handicaps a baseline."""
    grid = [0.0, 0.1, 0.2, 0.3]
    default = seeds_at([0.80, 0.82, 0.81])
    slightly = seeds_at([0.81, 0.83, 0.82], seed=1)  # about +1 point: far inside any interval at 3 seeds
    worse = seeds_at([0.5, 0.6, 0.55], seed=2)
    rule = best_point_rule({"default": default, "slightly": slightly, "worse": worse}, grid)
    by_hand = {}
    for name, x in {"default": default, "slightly": slightly, "worse": worse}.items():
        curves = x.mean(axis=2)  # (T, S) success per seed and σ
        per_seed = [sum((c[i] + c[i + 1]) / 2 * (grid[i + 1] - grid[i]) for i in range(3)) / 0.3 for c in curves]
        by_hand[name] = float(np.mean(per_seed))
    assert {k: r["auc"] for k, r in rule["rows"].items()} == pytest.approx(by_hand, abs=1e-12)
    assert rule["chosen"] == max(by_hand, key=by_hand.get) == "slightly"
    assert rule["rows"]["worse"]["per_seed_auc"] == pytest.approx(
        [float(auc_of_curves(grid, c)) for c in worse.mean(axis=2)]
    )
    with pytest.raises(LatentFBError, match="arms"):
        best_point_rule({}, grid)


def test_the_one_seed_tuning_rule_takes_a_baselines_best_and_a_departure_only_on_its_interval():
    """One model per candidate, on the same 400 tuning episodes. For LatentFB a candidate replaces the default only
    where its episode-level interval lies above 0, never on 'detectable': +5 points (50 episodes gained, 30 lost)
    wins with its interval above 0 though below its 80%-power resolution. A baseline takes the highest AUC, however
    small its lead."""
    grid = [0.0, 0.1, 0.2, 0.3]
    default = np.ones((1, 4, 400))
    plus5 = default.copy()
    default[0, :, :50] = 0  # 50 episodes only the candidate solves
    plus5[0, :, 50:80] = 0  # 30 only the default solves
    hair = default.copy()
    hair[0, 1, 0] = 1.0  # one episode at one σ more: a lead far inside its interval
    rule = tuning_rule({"default": default, "plus5": plus5}, grid, "default")
    row = rule["rows"]["plus5"]
    assert row["gain"] == pytest.approx(0.05) and row["low"] > 0 and row["gain"] < row["detectable"]
    assert row["wins"] and rule["chosen"] == "plus5"
    assert tuning_rule({"default": default, "hair": hair}, grid, "default")["chosen"] == "default"
    assert tuning_rule({"default": default, "hair": hair}, grid, "default", baseline=True)["chosen"] == "hair"
    both = tuning_rule({"default": default, "plus5": plus5, "hair": hair}, grid, "default", baseline=True)
    assert both["chosen"] == "plus5"

"""Paired statistics for matched episode seeds, each checked against an independent computation."""

import json
import math
from statistics import NormalDist

import numpy as np
import pytest

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.paired import (
    auc_of_curves,
    compare,
    holm,
    mcnemar_exact,
    mcnemar_seed_pairs,
    minimum_detectable_difference,
    paired_bootstrap,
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


# --- Holm, verdict, MDD ------------------------------------------------------------------------------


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


def test_minimum_detectable_difference_inverts_connor_sample_size():
    # Connor's sample size for a paired difference d: n = (z_a·sqrt(ψ) + z_b·sqrt(ψ − d²))² / d².
    z_a, z_b = NormalDist().inv_cdf(0.975), NormalDist().inv_cdf(0.8)
    for p, n, psi in [(0.5, 100, None), (0.7, 200, 0.1), (0.3, 50, 0.3)]:
        d = minimum_detectable_difference(p, n, discordance=psi)
        psi = 2 * p * (1 - p) if psi is None else psi
        n_needed = (z_a * math.sqrt(psi) + z_b * math.sqrt(psi - d**2)) ** 2 / d**2
        assert n_needed == pytest.approx(n, rel=1e-6)
        assert d < (z_a + z_b) * math.sqrt(psi / n)  # the approximation that drops d² is larger
    # p = 0.5, ψ = 0.5, n = 100: the approximation gives 2.8016·sqrt(0.005) = 0.198.
    assert minimum_detectable_difference(0.5, 100) == pytest.approx(0.198, abs=0.01)
    assert minimum_detectable_difference(0.5, 3) == math.inf  # 3 < z² = 3.84: nothing is detectable


# --- bootstrap ---------------------------------------------------------------------------------------


def test_identical_arms_difference_is_zero():
    rng = np.random.default_rng(2)
    a = random_arm(rng, [0.8, 0.4, 0.6])  # T = 3 different seeds: replicates differ, point estimate not
    result = paired_bootstrap({"a": a, "b": a.copy()}, SCALES, "a", n_boot=500)
    diff = result["differences"]["b"]
    assert diff["auc"]["mean"] == 0.0
    assert diff["auc"]["low"] <= 0.0 <= diff["auc"]["high"]
    assert width(diff["auc"]) > 0  # training seeds are resampled independently per arm
    for row in diff["success"]:
        assert row["mean"] == 0.0
        assert row["low"] <= 0.0 <= row["high"]
    assert verdict(diff["auc"]["low"], diff["auc"]["high"]) == "no detectable difference"


def flipped_pair(n_flips: int, n_episodes: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Arm A (T = 1) failing on episodes 0..49 at every σ, and B = A with episodes 0..n_flips−1 made successes."""
    a = np.ones((1, 3, n_episodes), dtype=np.int64)
    a[:, :, :50] = 0
    a[:, 1, 90:] = 0  # some σ-dependence in the curves themselves
    b = a.copy()
    b[:, :, :n_flips] = 1
    return a, b


def test_thirty_flips_is_better_with_interval_around_point_three():
    a, b = flipped_pair(30)
    result = paired_bootstrap({"a": a, "b": b}, SCALES, "a", n_boot=2000, seed=3)
    diff = result["differences"]["b"]
    # Each replicate's difference is (draws of the 30 flipped episodes) / 100 ~ Binomial(100, 0.3) / 100
    # at every σ and so for the AUC: 95% interval ≈ 0.3 ± 1.96·sqrt(0.3·0.7/100) = [0.210, 0.390].
    half = 1.96 * math.sqrt(0.3 * 0.7 / 100)
    for row in [diff["auc"], *diff["success"]]:
        assert row["mean"] == pytest.approx(0.3)
        assert row["low"] == pytest.approx(0.3 - half, abs=0.02)
        assert row["high"] == pytest.approx(0.3 + half, abs=0.02)
        assert verdict(row["low"], row["high"]) == "better"
    assert result["arms"]["a"]["success"][1]["mean"] == pytest.approx(0.4)


def test_pairing_narrows_the_difference_interval():
    rng = np.random.default_rng(4)
    n_episodes, n_boot = 100, 1000
    a = random_arm(rng, [0.5], n_episodes)
    b = a.copy()
    for s in range(3):  # 5 failures of A become successes of B at each σ: strongly correlated arms
        b[0, s, np.flatnonzero(a[0, s] == 0)[:5]] = 1
    paired = paired_bootstrap({"a": a, "b": b}, SCALES, "a", n_boot=n_boot, seed=5)["differences"]["b"]
    # Unpaired bootstrap, written out: each arm's episodes resampled independently.
    ia = rng.integers(0, n_episodes, (n_boot, n_episodes))
    ib = rng.integers(0, n_episodes, (n_boot, n_episodes))
    unpaired = np.stack([b[0, s][ib].mean(axis=1) - a[0, s][ia].mean(axis=1) for s in range(3)], axis=1)  # (n_boot, S)
    low, high = np.quantile(unpaired, [0.025, 0.975], axis=0)
    for s, row in enumerate(paired["success"]):
        assert row["mean"] == pytest.approx(0.05)
        assert width(row) < 0.5 * (high[s] - low[s])
        assert row["low"] >= 0.0  # a paired replicate can only count flipped episodes, never negative


def test_bootstrap_is_deterministic_for_a_seed():
    rng = np.random.default_rng(6)
    arms = {"a": random_arm(rng, [0.5, 0.7]), "b": random_arm(rng, [0.6, 0.6, 0.4])}
    first = paired_bootstrap(arms, SCALES, "a", n_boot=300, seed=11)
    assert paired_bootstrap(arms, SCALES, "a", n_boot=300, seed=11) == first
    assert paired_bootstrap(arms, SCALES, "a", n_boot=300, seed=12) != first


def test_training_seed_level_widens_the_interval():
    rng = np.random.default_rng(7)
    reference = random_arm(rng, [0.5])
    one_seed = random_arm(rng, [0.5])
    three_seeds = random_arm(rng, [0.9, 0.1, 0.5])  # very different models, same mean 0.5
    arms = {"ref": reference, "t1": one_seed, "t3": three_seeds}
    result = paired_bootstrap(arms, SCALES, "ref", n_boot=1000, seed=8)
    # Episode-only sd of a difference ≈ sqrt(2·0.25/100) = 0.07; the seed level adds sd(0.9, 0.1, 0.5)/sqrt(3)
    # ≈ 0.19, so the T = 3 interval is more than twice as wide.
    assert width(result["differences"]["t3"]["auc"]) > 2 * width(result["differences"]["t1"]["auc"])
    assert width(result["arms"]["t3"]["auc"]) > 2 * width(result["arms"]["t1"]["auc"])
    assert result["arms"]["t1"]["ci_ignores_training_seed_variance"] is True
    assert result["arms"]["t3"]["ci_ignores_training_seed_variance"] is False
    assert result["arms"]["t3"]["n_training_seeds"] == 3


# --- compare -----------------------------------------------------------------------------------------


def test_compare_is_json_and_counts_flips():
    a, b = flipped_pair(30)
    same = a.copy()
    result = compare({"a": a, "b": b, "same": same}, SCALES, "a", n_boot=300)
    json.dumps(result, allow_nan=False)  # plain floats, ints, strings and lists only
    assert set(result) == {"reference", "scales", "alpha", "n_boot", "seed", "n_episodes", "arms", "comparisons"}
    assert set(result["arms"]) == {"a", "b", "same"}
    assert set(result["comparisons"]) == {"b", "same"}
    assert [row["mean"] for row in result["arms"]["a"]["rows"]] == pytest.approx([0.5, 0.4, 0.5])
    better = result["comparisons"]["b"]
    assert better["auc"]["verdict"] == "better"
    assert better["n_seed_pairs"] == 1
    p = 2 * 0.5**30  # b01 = 30 (only B solves), b10 = 0
    for row in better["success"]:
        assert row["verdict"] == "better"
        assert (row["mcnemar"]["b01"], row["mcnemar"]["b10"]) == (30, 0)
        assert row["mcnemar"]["p_value"] == pytest.approx(p)
        assert row["mcnemar"]["p_holm"] == pytest.approx(3 * p)  # three equal p-values: all × 3
        assert row["mcnemar"]["per_seed_p_values"] == pytest.approx([p])
    for row in result["comparisons"]["same"]["success"]:
        assert row["verdict"] == "no detectable difference"
        assert row["mcnemar"]["p_value"] == 1.0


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
        paired_bootstrap(arms, scales, reference, n_boot=10)
    assert err.value.key == key
    with pytest.raises(LatentFBError):
        compare(arms, scales, reference, n_boot=10)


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
        minimum_detectable_difference(1.0, 100)
    assert err.value.key == "p"

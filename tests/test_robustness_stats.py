"""Wilson intervals and the robustness AUC against hand-computed values."""

import math

import pytest

from lerobot_latentfb.evaluation.stats import robustness_auc, wilson_interval


@pytest.mark.parametrize(
    ("successes", "n", "low", "high"),
    [
        # p = 0: centre = half = (z²/2n)/(1 + z²/n) = 0.19208 / 1.38416.
        (0, 10, 0.0, 2 * 0.19208 / 1.38416),
        (5, 10, 0.236590, 0.763410),  # symmetric around 0.5
        (8, 10, 0.490157, 0.943319),
        (10, 10, 1 - 2 * 0.19208 / 1.38416, 1.0),  # mirror of 0/10
        (42, 50, 0.714855, 0.916627),  # p = 0.84: centre 0.815741, half-width 0.100886
    ],
)
def test_wilson_matches_hand_values(successes, n, low, high):
    lo, hi = wilson_interval(successes, n)
    assert lo == pytest.approx(low, abs=1e-6)
    assert hi == pytest.approx(high, abs=1e-6)


def test_wilson_formula_and_z():
    # Direct evaluation of (p + z²/2n ± z·sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n) with z = 1 (68%).
    p, n, z = 0.3, 20, 1.0
    centre, half = (p + z**2 / (2 * n)) / (1 + z**2 / n), z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    half /= 1 + z**2 / n
    assert wilson_interval(6, 20, z=1.0) == pytest.approx((centre - half, centre + half))


@pytest.mark.parametrize(("successes", "n"), [(0, 0), (-1, 5), (6, 5)])
def test_wilson_rejects_bad_counts(successes, n):
    with pytest.raises(ValueError):
        wilson_interval(successes, n)


def test_auc_trapezoid_normalised_by_range():
    # Area = 0.1·(1 + 0.5)/2 + 0.2·(0.5 + 0)/2 = 0.125 over a range of 0.3.
    assert robustness_auc([0.0, 0.1, 0.3], [1.0, 0.5, 0.0]) == pytest.approx(0.125 / 0.3)


def test_auc_units_follow_success():
    scales = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3]
    assert robustness_auc(scales, [84.0] * 7) == pytest.approx(84.0)  # flat curve: its own success rate
    # Linear decay 90 → 30 %: the mean of the end points.
    assert robustness_auc(scales, [90 - 200 * s for s in scales]) == pytest.approx(60.0)
    # Range not starting at 0: normalised by its own width (0.2), area 0.2·(0.8 + 0.4)/2.
    assert robustness_auc([0.1, 0.3], [0.8, 0.4]) == pytest.approx(0.6)


@pytest.mark.parametrize(
    ("scales", "success"),
    [([0.0], [1.0]), ([0.0, 0.1], [1.0]), ([0.1, 0.0], [1.0, 0.5]), ([0.1, 0.1], [1.0, 1.0])],
)
def test_auc_rejects_bad_inputs(scales, success):
    with pytest.raises(ValueError):
        robustness_auc(scales, success)

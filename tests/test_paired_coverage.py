"""Coverage of the seed-level intervals (`evaluation/paired.py`), by simulation.

Each simulated study draws two arms with KNOWN training-seed and episode variance: success of seed t on episode e
at noise scale σ is Bernoulli(Φ(μ − κσ + a_t + u_e)), with a_t ~ N(0, sd_seed²) per model (independent between
arms) and u_e ~ N(0, sd_episode²) per episode seed, shared by both arms (the paired design). The true success
curve is E[Φ(μ − κσ + a + u)] = Φ((μ − κσ) / sqrt(1 + sd_seed² + sd_episode²)) in closed form, so the true AUC
difference is exact. The 95% interval must cover it in ≥ 93% of 1000 studies at T = 3 and at T = 8; the
hierarchical bootstrap the reports used before must not (that is what makes this test able to fail).
"""

import numpy as np
import pytest
from scipy.stats import norm

from lerobot_latentfb.evaluation.paired import auc_weights, clopper_pearson, crossed_interval

SCALES = [0.0, 0.1, 0.2, 0.5, 1.0]
N_STUDIES, N_EPISODES = 1000, 100
ARM_A, ARM_B = (1.5, 1.0), (1.2, 1.5)  # (μ, κ): B starts lower and degrades faster; true ΔAUC ≈ −0.13
# (sd of arm A's seeds, sd of the episodes, sd of arm B's seeds): both kinds of variance; unequal seed spreads
# (B's seeds scatter as LatentFB's do on FetchPush); episodes only.
DESIGNS = [(0.5, 1.0, 0.5), (0.3, 0.5, 1.2), (0.0, 1.5, 0.0)]


def true_auc(arm: tuple[float, float], sd_seed: float, sd_episode: float, scales: list[float] = SCALES) -> float:
    mu, kappa = arm
    curve = norm.cdf((mu - kappa * np.asarray(scales)) / np.sqrt(1 + sd_seed**2 + sd_episode**2))
    return float(curve @ auc_weights(scales))


def draw_arm(rng: np.random.Generator, arm: tuple[float, float], sd_seed: float, u: np.ndarray, n_seeds: int,
             scales: list[float] = SCALES) -> np.ndarray:  # fmt: skip
    """(T, E) per-episode AUCs of one arm: its success over the σ grid on each shared episode, trapezoid-weighted."""
    mu, kappa = arm
    a = rng.normal(0.0, sd_seed, n_seeds)
    linear = mu - kappa * np.asarray(scales)[None, :, None] + a[:, None, None] + u[None, None, :]
    success = (rng.random((n_seeds, len(scales), u.size)) < norm.cdf(linear)).astype(float)
    return np.einsum("tse,s->te", success, auc_weights(scales))


def old_hierarchical_bootstrap(rng: np.random.Generator, a: np.ndarray, b: np.ndarray, n_boot: int = 400):
    """The interval the reports used before: episodes resampled jointly, each arm's T seeds resampled, percentiles."""
    counts = lambda n: rng.multinomial(n, np.full(n, 1.0 / n), size=n_boot)  # noqa: E731
    episodes = counts(a.shape[1])
    mean_a = np.einsum("bt,te,be->b", counts(a.shape[0]), a, episodes) / a.size
    mean_b = np.einsum("bt,te,be->b", counts(b.shape[0]), b, episodes) / b.size
    return np.quantile(mean_b - mean_a, [0.025, 0.975])


def coverage(n_seeds: int, design: tuple[float, float, float], with_old: bool = False) -> tuple[float, float]:
    sd_a, sd_episode, sd_b = design
    truth = true_auc(ARM_B, sd_b, sd_episode) - true_auc(ARM_A, sd_a, sd_episode)
    rng = np.random.default_rng(1)
    covered = covered_old = 0
    for _ in range(N_STUDIES):
        u = rng.normal(0.0, sd_episode, N_EPISODES)
        a, b = draw_arm(rng, ARM_A, sd_a, u, n_seeds), draw_arm(rng, ARM_B, sd_b, u, n_seeds)
        d = crossed_interval(b, a)
        covered += d["low"] <= truth <= d["high"]
        if with_old:
            low, high = old_hierarchical_bootstrap(rng, a, b)
            covered_old += low <= truth <= high
    return covered / N_STUDIES, covered_old / N_STUDIES


@pytest.mark.parametrize("n_seeds", [3, 8])
@pytest.mark.parametrize("design", DESIGNS)
def test_seed_level_interval_covers_the_true_difference(n_seeds, design):
    covered, _ = coverage(n_seeds, design)
    assert covered >= 0.93, f"T={n_seeds}, (sd_a, sd_episode, sd_b)={design}: coverage {covered:.3f}"


def test_the_old_bootstrap_undercovers_at_three_seeds():
    covered, covered_old = coverage(3, DESIGNS[1], with_old=True)
    assert covered >= 0.93
    assert covered_old < 0.85, f"the old bootstrap covered {covered_old:.3f}"  # 0.75 measured: far below 95%


def test_an_arm_mean_needs_the_episode_term():
    """One arm whose episodes vary much more than its seeds: the interval of its mean covers the true success only
    with the episode term; a t-interval over the per-seed means alone (all seeds share the episodes) does not."""
    rng = np.random.default_rng(2)
    sd_seed, sd_episode, n_seeds = 0.1, 1.5, 8
    truth = true_auc(ARM_A, sd_seed, sd_episode)
    covered = covered_seeds_only = 0
    for _ in range(N_STUDIES):
        y = draw_arm(rng, ARM_A, sd_seed, rng.normal(0.0, sd_episode, N_EPISODES), n_seeds)
        m = crossed_interval(y)
        covered += m["low"] <= truth <= m["high"]
        per_seed = y.mean(axis=1)
        half = 2.365 * per_seed.std(ddof=1) / np.sqrt(n_seeds)  # t_{7, 0.975}
        covered_seeds_only += abs(per_seed.mean() - truth) <= half
    assert covered / N_STUDIES >= 0.93
    assert covered_seeds_only / N_STUDIES < 0.6


# A bimodal arm: a quarter of its training seeds collapse (LatentFB on FetchPush). Measured here at T = 8 over 3 × 1000
# studies on the benchmark's σ grid: the mean ± t interval covers the arm's true mean in about 89% of them (0.880,
# 0.898, 0.896 by generator seed; 0.93 at T = 16): every study that drew no collapsed seed (0.75⁸ ≈ 10%) misses. So
# the reports give the collapse count with its exact interval (`collapse_summary`) beside the mean.
GRID = [0.0, 0.1, 0.2, 0.3]
GOOD, COLLAPSED = (1.5, 1.0), (-1.5, 1.0)  # (μ, κ): true AUCs ≈ 0.88 and 0.08 at sd_seed 0.3, sd_episode 0.5


def test_the_exact_interval_covers_any_collapse_rate():
    from scipy.stats import binom

    for n in (8, 16):
        bounds = [clopper_pearson(k, n) for k in range(n + 1)]
        for rate in (0.02, 0.1, 0.2, 0.25, 0.5):
            covered = sum(binom.pmf(k, n, rate) for k, (low, high) in enumerate(bounds) if low <= rate <= high)
            assert covered >= 0.95, f"n={n}, rate={rate}: {covered:.4f}"


def test_a_quarter_collapsed_arm_is_undercovered_by_the_mean_interval():
    sd_seed, sd_episode, n_seeds = 0.3, 0.5, 8
    truth = 0.75 * true_auc(GOOD, sd_seed, sd_episode, GRID) + 0.25 * true_auc(COLLAPSED, sd_seed, sd_episode, GRID)
    found = []
    for generator_seed in (1, 2, 3):
        rng, covered = np.random.default_rng(generator_seed), 0
        for _ in range(N_STUDIES):
            u = rng.normal(0.0, sd_episode, N_EPISODES)
            arms = [COLLAPSED if c else GOOD for c in rng.random(n_seeds) < 0.25]
            y = np.concatenate([draw_arm(rng, arm, sd_seed, u, 1, GRID) for arm in arms])
            d = crossed_interval(y)
            covered += d["low"] <= truth <= d["high"]
        found.append(covered / N_STUDIES)
    assert all(0.85 <= c < 0.93 for c in found), f"coverage under a 25% collapse mixture at T=8: {found}"

"""Coverage of the seed-level intervals (`evaluation/paired.py`), by simulation (`benchmarks/coverage.py`).

The committed report (benchmarks/statistics/coverage.json, `latentfb-bench --benchmark=coverage`) measures every
scenario of the grid over several generator seeds, on both σ grids, equal and unequal T and a 25%-collapse mixture;
here its coverages are checked against what each scenario expects (nominal is [0.93, 0.985], so an interval that is
too wide fails as well as one too narrow), two of its rows are recomputed from the code, and the check is shown to
fail on a 99% interval. The hierarchical bootstrap the reports used before must undercover (that is what makes a
coverage check able to fail), and an arm mean needs its episode term.
"""

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom

from lerobot_latentfb.benchmarks import coverage as cov
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.paired import auc_weights, clopper_pearson, crossed_interval

COMMITTED = Path(__file__).resolve().parents[1] / "benchmarks" / "statistics" / cov.RESULTS
N_STUDIES, N_EPISODES = 1000, 100
SCALES = cov.PAPER_GRID


def per_episode_auc(success: np.ndarray, grid: tuple[float, ...] = SCALES) -> np.ndarray:
    return np.einsum("tse,s->te", success, auc_weights(grid))


def old_hierarchical_bootstrap(rng: np.random.Generator, a: np.ndarray, b: np.ndarray, n_boot: int = 400):
    """The interval the reports used before: episodes resampled jointly, each arm's T seeds resampled, percentiles."""
    counts = lambda n: rng.multinomial(n, np.full(n, 1.0 / n), size=n_boot)  # noqa: E731
    episodes = counts(a.shape[1])
    mean_a = np.einsum("bt,te,be->b", counts(a.shape[0]), a, episodes) / a.size
    mean_b = np.einsum("bt,te,be->b", counts(b.shape[0]), b, episodes) / b.size
    return np.quantile(mean_b - mean_a, [0.025, 0.975])


@pytest.fixture(scope="module")
def committed() -> dict:
    return json.loads(COMMITTED.read_text())


def test_the_committed_coverages_are_as_expected(committed):
    """Every row of the committed report: its scenario is the code's (same grid, same order), and its coverage is
    what the scenario expects; the failure names each row that is not, with its coverage."""
    preset = cov.PRESETS[committed["preset"]]
    assert committed["preset_config"] == json.loads(json.dumps(asdict(preset)))
    names = [s.name for s in cov.scenarios(preset.seed_counts)]
    assert [r["name"] for r in committed["rows"]] == names, "rerun `latentfb-bench --benchmark=coverage`"
    expected = {s.name: s.expect for s in cov.scenarios(preset.seed_counts)}
    wrong = [f"{r['name']}: {r['coverage']:.3f}, expected {expected[r['name']]}" for r in committed["rows"]
             if not cov.as_expected(r["coverage"], expected[r["name"]])]  # fmt: skip
    assert not wrong, "\n".join(wrong)
    nominal = [r for r in committed["rows"] if expected[r["name"]] == "nominal"]
    assert len(nominal) >= 20  # the headline designs (8 and 16 seeds, normal seed effects) are checked both ways


@pytest.mark.parametrize("kind", ["difference", "mean"])
def test_a_committed_row_is_reproduced_by_the_code(committed, kind):
    """The too-narrow difference of a widely scattered arm at 8 seeds, and the bimodal arm's mean at 8 seeds,
    recomputed at the committed preset: the same coverages to the last study."""
    preset = cov.PRESETS[committed["preset"]]
    pick = {"difference": lambda s: s.kind == "difference" and s.sd_seed == (1.2, 0.3) and s.seeds == (8, 8)
            and s.grid == cov.BENCHMARK_GRID, "mean": lambda s: s.kind == "mean" and s.collapse_rate > 0
            and s.seeds[0] == 8}[kind]  # fmt: skip
    scenario = next(s for s in cov.scenarios(preset.seed_counts) if pick(s))
    row = next(r for r in committed["rows"] if r["name"] == scenario.name)
    assert cov.measure(scenario, preset)["coverage"] == pytest.approx(row["coverage"], abs=1e-12)


def test_the_check_fails_on_an_interval_that_is_too_wide():
    """A 99.5% interval in a scenario where the 95% one is nominal covers more than 0.985: the check says so."""
    scenario = next(s for s in cov.scenarios(((8, 8),)) if s.kind == "difference" and s.sd_seed == (1.2, 0.3)
                    and s.grid == cov.PAPER_GRID)  # fmt: skip
    assert scenario.expect == "nominal"
    wide = cov.coverage(scenario, 600, generator_seed=1, alpha=0.005)["coverage"]
    nominal = cov.coverage(scenario, 600, generator_seed=1)["coverage"]
    assert cov.reading(wide) == "too wide" and not cov.as_expected(wide, "nominal"), wide
    assert cov.as_expected(nominal, "nominal"), nominal


def test_the_old_bootstrap_undercovers_at_three_seeds():
    scenario = next(s for s in cov.scenarios(((3, 3),)) if s.kind == "difference" and s.sd_seed == (1.2, 0.3)
                    and s.grid == cov.PAPER_GRID)  # fmt: skip
    truth, rng, covered, covered_old = cov.truth(scenario), np.random.default_rng(1), 0, 0
    for _ in range(N_STUDIES):
        u = rng.normal(0.0, scenario.sd_episode, N_EPISODES)
        b, a = (per_episode_auc(cov.draw_success(rng, arm, sd, u, 3, SCALES))
                for arm, sd in zip(scenario.arms, scenario.sd_seed, strict=True))  # fmt: skip
        d = crossed_interval(b, a)
        covered += d["low"] <= truth <= d["high"]
        low, high = old_hierarchical_bootstrap(rng, a, b)
        covered_old += low <= truth <= high
    assert covered / N_STUDIES >= 0.93
    assert covered_old / N_STUDIES < 0.85, f"the old bootstrap covered {covered_old / N_STUDIES:.3f}"  # 0.75 measured


def test_an_arm_mean_needs_the_episode_term():
    """One arm whose episodes vary much more than its seeds: the interval of its mean covers the true success only
    with the episode term; a t-interval over the per-seed means alone (all seeds share the episodes) does not."""
    rng = np.random.default_rng(2)
    sd_seed, sd_episode, n_seeds = 0.1, 1.5, 8
    truth = cov.true_auc(cov.ARM_A, sd_seed, sd_episode, SCALES)
    covered = covered_seeds_only = 0
    for _ in range(N_STUDIES):
        u = rng.normal(0.0, sd_episode, N_EPISODES)
        y = per_episode_auc(cov.draw_success(rng, cov.ARM_A, sd_seed, u, n_seeds, SCALES))
        m = crossed_interval(y)
        covered += m["low"] <= truth <= m["high"]
        per_seed = y.mean(axis=1)
        half = 2.365 * per_seed.std(ddof=1) / np.sqrt(n_seeds)  # t_{7, 0.975}
        covered_seeds_only += abs(per_seed.mean() - truth) <= half
    assert covered / N_STUDIES >= 0.93
    assert covered_seeds_only / N_STUDIES < 0.6


def test_the_exact_interval_covers_any_collapse_rate():
    for n in (8, 16):
        bounds = [clopper_pearson(k, n) for k in range(n + 1)]
        for rate in (0.02, 0.1, 0.2, 0.25, 0.5):
            covered = sum(binom.pmf(k, n, rate) for k, (low, high) in enumerate(bounds) if low <= rate <= high)
            assert covered >= 0.95, f"n={n}, rate={rate}: {covered:.4f}"


def test_the_tiny_preset_runs_and_renders(tmp_path):
    result = cov.run("tiny", tmp_path, tmp_path, "test")
    report = cov.write_report(result, tmp_path).read_text()
    assert (tmp_path / cov.RESULTS).is_file() and len(result["rows"]) == len(cov.scenarios(((3, 8), (8, 8))))
    assert all(r["reading"] in ("nominal", "too narrow", "too wide", "no interval") for r in result["rows"])
    assert "| interval | truth | coverage (pooled)" in report and "## What it means for the reports" in report


@pytest.mark.parametrize("field, value", [("kind", "median"), ("expect", "roughly fine")])
def test_a_scenario_with_an_unknown_kind_or_expectation_is_refused(field, value):
    with pytest.raises(LatentFBError, match=field):
        cov.Scenario(**{"kind": "mean", "seeds": (8, 8), "sd_seed": (0.1, 0.1), "sd_episode": 1.5, field: value})

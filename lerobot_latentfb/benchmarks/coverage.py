"""`latentfb-bench --benchmark=coverage`: how often the reports' 95% intervals cover the truth, by simulation;
writes benchmarks/statistics/coverage.json and coverage.md.

Each simulated study draws arms with KNOWN training-seed and episode variance: success of seed t on episode e at
noise scale σ is Bernoulli(Φ(μ − κσ + a_t + u_e)), with a_t ~ N(0, sd_seed²) per model (independent between arms)
and u_e ~ N(0, sd_episode²) per episode seed, shared by the arms (the paired design). The true success curve is
E[Φ(μ − κσ + a + u)] = Φ((μ − κσ) / sqrt(1 + sd_seed² + sd_episode²)) in closed form (`true_auc`), so the truth
an interval should cover is exact, computed apart from the interval code.

A bimodal arm (LatentFB on FetchPush: a quarter of its seeds collapse) draws each seed from one of two such
components. Its scenarios measure each of the intervals the reports give for it: the mean ± t over all seeds
(centred between the groups: known to cover less than 95%), the collapse rate's Clopper–Pearson interval and the
good seeds' mean (`paired.collapse_summary`), and the good-seed difference of the collapse-fix rule.

A coverage reads `nominal` in [NOMINAL_LOW, NOMINAL_HIGH]; below it is too narrow (the interval claims differences
that are not there), above too wide (it hides differences that are). Each scenario states what the intervals are
expected to do (`EXPECTATIONS`, with the reason where it is not nominal); the report and tests/test_paired_coverage
check the measured coverage against it.
"""

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import norm
from tqdm import tqdm

from lerobot_latentfb.benchmarks.core import Benchmark, save, write_lines
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.paired import (
    auc_weights,
    clopper_pearson,
    collapse_summary,
    crossed_interval,
)
from lerobot_latentfb.provenance import header, provenance, started

RESULTS = "coverage.json"
NOMINAL_LOW, NOMINAL_HIGH = 0.93, 0.985  # a 95% interval's coverage, allowing for the simulation's own error
PAPER_GRID = (0.0, 0.1, 0.2, 0.5, 1.0)  # a wide σ grid: the difference grows with σ
BENCHMARK_GRID = (0.0, 0.1, 0.2, 0.3)  # the FetchPush benchmarks' σ grid
ARM_A, ARM_B = (1.5, 1.0), (1.2, 1.5)  # (μ, κ): B starts lower and degrades faster
GOOD, COLLAPSED = (2.5, 1.0), (-1.5, 1.0)  # a bimodal arm's components: true AUCs ≈ 0.96 and 0.08 on the grid
KINDS = ("difference", "mean", "collapse rate", "good-seed mean", "good-seed difference")
EXPECTATIONS = {  # what a scenario's coverage should be → the test of a measured coverage
    "nominal": lambda c: NOMINAL_LOW <= c <= NOMINAL_HIGH,
    "conservative": lambda c: c >= NOMINAL_LOW,  # never too narrow, may be wide
    "too narrow": lambda c: c < NOMINAL_LOW,  # a known shortfall, stated in the report
    "at the boundary": lambda c: True,  # reported, no claim either way
}


@dataclass(frozen=True)
class Scenario:
    kind: str  # one of KINDS: which interval is checked
    seeds: tuple[int, int]  # training seeds (T) of arm b and of arm a (a unused by the one-arm kinds)
    sd_seed: tuple[float, float]  # the seed effects' SD in arm b, in arm a
    sd_episode: float  # the shared episode effects' SD
    grid: tuple[float, ...] = BENCHMARK_GRID
    arms: tuple[tuple[float, float], tuple[float, float]] = (ARM_B, ARM_A)  # (μ, κ) of b, of a
    collapse_rate: float = 0.0  # the chance that a seed of arm b is drawn from COLLAPSED instead of arms[0]
    expect: str = "nominal"  # one of EXPECTATIONS

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise LatentFBError("kind", f"one of {list(KINDS)}", repr(self.kind), "name the interval to check")
        if self.expect not in EXPECTATIONS:
            raise LatentFBError("expect", f"one of {list(EXPECTATIONS)}", repr(self.expect),
                                "say what the coverage should be")  # fmt: skip

    @property
    def name(self) -> str:
        if self.kind in ("mean", "collapse rate", "good-seed mean"):  # one arm
            seeds = f"T={self.seeds[0]}, sd_seed {self.sd_seed[0]:g}"
        else:
            seeds = f"T={self.seeds[0]} vs {self.seeds[1]}, sd_seed {self.sd_seed[0]:g} / {self.sd_seed[1]:g}"
        mix = f", {self.collapse_rate:.0%} collapse" if self.collapse_rate else ""
        return f"{self.kind}: {seeds}, sd_episode {self.sd_episode:g}, σ grid {list(self.grid)}{mix}"


def scenarios(seed_counts: tuple[tuple[int, int], ...]) -> list[Scenario]:
    """The checked grid: a difference and an arm mean under normal seed effects (both kinds of variance; unequal
    seed spreads, as LatentFB's and MDN's on FetchPush; episodes only), at each (T_b, T_a) of `seed_counts` (equal
    and unequal) and on both σ grids; then the intervals of a bimodal arm at 25% collapse. The expectations:
    - an arm with 3 seeds: conservative (Hsu's df, min(T) − 1 = 2, is chosen to hold up under unequal spreads);
    - a widely scattered arm (sd_seed 1.2) on the short benchmark grid, below 16 seeds: too narrow. Its per-seed AUCs
      pile up near 0 and 1 (skewed), which a t interval over 3–8 of them does not capture;
    - a bimodal arm's mean at 8 seeds: too narrow, centred between its groups (the reports give the groups instead);
      its good seeds' mean at 8 seeds: too narrow, the truth near the ceiling of 1; at 16 seeds both at the boundary;
    - the collapse rate's Clopper–Pearson interval: conservative (exact, so at least 95% for a discrete count)."""
    designs = [((0.5, 0.5), 1.0), ((1.2, 0.3), 0.5), ((0.0, 0.0), 1.5)]
    out = []
    for grid in (PAPER_GRID, BENCHMARK_GRID):
        for t in seed_counts:
            for sd_seed, sd_episode in designs:
                skewed = sd_seed[0] > 1 and grid == BENCHMARK_GRID and min(t) < 16
                expect = "too narrow" if skewed else "conservative" if min(t) <= 3 else "nominal"
                out.append(Scenario("difference", t, sd_seed, sd_episode, grid, expect=expect))
            out.append(Scenario("mean", t, (0.1, 0.1), 1.5, grid))  # episodes vary more than seeds
    for t in sorted({t for t, _ in seed_counts if t >= 8}):
        mix = {"sd_seed": (0.2, 0.2), "sd_episode": 0.5, "arms": (GOOD, GOOD), "collapse_rate": 0.25}
        short = "too narrow" if t < 16 else "at the boundary"
        out.append(Scenario("mean", (t, t), **mix, expect=short))
        out.append(Scenario("collapse rate", (t, t), **mix, expect="conservative"))
        out.append(Scenario("good-seed mean", (t, t), **mix, expect=short))
        out.append(Scenario("good-seed difference", (t, t), **{**mix, "arms": (GOOD, (2.2, 1.0))}))
    return out


def true_auc(arm: tuple[float, float], sd_seed: float, sd_episode: float, grid: tuple[float, ...]) -> float:
    """The trapezoid AUC of the closed-form mean success curve Φ((μ − κσ) / sqrt(1 + sd_seed² + sd_episode²))."""
    mu, kappa = arm
    curve = norm.cdf((mu - kappa * np.asarray(grid)) / np.sqrt(1 + sd_seed**2 + sd_episode**2))
    return float(curve @ auc_weights(grid))


def draw_success(rng: np.random.Generator, arm: tuple[float, float], sd_seed: float, u: np.ndarray, n_seeds: int,
                 grid: tuple[float, ...]) -> np.ndarray:  # fmt: skip
    """success[T, S, E] of 0/1 of one arm: each of `n_seeds` models on the shared episodes `u` over the σ grid."""
    mu, kappa = arm
    a = rng.normal(0.0, sd_seed, n_seeds)
    linear = mu - kappa * np.asarray(grid)[None, :, None] + a[:, None, None] + u[None, None, :]
    return (rng.random((n_seeds, len(grid), u.size)) < norm.cdf(linear)).astype(float)


def draw_bimodal(rng: np.random.Generator, s: Scenario, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arm b's success[T, S, E], each seed from COLLAPSED with chance `collapse_rate`, and which seeds were."""
    collapsed = rng.random(s.seeds[0]) < s.collapse_rate
    rows = [draw_success(rng, COLLAPSED if c else s.arms[0], s.sd_seed[0], u, 1, s.grid) for c in collapsed]
    return np.concatenate(rows), collapsed


def truth(s: Scenario) -> float:
    """What the scenario's interval should cover."""
    b, a = (true_auc(arm, sd, s.sd_episode, s.grid) for arm, sd in zip(s.arms, s.sd_seed, strict=True))
    if s.kind == "difference":
        return b - a
    if s.kind == "mean":
        collapsed = true_auc(COLLAPSED, s.sd_seed[0], s.sd_episode, s.grid)
        return (1 - s.collapse_rate) * b + s.collapse_rate * collapsed
    if s.kind == "collapse rate":
        return s.collapse_rate
    return b if s.kind == "good-seed mean" else b - a


def one_study(rng: np.random.Generator, s: Scenario, n_episodes: int, alpha: float) -> tuple[float, float] | None:
    """One simulated study's interval for the scenario; None where it gives none (a group with fewer than 2 seeds)."""
    u = rng.normal(0.0, s.sd_episode, n_episodes)
    weights = auc_weights(s.grid)
    per_episode = lambda x: np.einsum("tse,s->te", x, weights)  # noqa: E731  (T, E) per-episode AUCs
    if s.collapse_rate:
        b, _ = draw_bimodal(rng, s, u)
        summary = collapse_summary(b[:, 0].mean(axis=1), per_episode(b).mean(axis=1))
        if s.kind == "collapse rate":
            return clopper_pearson(summary["collapsed"], summary["n_seeds"], alpha)
        good = np.delete(per_episode(b), summary["collapsed_seeds"], axis=0)
        if s.kind == "mean":
            d = crossed_interval(per_episode(b), alpha=alpha, bounds=(0.0, 1.0))
        elif s.kind == "good-seed mean":
            d = crossed_interval(good, alpha=alpha, bounds=(0.0, 1.0))
        else:  # the other arm has no collapse: its seeds are all good
            a = per_episode(draw_success(rng, s.arms[1], s.sd_seed[1], u, s.seeds[1], s.grid))
            d = crossed_interval(good, a, alpha, bounds=(-1.0, 1.0))
    elif s.kind == "mean":
        d = crossed_interval(per_episode(draw_success(rng, s.arms[0], s.sd_seed[0], u, s.seeds[0], s.grid)),
                             alpha=alpha, bounds=(0.0, 1.0))  # fmt: skip
    else:
        b = per_episode(draw_success(rng, s.arms[0], s.sd_seed[0], u, s.seeds[0], s.grid))
        a = per_episode(draw_success(rng, s.arms[1], s.sd_seed[1], u, s.seeds[1], s.grid))
        d = crossed_interval(b, a, alpha, bounds=(-1.0, 1.0))
    return None if d["low"] is None else (d["low"], d["high"])


def coverage(s: Scenario, n_studies: int, generator_seed: int, n_episodes: int = 100, alpha: float = 0.05) -> dict:
    """The share of `n_studies` studies whose interval covers the truth, and how many gave none."""
    rng = np.random.default_rng(generator_seed)
    target, covered, none = truth(s), 0, 0
    for _ in range(n_studies):
        interval = one_study(rng, s, n_episodes, alpha)
        if interval is None:
            none += 1
        else:
            covered += interval[0] <= target <= interval[1]
    given = n_studies - none
    return {"coverage": covered / given if given else None, "studies": given, "no_interval": none}


def reading(value: float | None) -> str:
    """nominal, too narrow or too wide against [NOMINAL_LOW, NOMINAL_HIGH]."""
    if value is None:
        return "no interval"
    return "too narrow" if value < NOMINAL_LOW else "too wide" if value > NOMINAL_HIGH else "nominal"


def as_expected(value: float | None, expect: str) -> bool:
    """Whether a measured coverage is what the scenario expects (`EXPECTATIONS`)."""
    return value is not None and EXPECTATIONS[expect](value)


@dataclass(frozen=True)
class Preset:
    n_studies: int = 1000  # simulated studies per scenario and generator seed
    generator_seeds: tuple[int, ...] = (1, 2, 3, 4)  # each scenario's coverage is stated per seed and pooled
    seed_counts: tuple[tuple[int, int], ...] = ((3, 3), (8, 8), (16, 16), (3, 8), (8, 16))  # (T_b, T_a)
    n_episodes: int = 100  # episodes per σ (the FetchPush benchmarks run 50–100)
    alpha: float = 0.05


PRESETS = {
    "default": Preset(),  # the committed benchmarks/statistics/coverage.md (about 10 min on one core)
    "tiny": Preset(n_studies=20, generator_seeds=(1,), seed_counts=((3, 8), (8, 8)), n_episodes=20),  # tests
}


def measure(s: Scenario, preset: Preset) -> dict[str, Any]:
    """One scenario's row: its coverage at each generator seed, pooled over them, and its reading."""
    per_seed = [coverage(s, preset.n_studies, g, preset.n_episodes, preset.alpha) for g in preset.generator_seeds]
    given = sum(c["studies"] for c in per_seed)
    pooled = sum(c["coverage"] * c["studies"] for c in per_seed if c["coverage"] is not None) / given if given else None
    return {"scenario": asdict(s), "name": s.name, "truth": truth(s), "per_generator_seed": per_seed,
            "coverage": pooled, "reading": reading(pooled), "expect": s.expect,
            "as_expected": as_expected(pooled, s.expect)}  # fmt: skip


def run(preset_name: str, output_dir: Path, work_dir: Path, command: str, launcher: str = "local") -> dict[str, Any]:
    """Every scenario at every generator seed; one process (numpy only, fast enough)."""
    preset, start = PRESETS[preset_name], started()
    rows = [measure(s, preset) for s in tqdm(scenarios(preset.seed_counts), desc="coverage scenarios")]
    result = {"benchmark": "coverage", "preset": preset_name, "preset_config": asdict(preset),
              **provenance(command, start), "nominal": [NOMINAL_LOW, NOMINAL_HIGH], "rows": rows,
              "status": "current"}  # fmt: skip
    return save(result, output_dir, RESULTS)


def write_report(result: dict[str, Any], output_dir: Path) -> Path:
    """coverage.md: per scenario, the pooled coverage, the per-seed range, and whether it is what the reports rely
    on; the lines that are not come first."""
    rows, (low, high) = result["rows"], result["nominal"]
    cfg = result["preset_config"]
    misses = [r for r in rows if not r["as_expected"]]
    lines = ["# Coverage of the reports' 95% intervals, by simulation", "", *header(result, RESULTS),
             f"- {cfg['n_studies']} studies per scenario and generator seed {cfg['generator_seeds']}, "
             f"{cfg['n_episodes']} episodes per σ; the model and the truth: `lerobot_latentfb/benchmarks/coverage.py`",
             f"- nominal: coverage in [{low}, {high}]; below is too narrow (claims differences that are not there), "
             "above too wide (hides differences that are)", "",
             f"**{len(rows) - len(misses)} of {len(rows)} scenarios read as expected.**"
             + ("" if not misses else " Not as expected: " + "; ".join(f"{r['name']} ({r['reading']}, expected "
                                                           f"{r['expect']})" for r in misses)),
             "", "| interval | truth | coverage (pooled) | per generator seed | reading | expected | as expected |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        per = [c["coverage"] for c in r["per_generator_seed"] if c["coverage"] is not None]
        spread = f"{min(per):.3f}–{max(per):.3f}" if per else "—"
        value = "—" if r["coverage"] is None else f"{r['coverage']:.3f}"
        lines.append(
            f"| {r['name']} | {r['truth']:.3f} | {value} | {spread} | {r['reading']} | {r['expect']} | "
            f"{'yes' if r['as_expected'] else '**no**'} |"
        )
    lines += ["", "## What it means for the reports", "",
              "- The seed-level interval of a difference or a mean is nominal at 8 and 16 seeds per arm when the seed "
              "effects are roughly normal, on both σ grids, for equal and unequal seed counts.",
              "- With 3 seeds it is conservative (wider than 95%) except where one arm's seeds scatter widely.",
              "- **Where one arm's seeds scatter widely (LatentFB's on FetchPush), the difference's interval on the "
              "benchmark grid covers less than 95% below 16 seeds**: a verdict whose interval barely excludes 0 is "
              "then weaker than it reads. The headline reruns use 16 LatentFB seeds for this reason too.",
              "- A bimodal arm's mean ± t misses its true mean too often at 8 seeds: the reports give it as its "
              "collapse count with the exact (Clopper–Pearson) interval of the rate, which covers at least 95%, and "
              "its good seeds' mean (`paired.collapse_summary`); the collapse-fix rule's good-seed difference is "
              "nominal."]  # fmt: skip
    return write_lines(lines, output_dir / "coverage.md")


BENCHMARK = Benchmark(
    presets=PRESETS,
    default_preset="default",
    run=run,
    write_report=write_report,
    output_dir=lambda preset: Path("benchmarks/statistics"),
    work_dir=Path("outputs/bench/coverage"),
    results_file=lambda preset: RESULTS,
)

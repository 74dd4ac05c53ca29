"""The FetchPush benchmark pipeline: planning, aggregation, and a tiny real end-to-end run."""

import dataclasses
import json
import os
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import run_rerun_once

from lerobot_latentfb.benchmarks import fetchpush as bench
from lerobot_latentfb.benchmarks import study
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.evaluation.paired import compare
from lerobot_latentfb.reports.fetchpush_report import sample_sd_tables, write_results
from lerobot_latentfb.training import Plateau

ROOT = Path(__file__).parents[1]


def test_plan_shares_identical_runs_between_experiments():
    preset = bench.PRESETS["quick"]
    experiments = bench.plan(preset)
    assert set(experiments) == {"skills", "fractions", "ablation"}
    unique = {r for runs in experiments.values() for r in runs}
    # latentfb(20, 100%) is in all three experiments and mdn(10, 100%) in two, but each is trained once
    assert sum(r == bench.Run("latentfb", 20, 1.0, 0) for r in unique) == 1
    assert (
        bench.Run("mdn", 10, 1.0, 0) in experiments["skills"]
        and bench.Run("mdn", 10, 1.0, 0) in experiments["fractions"]
    )
    assert len(unique) == 9 * 3  # per seed: 4 skills + (bc 25/100, mdn10 25, latentfb20 25) + mdn20, mdn_fb20
    # The ablation's models are the study's (one protocol, one label): quick finds them in the shared cache.
    assert bench.Run("mdn", 20, 1.0, 0).arm.label == "mdn_dart"  # MDN at the study's starting point (the rule)
    assert bench.Run("bc", 1, 0.25, 0).arm.label == "bc_dart_f25"  # BC at the study's starting point (the rule)
    assert bench.PRESETS["quick"].protocol == study.PRESETS["study"].protocol


def test_aggregate_is_mean_and_sample_sd_over_training_seeds():
    runs = [bench.Run("mdn", 10, 1.0, s) for s in (0, 1)]
    per_run = {runs[0].name: {"success": [1.0, 0.5], "auc": 0.75}, runs[1].name: {"success": [0.5, 0.0], "auc": 0.25}}
    table = bench.aggregate(runs, per_run, key=lambda r: r.head)
    sd = 0.5 / 2**0.5  # two values 0.5 apart: sample SD (ddof = 1) = 0.5 / sqrt(2), not the population SD 0.25
    assert table["mdn"]["success0"] == pytest.approx((0.75, sd))
    assert table["mdn"]["auc"] == pytest.approx((0.5, sd))
    assert table["mdn"]["curve"] == [0.75, 0.25] and table["mdn"]["n_models"] == 2
    assert bench.aggregate(runs[:1], per_run, key=lambda r: r.head)["mdn"]["auc"] == (0.75, None)  # one seed: no SD
    # A results.json written before std_ddof held population SDs: the report converts them exactly.
    old = {"tables": {"fractions": {"mdn/1.0": {"success0": [0.75, 0.25], "auc": [0.5, 0.25], "n_models": 2}}}}
    assert sample_sd_tables(old)["fractions"]["mdn/1.0"]["auc"] == pytest.approx([0.5, sd])


@pytest.mark.slow
def test_tiny_benchmark_writes_results_tables_and_plots(tmp_path):
    tiny = bench.Preset(
        n_demos=6, skills_grid=(), fractions=(0.5, 1.0), seeds=(0,), noise_scales=(0.0, 0.3), n_eval_episodes=2,
        experiments=("fractions", "ablation"), val_fraction=0.25, batch_size=32, workers=1,
        plateau=Plateau(eval_every=10, patience=1, min_steps=10, max_steps=20),
    )  # fmt: skip
    out = tmp_path / "results"
    result = bench.run_benchmark("tiny", out, tmp_path / "work", "pytest", preset=tiny)
    saved = json.loads((out / "results.json").read_text())
    assert saved["episode_seeds"] == [bench.EVAL_SEED, bench.EVAL_SEED + 1]
    assert set(saved["tables"]) == {"fractions", "ablation"}
    assert set(saved["tables"]["ablation"]) == {"mdn", "mdn_fb", "latentfb"}
    for run in saved["runs"].values():
        assert len(run["success"]) == 2 and 0 <= run["auc"] <= 1
    md = write_results(result, out).read_text()
    assert "(b) by training-set fraction" in md and "(c) ablation" in md and "## Goals" in md
    # The scripted expert is a reference row under the same noise, which is one std for every model.
    assert saved["expert"]["success"][0] == 1.0 and "scripted expert" in md
    assert saved["noise_reference"]["source"].endswith("clean")  # the clean demos' std, as in the study
    # Every head trained at its shipped defaults, to the plateau criterion (here: its tiny cap).
    assert saved["head_defaults"]["bc"]["hidden_dims"] == [256, 256]
    assert all(run["steps"] <= 20 for run in saved["runs"].values())
    assert saved["runs"]["latentfb_C20_f100_s0"]["arm"] == "latentfb_dart+sample_latent=True"
    assert "reached it before the cap" in md and "sample_latent=True" in md
    # A rerun finds every model and evaluation in the cache and gives the same results.
    again = bench.run_benchmark("tiny", out, tmp_path / "work", "pytest", preset=tiny)
    assert again["runs"] == saved["runs"]
    assert "ΔAUC vs MDN" in md and "[95% CI]" in md  # paired intervals from the per-episode outcomes
    assert (out / "robustness.png").is_file() and (out / "ablation.png").is_file()


@pytest.mark.slow
def test_the_headline_compares_every_head_at_its_defaults_at_the_seed_level(tmp_path):
    """Issue 17 §4's headline at a tiny size: the four heads at their shipped defaults, two training seeds each,
    seed-level comparisons against MDN(20), and the issue's targets (here every model is capped: no verdicts)."""
    tiny = dataclasses.replace(bench.PRESETS["headline"], n_demos=6, seeds=(0, 1), noise_scales=(0.0, 0.3),
                               n_eval_episodes=2, val_fraction=0.25, batch_size=32, workers=1,
                               plateau=Plateau(eval_every=10, patience=1, min_steps=10, max_steps=20))  # fmt: skip
    out = tmp_path / "results"
    result = bench.run_benchmark("headline", out, tmp_path / "work", "pytest", preset=tiny)
    assert set(result["tables"]) == {"headline"} and set(result["tables"]["headline"]) == {
        "latentfb", "mdn_fb", "mdn", "bc"
    }  # fmt: skip
    models = ("latentfb_C20_f100", "mdn_fb_C20_f100", "mdn_C20_f100", "bc_C1_f100")
    assert sorted(result["runs"]) == sorted(f"{m}_s{s}" for m in models for s in (0, 1))
    assert result["runs"]["mdn_C20_f100_s0"]["arm"] == "mdn_dart"  # MDN at its rule-derived defaults
    md = write_results(result, out).read_text()
    section = md.split("## Every head at its shipped defaults, 2 training seeds each")[1].split("## Goals")[0]
    assert all(f"| {label} | 2 |" in section for label in ("LatentFB(20)", "MDN+FB(20)", "BC"))
    assert "| MDN(20) | 2 |" in section and "reference" in section
    # LatentFB's collapse count out of its 2 seeds, as compare counts them
    seeds = np.asarray([result["runs"][f"latentfb_C20_f100_s{s}"]["episode_success"] for s in (0, 1)], float)
    c = compare({"LatentFB(20)": seeds}, result["noise_scales"], "LatentFB(20)")
    k = c["arms"]["LatentFB(20)"]["collapse"]["collapsed"]
    assert f" {k} of 2 [" in section.split("| LatentFB(20) | 2 |")[1].split("\n")[0]
    assert "- LatentFB(20) training-seed SD of the AUC ≤ 3 points: " in md
    assert "- a stretch goal, LatentFB(20) AUC ≥ 90: " in md
    assert "AUC LatentFB(20) − MDN+FB(20) ≥ +0 points" in md and "AUC LatentFB(20) − MDN(20) ≥ +5 points" in md
    assert md.split("## Goals")[1].count("none: a model stopped at the step cap") == 3  # the tiny cap stops all
    assert (out / "robustness.png").is_file()
    # how the episodes fail: the same episodes as the sweeps (each model fails exactly their failed episodes again)
    assert sorted(result["failures"]) == sorted(result["runs"])
    for name, rows in result["failures"].items():
        outcomes = result["runs"][name]["episode_success"]
        assert [r["failed"] for r in rows] == [len(o) - sum(o) for o in outcomes], name
        assert all(0 <= r["left_goal"] <= r["failed"] for r in rows)
    failures = md.split("## How the episodes fail")[1].split("## Where the held-out")[0]
    assert all(f"| {name} | " in failures for name in result["runs"])
    # where each model's held-out action error comes from: every model, BC without skill sources
    assert sorted(result["action_error"]) == sorted(result["runs"])
    assert set(result["action_error"]["bc_C1_f100_s0"]) == {"executed"}
    assert all(e["nearest_skill"] <= e["mean_latent"] for n, e in result["action_error"].items() if "bc_" not in n)
    held_out = md.split("## Where the held-out action error comes from")[1].split("## Goals")[0]
    assert all(f"| {name} | " in held_out for name in result["runs"])


TINY_DEMO = bench.Preset(
    n_demos=6, skills_grid=(), fractions=(), seeds=(0,), noise_scales=(0.0, 0.3), n_eval_episodes=2,
    experiments=("demo",), val_fraction=0.25, batch_size=32, export_checkpoints=True, workers=1,
    plateau=Plateau(eval_every=10, patience=1, min_steps=10, max_steps=20),
)  # fmt: skip


@pytest.fixture(scope="module")
def tiny_demo_models(tmp_path_factory):
    """The demo_models pipeline at a tiny size: LatentFB(20) and MDN(20) trained, evaluated and exported."""
    tmp = tmp_path_factory.mktemp("demo_models")
    return tmp, bench.run_benchmark("tiny", tmp / "models", tmp / "work", "pytest", preset=TINY_DEMO)


RAY_TIMEOUT = 600  # s: 10× the run's time here; it once took over 300 s next to a benchmark on both cores


@pytest.mark.slow
def test_ray_launcher_gives_the_local_pools_results(tiny_demo_models, tmp_path):
    """The same tiny grid through Ray tasks (a local Ray cluster, in a process of its own: a hung cluster is killed
    with it and the run is tried once more) and through the local process pool."""
    _, local = tiny_demo_models
    cmd = [sys.executable, str(ROOT / "tests" / "ray_tiny_benchmark.py"), str(tmp_path / "ray"), str(tmp_path / "w")]
    clean = lambda: [shutil.rmtree(tmp_path / d, ignore_errors=True) for d in ("ray", "w")]  # noqa: E731
    done = run_rerun_once(cmd, {**os.environ, "HF_HUB_OFFLINE": "1"}, RAY_TIMEOUT, "the Ray run", clean)
    assert done.returncode == 0, done.stderr[-3000:]
    remote = json.loads((tmp_path / "ray" / "results.json").read_text())
    local = json.loads(json.dumps(local))  # as JSON gives it back
    assert (tmp_path / "w").is_dir() and local["runs"] and remote["runs"] == local["runs"]
    assert remote["expert"] == local["expert"]
    with pytest.raises(LatentFBError, match="launcher"):
        bench.run_benchmark("tiny", tmp_path / "x", tmp_path / "work_local", "pytest", TINY_DEMO, "slurm")


@pytest.mark.slow
def test_the_demo_evaluates_the_exported_models_as_their_benchmark_did(tiny_demo_models, tmp_path):
    """`make demo`'s pipeline: the exported checkpoints give the outcomes their own run measured (the same episode
    seeds, σ grid and noise reference), a live model is trained and reported apart, and capped models get no
    verdict."""
    made_dir, made = tiny_demo_models
    assert {p.name for p in (made_dir / "models" / "checkpoints").iterdir()} == {*made["runs"], "noise_reference"}
    # As if MDN's shipped lr had changed since the models were made: the demo labels them with their own settings.
    models = tmp_path / "models"
    shutil.copytree(made_dir / "models", models)
    earlier = json.loads((models / "results.json").read_text())
    earlier["head_defaults"]["mdn"]["optimizer_lr"] = 0.123
    (models / "results.json").write_text(json.dumps(earlier))
    live = dataclasses.replace(TINY_DEMO, n_demos=4, export_checkpoints=False)
    demo = bench.run_demo("demo", tmp_path / "demo", tmp_path / "work", "pytest", preset=live, models=models)
    for name, run in made["runs"].items():
        assert demo["runs"][name]["episode_success"] == run["episode_success"], name
        assert demo["runs"][name]["plateau_step"] == run["plateau_step"]
        assert demo["runs"][name]["arm"] == run["arm"]
    assert demo["head_defaults"]["mdn"]["optimizer_lr"] == 0.123 and demo["defaults_changed_since"] == {
        "mdn": ["optimizer_lr"]
    }
    assert demo["expert"] == made["expert"] and demo["models_made_by"]["command"] == "pytest"
    md = write_results(demo, tmp_path / "demo").read_text()
    assert "## Trained live: latentfb_C20_f100_s0 on" in md and "compared with nothing" in md
    assert "**MDN's shipped defaults changed since these models were made** (in optimizer_lr)" in md
    assert "optimizer_lr=0.123" in md  # the settings line: the models' own
    # a user's first page: its goals in their own words, no tracker's numbering
    assert "## Goals" in md and not re.search(r"[Ii]ssue|§\d|Targets|moonshot", md)
    capped = [name for name, run in made["runs"].items() if run["plateau_step"] is None]
    assert capped and "none: a model stopped at the step cap" in md  # the tiny cap stops them
    assert "better" not in md.split("## Trained live")[0].split("| LatentFB(20) |")[1].split("\n")[0]
    with pytest.raises(LatentFBError, match="results.json.*--preset=demo_models"):
        bench.run_demo("demo", tmp_path / "x", tmp_path / "work", "pytest", preset=live, models=tmp_path / "none")


def test_a_cache_root_made_under_another_protocol_is_refused(tmp_path):
    from lerobot_latentfb.benchmarks.fetchpush_arms import open_cache

    protocol = bench.PRESETS["quick"].protocol
    root = open_cache(tmp_path, protocol)
    assert open_cache(tmp_path, protocol) == root  # the same protocol reuses its root
    (root / "protocol.json").write_text(
        (root / "protocol.json").read_text().replace('"batch_size": 256', '"batch_size": 32')
    )
    with pytest.raises(LatentFBError, match="protocol.json.*another --work_dir"):
        open_cache(tmp_path, protocol)


def test_the_committed_demo_models_are_headline_models_and_load():
    """`make demo` evaluates benchmarks/fetchpush/demo_models: the headline's LatentFB(20) and MDN(20) of training
    seeds 0-2, trained under its protocol (the same cache root) at today's shipped defaults, with its episode seeds
    and σ grid; and they load and act here."""
    made = json.loads((ROOT / bench.DEMO_MODELS / "results.json").read_text())
    headline = json.loads((ROOT / "benchmarks" / "fetchpush" / "headline" / "results.json").read_text())
    assert sorted(made["runs"]) == [f"{h}_C20_f100_s{s}" for h in ("latentfb", "mdn") for s in (0, 1, 2)]
    protocol = ("n_demos", "execution_noise", "val_fraction", "batch_size", "plateau")  # what the cache is keyed by
    preset = json.loads(json.dumps(dataclasses.asdict(bench.PRESETS["headline"])))
    assert {k: made["preset_config"][k] for k in protocol} == {k: preset[k] for k in protocol}
    assert made["episode_seeds"] == headline["episode_seeds"] and made["noise_scales"] == headline["noise_scales"]
    today = json.loads(json.dumps({h: bench.HEAD_DEFAULTS[h] for h in made["head_defaults"]}))
    assert made["head_defaults"] == today, "HEAD_DEFAULTS changed since: rerun --preset=demo_models"
    for name, run in made["runs"].items():
        assert run["arm"] == headline["runs"][name]["arm"], name
        assert run["episode_success"] == headline["runs"][name]["episode_success"], name  # the same models
        loaded = load_policy(name, ROOT / bench.DEMO_MODELS / "checkpoints" / name, None, "cpu")
        state = {"observation.state": torch.zeros(2, 28)}  # FetchPush: 25-d robot + object state and the goal
        action = loaded.postprocessor(loaded.policy.select_action(loaded.preprocessor(state)))
        assert action.shape == (2, 3) and torch.isfinite(action).all()

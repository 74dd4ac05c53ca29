"""The FetchPush study: labels and arms (fast), and the tiny preset end to end through latentfb-bench (slow)."""

import json

import pytest

from lerobot_latentfb.benchmarks import fetchpush_arms as pipeline
from lerobot_latentfb.benchmarks import study
from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.evaluation.paired import NO_INTERVAL
from lerobot_latentfb.reports.intervals import CAPPED
from lerobot_latentfb.scripts.bench import main as bench_main


def test_canonical_settings_give_one_label_per_configuration():
    # Values equal to the head's starting point are dropped, the rest sorted: the same model, one label.
    assert pipeline.canonical("latentfb", {"recon_weight": 0.1, "kl_z_weight": 0.1}) == ()
    assert pipeline.canonical("mdn", {"optimizer_lr": 1e-3}) == ()
    a = pipeline.canonical("latentfb", {"recon_weight": 1.0, "kl_z_weight": 1.0})
    b = pipeline.canonical("latentfb", {"kl_z_weight": 1.0, "recon_weight": 1.0})
    assert a == b == (("kl_z_weight", 1.0), ("recon_weight", 1.0))
    model = pipeline.Model("latentfb", "dart", a, 0.25, 2)
    assert model.label == "latentfb_dart_f25_kl_z_weight=1.0_recon_weight=1.0" and model.name.endswith("_s2")
    cfg = LatentFBConfig(head=model.head, **pipeline.settings_for(model))
    assert (cfg.recon_weight, cfg.kl_z_weight, cfg.optimizer_lr) == (1.0, 1.0, 1e-3)


def test_every_head_gets_the_same_tuning_budget_and_the_hypotheses_pair_matched_arms():
    preset = study.PRESETS["study"]
    assert len({len(configs) for configs in preset.tuning.values()}) == 1  # same number per head
    assert set(preset.tuning) == {"bc", "mdn", "mdn_fb", "latentfb"}
    chosen = {h: () for h in preset.tuning}
    pairs = study.main_arms(preset, chosen)
    assert [(a.label, r.label) for a, r in pairs["coverage"]][0] == ("bc_dart", "bc_clean")
    assert pairs["heads_dart"][-1][1] is None  # the scripted expert's row
    assert [a.label for a, _ in pairs["elbo"]] == ["latentfb_dart_kl_z_weight=1.0_recon_weight=1.0"]
    assert pairs["elbo"][0][0].first_seed_only and not pairs["coverage"][0][0].first_seed_only
    labels = [a.label for a, _ in pairs["execution"]]
    assert labels == ["latentfb_dart+sample_latent=True", "latentfb_dart+skill_persistence=1.0",
                      "mdn_fb_dart+sample_action=True", "mdn_fb_dart+skill_persistence=1.0",
                      "mdn_dart+sample_action=True", "mdn_dart+skill_persistence=1.0"]  # fmt: skip
    # Every mixture head gets the same number of execution variants; the head comparison uses the tuned ones.
    assert len({len(v) for v in study.execution_variants(preset).values()}) == 1
    tuned = study.main_arms(preset, chosen, {"latentfb": (("sample_latent", True),)})
    assert tuned["heads_dart"][0][0].label == "latentfb_dart+sample_latent=True"
    assert tuned["heads_dart"][0][1].label == "mdn_dart" and tuned["coverage"][-1][0].label == "latentfb_dart"
    assert study.STUDY_EVAL_SEED != study.TUNING_SEED


@pytest.mark.slow
def test_tiny_study_writes_its_report_and_resumes(tmp_path, capsys):
    out, work = tmp_path / "report", tmp_path / "work"
    args = ["--preset=study_tiny", f"--output_dir={out}", f"--work_dir={work}"]
    bench_main(args)
    result = json.loads((out / "study.json").read_text())
    preset = study.PRESETS["study_tiny"]
    # Tuning chose one configuration per head, on the tuning seeds; the main arms ran on the eval seeds.
    assert set(result["chosen"]) == {"bc", "mdn", "mdn_fb", "latentfb"}
    assert set(result["chosen_execution"]) == {"mdn", "mdn_fb", "latentfb"}  # tuned on the tuning seeds too
    tuned = next(iter(result["tuning"].values()))
    assert tuned["episode_seeds"][0] == study.TUNING_SEED
    elbo = [arm for arm, _ in result["hypotheses"]["elbo"]]  # evaluated with the first training seed only
    for label, arm in result["arms"].items():
        assert arm["episode_seeds"][0] == study.STUDY_EVAL_SEED
        seeds = 1 if label == "expert" or label in elbo else len(preset.seeds)
        assert len(arm["episode_success"]) == seeds  # (T, S, E)
        assert all(len(s) == len(preset.noise_scales) for s in arm["episode_success"])
        assert arm["noise"]["reference_stats"]["source"].endswith("clean")  # one noise definition
    assert result["arms"]["latentfb_dart"]["skill_switches"][0] is not None
    md = (out / "STUDY.md").read_text()
    for heading in ("## Tuning", "## Convergence", "(a) Demonstration coverage", "(c) ELBO balance",
                    "(d) Execution", "## Goals"):  # fmt: skip
        assert heading in md
    verdicts = ("better", "worse", "no detectable difference", CAPPED, NO_INTERVAL)  # tiny models hit their cap
    assert any(f"**{v}**" in md for v in verdicts)
    assert "| rule |" in md  # the tuning rule's choice beside the study's
    assert (out / "learning_curves.png").is_file() and (out / "coverage.png").is_file()
    report = json.loads((out / "study_report.json").read_text())
    assert {r["section"] for r in report} >= {"coverage", "heads_dart", "elbo", "execution"}
    # Resume: nothing is retrained or re-evaluated (the checkpoints and cached evaluations are kept).
    root = work / preset.protocol.id  # the cache root of the study_tiny protocol
    ckpt = root / "train" / "latentfb_dart_s0" / "pretrained_model" / "model.safetensors"
    stamp = ckpt.stat().st_mtime_ns
    bench_main(args)
    assert ckpt.stat().st_mtime_ns == stamp
    assert json.loads((out / "study.json").read_text())["arms"] == result["arms"]
    capsys.readouterr()

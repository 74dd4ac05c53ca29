"""The FetchPush options benchmarks (P vs PI, issue 18; the reliability candidates, issue 17): their tiny presets end
to end, and the reports' targets on known data."""

import json
from pathlib import Path

import numpy as np
import pytest

from lerobot_latentfb.benchmarks import fetchpush_options
from lerobot_latentfb.benchmarks.core import SELECTION_SEED, TUNING_SEED
from lerobot_latentfb.benchmarks.fetchpush_arms import settings_for
from lerobot_latentfb.benchmarks.fetchpush_options import PRESETS
from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.evaluation.paired import auc_of_curves
from lerobot_latentfb.reports.intervals import tuning_decision
from lerobot_latentfb.reports.options_report import (
    EXPERT,
    PI,
    P,
    batched_note,
    comparisons,
    kept_action_errors,
    targets,
    two_seed_lines,
    write_options_report,
)
from lerobot_latentfb.scripts.bench import main


@pytest.mark.slow
def test_tiny_pi_preset_trains_both_controllers_and_sweeps_both_kinds(tmp_path, capsys):
    out = tmp_path / "out"
    main(["--benchmark=fetchpush", "--preset=pi_tiny", f"--output_dir={out}", f"--work_dir={tmp_path / 'work'}"])
    result = json.loads((out / "results.json").read_text())
    preset = PRESETS["pi_tiny"]
    assert set(result["outcomes"]) == {"gauss", "bias"}
    for kind, arms in result["outcomes"].items():
        assert set(arms) == {P, PI, EXPERT}
        assert sorted(arms[PI]) == [str(s) for s in preset.seeds] and list(arms[EXPERT]) == ["0"]
        shape = np.asarray(arms[PI]["0"]["episode_success"]).shape
        assert shape == (len(preset.scales[kind]), preset.n_episodes)
    # the PI arm's checkpoints really are PI policies, the P arm's P
    controllers = {json.loads((tmp_path / "work" / "n8_dart0.3" / "train" / name / "pretrained_model" /
                               "config.json").read_text())["controller"] for name in result["training"]}  # fmt: skip
    assert controllers == {"p", "pi"}
    md = (out / "RESULTS.md").read_text()
    assert "## bias: a constant sensor bias per episode" in md and (out / "results.png").is_file()
    assert "4 models stopped at the step cap" in md  # the tiny preset's 10-step cap: reported, no verdict
    capsys.readouterr()


def arm(rng: np.random.Generator, rates: list[float], episodes: int = 200) -> dict:
    """One arm's outcomes: training seed s succeeds with probability rates[s] in every episode at every σ."""
    return {str(s): {"episode_success": (rng.random((3, episodes)) < r).astype(float).tolist()}
            for s, r in enumerate(rates)}  # fmt: skip


def synthetic(p_rate: float, pi_rate: float, seeds: int = 4) -> dict:
    """A results.json's content with the given success rates under bias at every σ (and Gaussian noise equal)."""
    rng = np.random.default_rng(0)
    outcomes = {kind: {P: arm(rng, [p_rate] * seeds), PI: arm(rng, [pi_rate if kind == "bias" else p_rate] * seeds),
                       EXPERT: arm(rng, [0.9])} for kind in ("gauss", "bias")}  # fmt: skip
    training = {f"m{i}": {"plateau_step": 1000} for i in range(2 * seeds)}
    return {"outcomes": outcomes, "scales": {"gauss": [0.0, 0.1, 0.2], "bias": [0.0, 0.1, 0.2]}, "training": training,
            "arms": {P: "p_label", PI: "pi_label"}}  # fmt: skip


def test_the_bias_target_is_met_only_by_a_clear_gain_and_never_among_capped_models():
    met = synthetic(0.3, 0.7)
    assert "→ met" in targets(met, comparisons(met))[0]
    small = synthetic(0.5, 0.55)
    assert "→ NOT met" in targets(small, comparisons(small))[0]
    met["training"]["m0"]["plateau_step"] = None  # one model stopped at the cap
    assert all("no verdict" in line for line in targets(met, comparisons(met)))


@pytest.mark.slow
def test_tiny_ema_preset_decides_on_tuning_seeds_and_episodes(tmp_path, capsys):
    out = tmp_path / "out"
    main(["--benchmark=fetchpush", "--preset=ema_tiny", f"--output_dir={out}", f"--work_dir={tmp_path / 'work'}"])
    result = json.loads((out / "results.json").read_text())
    assert result["eval_seed"] == TUNING_SEED
    shipped = ["LatentFB", "LatentFB-EMA", "LatentFB-meanz"]
    twins = [f"{name}{suffix}" for suffix in ("+closed-loop", "+closed-loop@2") for name in shipped]
    assert list(result["arms"]) == [*shipped, *twins]
    for name in result["arms"]:
        assert sorted(result["outcomes"]["gauss"][name]) == ["10", "11"]  # the tuning training seeds
    # LatentFB-meanz differs in execution only: it shares LatentFB's models, trained once
    assert len(result["training"]) == 4 and set(result["models"].values()) == {"LatentFB", "LatentFB-EMA"}
    # each arm's snapshots (every 5 of its model's 10 steps) were swept on the selection episodes under that arm's
    # execution, and the best one is executed so: the shipped LatentFB samples z, LatentFB-meanz takes the mean
    assert result["selection_seed"] == SELECTION_SEED and len(result["selection"]) == 12  # 3 arms, 2 seeds, 2 twins
    assert {c["twin"] for c in result["selection"].values()} == set(twins)
    budgets = {c["twin"]: c["selection_episodes"] for c in result["selection"].values()}
    assert budgets == {twin: 2 if twin.endswith("@2") else 1 for twin in twins}
    for key, chosen in result["selection"].items():
        # each budget swept its own episodes: the @2 twin's selection file is in the 2-episode cache folder
        n = chosen["selection_episodes"]
        sweep = tmp_path / "work" / "n8_dart0.3" / "eval" / f"{SELECTION_SEED}_{n}x0.0-0.3" / "snapshots"
        assert (sweep / f"{key.replace('+closed-loop@2', '')}.json").is_file()
        assert chosen["steps"] == [5, 10] and chosen["chosen_step"] in (5, 10) and len(chosen["auc"]) == 2
        run = tmp_path / "work" / "n8_dart0.3" / "train" / chosen["model"]
        snapshot = run / "snapshots" / f"step_{chosen['chosen_step']}"
        weights = Path(chosen["checkpoint"], "model.safetensors").resolve()
        assert weights == (snapshot / "model.safetensors").resolve()  # the snapshot's own weights
        sampled = json.loads(Path(chosen["checkpoint"], "config.json").read_text())["sample_latent"]
        assert sampled == (chosen["arm"] != "LatentFB-meanz")
        # success per σ of every snapshot, whose AUC is the score (a collapse that only noise shows is visible)
        assert [len(r) for r in chosen["success_per_scale"]] == [len(chosen["scales"])] * 2
        assert chosen["auc"] == pytest.approx([auc_of_curves(chosen["scales"], r) for r in chosen["success_per_scale"]])
    decays = {json.loads((tmp_path / "work" / "n8_dart0.3" / "train" / name / "pretrained_model" /
                          "config.json").read_text())["ema_decay"] for name in result["training"]}  # fmt: skip
    assert decays == {0.0, 0.9}
    md = (out / "RESULTS.md").read_text()
    assert "vs LatentFB-EMA, LatentFB-meanz, LatentFB+closed-loop" in md and "## Goals" in md
    assert "TUNING episodes" in md
    assert "## Closed-loop checkpoint selection" in md and (out / "curves.png").is_file()
    assert "Selection success at σ = 0 and at σ = 0.3 (%)" in md
    assert "the twin name+closed-loop@2 chooses the same way on the first 2 episodes per σ" in md
    # each budget twin is compared with its arm's 1-episode twin, on the same models and episodes
    assert "- LatentFB+closed-loop@2 − LatentFB+closed-loop: AUC" in md
    assert result["seeds_done"] == [10, 11] and "partial run" not in md
    # the collapse diagnostic read every model and each of its snapshots, and its section reports it per model
    assert sorted(result["collapse_diagnostic"]) == sorted(result["training"])
    for diagnosis in result["collapse_diagnostic"].values():
        assert set(diagnosis["final"]["switch_miss"]) == set(diagnosis["final"]["switch_miss_train"]) == {
            "all", "changes", "rare"}  # fmt: skip
        assert sorted(diagnosis["snapshots"]) == ["10", "5"] and list(diagnosis["final"]["probe"]) == [
            "-0.03",
            "+0.00",
            "+0.03",
        ]
    assert "## Collapse diagnostic (no rollouts; at the mean latent)" in md
    section = md.split("## Collapse diagnostic")[1].split("\n## ")[0]
    assert section.count("| latentfb_dart_") == 4 and "separates them (AUROC" in section
    assert "switch miss, training frames (what policy.switch_miss_warning reads), per model in %" in section
    assert (out / "collapse_snapshots.png").is_file()
    # what the run leaves after its first chunk when seeds go one a chunk: seed 10 alone, marked partial
    for kind in result["outcomes"].values():
        for name, per_seed in kind.items():
            kind[name] = {s: v for s, v in per_seed.items() if s == "10" or name == EXPERT}
    for key in ("training", "models", "collapse_diagnostic"):
        result[key] = {m: t for m, t in result[key].items() if m.endswith("_s10")}
    result["selection"] = {k: v for k, v in result["selection"].items() if k.endswith("_s10")}
    (tmp_path / "cut").mkdir()
    cut = write_options_report({**result, "seeds_done": [10]}, tmp_path / "cut")
    md = cut.read_text()
    assert "A partial run: training seeds [11] of [10, 11] are not done" in md and "training seeds [10] and" in md
    assert "keep LatentFB" not in md  # the tiny models stop at their cap: that verdict-less line wins (unit test below)
    capsys.readouterr()


def reliability(shipped: list[float], option: list[float]) -> dict:
    """A reliability run's results.json content: per-seed success rates of the shipped arm and the option."""
    rng = np.random.default_rng(1)
    outcomes = {"gauss": {"LatentFB": arm(rng, shipped), "LatentFB-EMA": arm(rng, option), EXPERT: arm(rng, [0.9])}}
    training = {f"m{i}": {"plateau_step": 1000} for i in range(2 * len(shipped))}
    return {"outcomes": outcomes, "scales": {"gauss": [0.0, 0.1, 0.2]}, "training": training,
            "arms": {"LatentFB": "a", "LatentFB-EMA": "b"}}  # fmt: skip


def test_the_reliability_targets_read_the_seed_spread_and_adopt_only_a_clear_gain():
    spread = reliability([0.4, 0.8, 0.6, 0.9], [0.80, 0.82, 0.81, 0.80])
    lines = targets(spread, comparisons(spread))
    assert "- LatentFB: per-seed AUC" in lines[0] and lines[0].endswith("→ NOT met")  # SD ≈ 22 points
    assert lines[1].endswith("→ met")  # the option's seeds agree to within a point or two
    assert "keep LatentFB" in lines[2]  # +7 points, but 4 spread-out seeds cannot detect it
    clear = reliability([0.50, 0.52, 0.51, 0.50], [0.80, 0.82, 0.81, 0.80])
    assert "adopt LatentFB-EMA" in targets(clear, comparisons(clear))[2]
    clear["training"]["m0"]["plateau_step"] = None  # a model at the cap: no verdict, on every line
    assert all("no verdict" in line for line in targets(clear, comparisons(clear)))
    clear["training"]["m0"]["plateau_step"] = 1000
    cut = {**clear, "preset_config": {"seeds": [10, 11, 12, 13, 14, 15]}, "seeds_done": [10, 11, 12, 13]}
    cut_lines = targets(cut, comparisons(cut))
    assert cut_lines[2].endswith("→ no decision (a partial run: seeds [14, 15] not done)")
    assert cut_lines[1].endswith("→ no verdict (a partial run: seeds [14, 15] not done)")  # not "met" on 4 of 6


def test_a_fix_run_decides_by_the_collapse_fix_rule():
    good = [0.95, 0.96, 0.95, 0.96, 0.95, 0.96]
    fix = {**reliability([0.3, 0.2, *good], [0.95, 0.96, *good]), "preset_config": {"fix_rule": True}}
    line = targets(fix, comparisons(fix))[2]
    assert line.startswith("- LatentFB-EMA vs LatentFB (the collapse-fix rule): collapsed 0 vs 2 of 8 / 8 tuning seeds")
    assert "over 8 and 6 good seeds" in line and line.endswith("→ adopt LatentFB-EMA")
    few = {**reliability([0.3, 0.95, 0.96, 0.2], [0.95, 0.96, 0.95, 0.96]), "preset_config": {"fix_rule": True}}
    assert targets(few, comparisons(few))[2].endswith("→ keep LatentFB")  # 2 good seeds: an interval ±20 wide
    same = {**reliability([0.3, 0.95, 0.96, 0.2], [0.95, 0.2, 0.95, 0.3]), "preset_config": {"fix_rule": True}}
    assert targets(same, comparisons(same))[2].endswith("→ keep LatentFB")  # as many collapses: no fix
    preset = PRESETS["switcher_fix"]
    assert preset.fix_rule and preset.diagnose and preset.episode_seed == TUNING_SEED
    used = {s for name, p in PRESETS.items() if name != "switcher_fix" for s in p.seeds}
    assert len(preset.seeds) == 8 and not used & set(preset.seeds)  # tuning seeds no other run has read


def test_the_early_preset_shares_ema_cap80ks_reference_models_and_sets_each_arms_option():
    early, ema = fetchpush_options.arms(PRESETS["early"]), fetchpush_options.arms(PRESETS["ema_cap80k"])
    assert early["LatentFB"].model == ema["LatentFB"].model  # one --work_dir: the reference arm is not retrained
    settings = {name: settings_for(arm.model) for name, arm in early.items()}
    assert settings["LatentFB-C10"]["n_skills"] == 10 and settings["LatentFB-kmeans"]["n_skills"] == 20
    assert settings["LatentFB-kmeans"]["goal_init"] == "kmeans" and settings["LatentFB-freebits"]["kl_free_bits"] == 1
    assert settings["LatentFB-KLwarmup"]["kl_warmup_steps"] == 5000
    assert len({arm.model.name for arm in early.values()}) == len(early)  # five distinct models per seed


def test_the_skills8_preset_reuses_earlys_models_on_tuning_seeds_only():
    early, skills8 = fetchpush_options.arms(PRESETS["early"]), fetchpush_options.arms(PRESETS["skills8"])
    assert set(skills8) == {"LatentFB", "LatentFB-kmeans", "LatentFB-C10"}
    for name, arm in skills8.items():
        assert arm.model == early[name].model  # early's seeds 10–13 are not retrained
    preset = PRESETS["skills8"]
    assert preset.episode_seed == TUNING_SEED and min(preset.seeds) == 10 and len(preset.seeds) == 8  # it decides


def test_the_lr_groups_preset_reuses_skills8s_reference_and_sets_one_group_per_arm():
    skills8, groups = fetchpush_options.arms(PRESETS["skills8"]), fetchpush_options.arms(PRESETS["lr_groups"])
    assert groups["LatentFB"].model == skills8["LatentFB"].model  # one --work_dir: the reference arm is not retrained
    settings = {name: settings_for(arm.model) for name, arm in groups.items()}
    assert settings["LatentFB-slowfeedback"]["feedback_lr_scale"] == 0.1
    assert settings["LatentFB-slowswitcher"]["switcher_lr_scale"] == 0.1
    assert "switcher_lr_scale" not in settings["LatentFB-slowfeedback"]  # one group per arm
    assert "feedback_lr_scale" not in settings["LatentFB-slowswitcher"]
    preset = PRESETS["lr_groups"]
    assert preset.episode_seed == TUNING_SEED and preset.seeds == PRESETS["skills8"].seeds  # it decides


def test_the_meanz_preset_varies_only_the_execution_of_the_shipped_models():
    clip, meanz = fetchpush_options.arms(PRESETS["clip"]), fetchpush_options.arms(PRESETS["meanz"])
    assert meanz["LatentFB-meanz"].model == meanz["LatentFB"].model == clip["LatentFB"].model  # nothing retrains
    assert dict(meanz["LatentFB"].execution)["sample_latent"] is True  # Algorithm 1's z ~ q(z|o), shipped
    assert "sample_latent" not in dict(meanz["LatentFB-meanz"].execution)  # the trained config's own: the mean z
    assert PRESETS["meanz"].episode_seed == TUNING_SEED and PRESETS["meanz"].seeds == PRESETS["skills8"].seeds


def test_the_clip_preset_reuses_the_reference_and_lifts_the_clip_above_every_logged_norm():
    skills8, clip = fetchpush_options.arms(PRESETS["skills8"]), fetchpush_options.arms(PRESETS["clip"])
    assert clip["LatentFB"].model == skills8["LatentFB"].model and set(clip) == {"LatentFB", "LatentFB-noclip"}
    assert settings_for(clip["LatentFB-noclip"].model)["optimizer_grad_clip_norm"] == 1e6
    assert "optimizer_grad_clip_norm" not in settings_for(clip["LatentFB"].model)  # LeRobot's 10, the default
    assert PRESETS["clip"].episode_seed == TUNING_SEED and PRESETS["clip"].seeds == PRESETS["skills8"].seeds


def test_the_latent_size_preset_reuses_the_reference_and_doubles_s_only():
    skills8, size = fetchpush_options.arms(PRESETS["skills8"]), fetchpush_options.arms(PRESETS["latent_size"])
    assert size["LatentFB"].model == skills8["LatentFB"].model and set(size) == {"LatentFB", "LatentFB-S32"}
    wider, shipped_settings = settings_for(size["LatentFB-S32"].model), settings_for(size["LatentFB"].model)
    assert wider["latent_dim"] == 32 and LatentFBConfig().latent_dim == 16  # the paper's S, shipped
    assert {k: v for k, v in wider.items() if k != "latent_dim"} == shipped_settings  # S is the only change
    preset = PRESETS["latent_size"]
    assert preset.episode_seed == TUNING_SEED and preset.seeds == PRESETS["skills8"].seeds  # it decides


def test_the_lr_groups_confirmation_trains_new_seeds_of_the_same_two_arms():
    groups, confirm = fetchpush_options.arms(PRESETS["lr_groups"]), fetchpush_options.arms(PRESETS["lr_groups_confirm"])
    assert set(confirm) == {"LatentFB", "LatentFB-slowfeedback"}
    assert all(confirm[name].model == groups[name].model for name in confirm)  # the same jobs, other seeds
    preset = PRESETS["lr_groups_confirm"]
    assert preset.seeds == tuple(range(18, 26)) and not set(preset.seeds) & set(PRESETS["lr_groups"].seeds)
    assert preset.episode_seed == TUNING_SEED and preset.snapshot_every == PRESETS["lr_groups"].snapshot_every


def test_a_selection_budget_twin_is_compared_with_its_arms_shipped_budget_on_the_same_models():
    rng = np.random.default_rng(3)
    rates = [0.5, 0.9, 0.6, 0.85, 0.55, 0.9, 0.5, 0.95]  # the 10-episode picks: spread out
    outcomes = {"gauss": {"LatentFB": arm(rng, [0.5] * 8), "LatentFB+closed-loop": arm(rng, rates),
                          "LatentFB+closed-loop@30": arm(rng, [r + 0.08 for r in rates]),
                          EXPERT: arm(rng, [0.9])}}  # fmt: skip
    result = {"outcomes": outcomes, "scales": {"gauss": [0.0, 0.1, 0.2]},
              "training": {f"m{i}": {"plateau_step": 1000} for i in range(8)},
              "arms": dict.fromkeys(outcomes["gauss"], "a")}  # fmt: skip
    del result["arms"][EXPERT]
    lines = targets(result, comparisons(result))
    # the last line: the budget twin against the shipped budget's twin (every seed 8 points up, so the seed spread
    # cancels in the pairs), not against the plateau arm (+ 20 or more) as the lines above it are
    head = "- LatentFB+closed-loop@30 − LatentFB+closed-loop: AUC +"
    assert lines[-1].startswith(head) and 5 < float(lines[-1].removeprefix(head).split()[0]) < 11
    assert lines[-1].endswith("→ adopt LatentFB+closed-loop@30 (paired by model)")
    same = {**result, "outcomes": {"gauss": {**outcomes["gauss"], "LatentFB+closed-loop@30": outcomes["gauss"][
        "LatentFB+closed-loop"]}}}  # fmt: skip
    assert "AUC +0.0 [+0.0, +0.0]" in targets(same, comparisons(same))[-1]  # the same picks: no difference at all
    assert targets(same, comparisons(same))[-1].endswith("(its interval does not lie above 0) (paired by model)")


def test_the_selection_budget_run_reselects_the_shipped_models_of_both_lr_groups_runs():
    preset, groups = PRESETS["selection_budget"], PRESETS["lr_groups"]
    budget = fetchpush_options.arms(preset)
    assert list(budget) == ["LatentFB"] and budget["LatentFB"].model == fetchpush_options.arms(groups)["LatentFB"].model
    assert preset.seeds == groups.seeds + PRESETS["lr_groups_confirm"].seeds  # their models: cached, none retrained
    assert preset.episode_seed == TUNING_SEED and preset.snapshot_every == groups.snapshot_every
    assert fetchpush_options.twins(preset) == {"+closed-loop": 10, "+closed-loop@30": 30}  # the shipped 10, then 30


def test_two_seeds_keep_the_seed_whose_pick_scored_higher_in_selection_and_a_tie_the_lower_seed():
    rng = np.random.default_rng(2)
    # the +closed-loop picks of seeds 0 … 3 fail or solve every episode; their selection AUCs mislead on pair (0, 1)
    picks = arm(rng, [0.0, 1.0, 1.0, 0.0])
    outcomes = {"gauss": {"LatentFB": arm(rng, [0.5] * 4), "LatentFB+closed-loop": picks, EXPERT: arm(rng, [0.9])}}
    selection = {f"m_s{s}": {"arm": "LatentFB", "model": f"m_s{s}", "auc": [0.1, best]}
                 for s, best in enumerate([0.7, 0.3, 0.5, 0.5])}  # fmt: skip
    result = {"outcomes": outcomes, "scales": {"gauss": [0.0, 0.1, 0.2]}, "selection": selection,
              "models": dict.fromkeys(selection, "LatentFB"),
              "arms": dict.fromkeys(outcomes["gauss"], "a")}  # fmt: skip
    lines = two_seed_lines(result, comparisons(result))
    # disjoint pairs (0, 1) → seed 0 (0.7 > 0.3): AUC 0; (2, 3) → a tie → seed 2: AUC 100. All 6 pairs keep seeds
    # 0, 0, 0, 2, 3, 2: mean 33.3, SD 51.6
    assert lines[-2] == ("- LatentFB+closed-loop, best of two seeds: disjoint pairs 0.0, 100.0 (SD 70.7 over 2); all 6 "
                         "pairs mean 33.3, SD 51.6, lowest 0.0; one seed mean 50.0, SD 57.7, lowest 0.0")  # fmt: skip
    plain = {
        **result,
        "outcomes": {"gauss": {n: v for n, v in outcomes["gauss"].items() if n != "LatentFB+closed-loop"}},
    }
    assert two_seed_lines(plain, comparisons(plain)) == []  # no +closed-loop arm: no section
    two = {**result, "outcomes": {"gauss": {n: {s: v[s] for s in ("0", "1")} if n != EXPERT else v
                                            for n, v in outcomes["gauss"].items()}}}  # fmt: skip
    line = two_seed_lines(two, comparisons(two))[-2]
    assert line.startswith("- LatentFB+closed-loop, best of two seeds: disjoint pairs 0.0 (SD — over 1); all 1 pairs "
                           "mean 0.0, SD —")  # fmt: skip
    one = {**result, "outcomes": {"gauss": {n: {"0": v["0"]} for n, v in outcomes["gauss"].items()}}}
    assert two_seed_lines(one, comparisons(one))[-2] == "- LatentFB+closed-loop: 1 training seed done, no pair yet"


@pytest.mark.slow
def test_tiny_bf16_preset_trains_the_bf16_arm_in_bf16_and_reads_the_numerics_margin(tmp_path, capsys):
    """The bf16 arm trains with policy.train_bf16 (its two seeds alone: too few to batch); the report's line is the
    numerics margin computed from the kept steps' held-out action errors and σ=0 success."""
    out = tmp_path / "out"
    main(["--benchmark=fetchpush", "--preset=bf16_tiny", f"--output_dir={out}", f"--work_dir={tmp_path / 'work'}"])
    result = json.loads((out / "results.json").read_text())
    train = tmp_path / "work" / "n8_dart0.3" / "train"
    for name, arm in result["models"].items():
        config = json.loads((train / name / "pretrained_model" / "config.json").read_text())
        assert config["train_bf16"] == (arm == "LatentFB-bf16")
        settings = json.loads((train / name / "training_log.json").read_text())["settings"]
        assert "seed_batched" not in settings  # 2 seeds an arm: under jobs.MIN_SEED_GROUP, each trains alone
    errors = {arm: kept_action_errors(result, arm) for arm in ("LatentFB", "LatentFB-bf16")}
    ratio = np.mean([errors["LatentFB-bf16"][s] / errors["LatentFB"][s] for s in (10, 11)]) - 1
    md = (out / "RESULTS.md").read_text()
    line = next(x for x in md.splitlines() if "the numerics margin" in x)
    assert f"held-out action error {100 * ratio:+.1f}%" in line and "over seeds [10, 11]" in line
    assert "no verdict" in line  # the tiny plateau's cap: every model stopped at it
    capsys.readouterr()


@pytest.mark.slow
def test_tiny_baselines_preset_trains_every_head_and_picks_each_baseline_at_its_best(tmp_path, capsys):
    """Each arm trains its own head; the report gives each baseline head's candidates with their mean tuning AUC and
    the best by point estimate (here no decision: the tiny plateau's cap), and LatentFB's candidate its departure
    line against the shipped LatentFB."""
    out = tmp_path / "out"
    main(["--benchmark=fetchpush", "--preset=baselines_tiny", f"--output_dir={out}", f"--work_dir={tmp_path / 'work'}"])
    result = json.loads((out / "results.json").read_text())
    train = tmp_path / "work" / "n8_dart0.3" / "train"
    heads = {json.loads((train / m / "pretrained_model" / "config.json").read_text())["head"]: m
             for m in result["models"]}  # fmt: skip
    assert set(heads) == {"latentfb", "mdn", "bc"}
    config = json.loads((train / heads["bc"] / "pretrained_model" / "config.json").read_text())
    assert config["optimizer_lr"] in (1e-3, 3e-4)
    md = (out / "RESULTS.md").read_text()
    lines = {head: next(x for x in md.splitlines() if x.startswith(f"- {head} at its best")) for head in ("mdn", "bc")}
    x = {arm: np.asarray([r["episode_success"] for _, r in sorted(seeds.items())], float)
         for arm, seeds in result["outcomes"]["gauss"].items()}  # fmt: skip
    for arm in ("MDN", "MDN-sampled", "BC", "BC-lr3e-4"):
        auc = np.mean([auc_of_curves([0.0, 0.3], s.mean(axis=-1)) for s in x[arm]])
        assert f"{arm} {100 * auc:.1f}" in lines["mdn" if arm.startswith("MDN") else "bc"]
    assert all("no verdict" in line for line in lines.values())  # every tiny model stopped at its cap
    assert any(x.startswith("- LatentFB-lr3e-4 − LatentFB: AUC") for x in md.splitlines())
    capsys.readouterr()


def test_the_training_line_says_seed_batched_only_where_the_logs_do():
    logged = {"a_s0": {"seed_batched": 8}, "a_s1": {"seed_batched": 8}, "b_s0": {}}
    assert batched_note({"training": logged}) == (" (2 of 3 models in `seed_batched` runs of 8 seeds at most: the "
                                                  "same training, vectorised)")  # fmt: skip
    assert batched_note({"training": {"b_s0": {}, "b_s1": {}}}) == ""  # logs from before it was logged: nothing


def test_a_departure_is_adopted_on_its_interval_alone_never_on_detectable():
    """A gain smaller than what the run detects, with its seed-level interval above 0, is adopted: 'detectable' is a
    planning figure; an interval that reaches 0 keeps the shipped setting, however large the gain."""
    small = {"difference": 0.024, "low": 0.001, "high": 0.048, "detectable": 0.033}
    assert tuning_decision("B", "A", small, capped=False).endswith("→ adopt B")
    wide = {"difference": 0.20, "low": -0.01, "high": 0.41, "detectable": 0.15}
    assert tuning_decision("B", "A", wide, capped=False).endswith("→ keep A (its interval does not lie above 0)")
    assert "no verdict" in tuning_decision("B", "A", small, capped=True)
    assert "no decision" in tuning_decision("B", "A", small, capped=False, missing=[3])

"""The LASA benchmark: its per-episode metrics against replayed demos (fast), and the tiny preset end to end
through latentfb-bench (slow)."""

import json

import numpy as np
import pytest

from lerobot_latentfb.benchmarks import lasa
from lerobot_latentfb.benchmarks.core import EVAL_SEED
from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.envs.lasa_data import DEFAULT_SUBSAMPLE, demo_positions
from lerobot_latentfb.reports import lasa_report
from lerobot_latentfb.scripts.bench import main


def replayed(patterns: tuple[str, ...], n: int, shift: float = 0.0) -> tuple[dict, dict]:
    """A robustness result whose episodes replay each matched held-out demo (shifted by `shift` mm in x)."""
    demos = {p: demo_positions(p, DEFAULT_SUBSAMPLE) for p in patterns}
    episodes = []
    for p in patterns:
        for i in range(n):
            demo = demos[p][(EVAL_SEED + i) % 2] + np.array([shift, 0.0])
            episodes.append({"observation": demo[:-1].tolist(), "action": np.diff(demo, axis=0).tolist()})
    policy = {"episode_success": [[1] * len(episodes)], "episode_trajectories": [episodes]}
    return {"policies": {"m": policy}, "n_episodes_per_task": n, "noise_scales": [0.0], "plant_noise_scale": 0.0}, demos


def test_a_replayed_demo_scores_zero_and_a_shifted_one_its_offset():
    evaluation, demos = replayed(("Angle", "Sine"), 2)
    out = lasa.outcomes(evaluation, "m", ("Angle", "Sine"), demos)
    assert out["patterns"] == ["Angle", "Angle", "Sine", "Sine"]
    for key in ("final_error", "dtw", "sea"):
        assert np.allclose(out[key][0], 0.0, atol=1e-9), key
    shifted, _ = replayed(("Angle", "Sine"), 2, shift=1.0)
    out = lasa.outcomes(shifted, "m", ("Angle", "Sine"), demos)
    lengths = [len(d[(EVAL_SEED + i) % 2]) for d in demos.values() for i in range(2)]
    assert np.allclose(out["final_error"][0], 1.0)  # the demos end at the origin
    # the diagonal warping path pairs every point with its 1 mm-shifted twin: DTW is at most T + 1, above 0
    assert all(0 < d <= n + 1e-9 for d, n in zip(out["dtw"][0], lengths, strict=True))
    assert all(s > 0 for s in out["sea"][0])


def test_failure_kinds_partition_the_episodes_as_the_env_scores_them():
    # one episode of each kind: success (on the tolerance, as the env's ≤), reached but moving, stopped short, moving
    # short, and two beyond 10 mm (one still, one moving)
    error = np.array([2.5, 1.0, 5.0, 9.9, 10.0, 50.0])
    moved = np.array([0.09, 0.1, 0.0, 0.5, 0.0, 3.0])
    shares = lasa_report.failure_kinds(error, moved, tolerance=2.5, threshold=0.1)
    assert list(shares) == list(lasa_report.KINDS)
    assert np.allclose(list(shares.values()), [1 / 6, 1 / 6, 1 / 6, 1 / 6, 2 / 6])


def test_a_head_left_at_the_cap_trains_again_at_twice_its_budget():
    def picked(steps: list[int], at: int) -> dict:
        return {"steps": steps, "chosen_step": at}

    budgets = {"latentfb": 80, "mdn": 80, "bc": 160}
    selection = {
        "latentfb_s0": picked([40, 80], 40),  # picked before its last snapshot: at its plateau
        "latentfb_s1": picked([40, 80], 40),
        "mdn_s0": picked([40, 80], 40),
        "mdn_s1": picked([40, 80], 80),  # one seed at the cap raises the head, every seed
        "bc_s0": picked([80, 160], 160),  # at the cap, but twice its budget passes max_steps
    }
    assert lasa.raised_budgets(selection, budgets, max_steps=160) == {"latentfb": 80, "mdn": 160, "bc": 160}
    assert lasa.raised_budgets(selection, budgets, max_steps=320) == {"latentfb": 80, "mdn": 160, "bc": 320}
    assert lasa.run_folder("mdn", 1, 80, first_budget=80) == "mdn_s1"  # the first budget's models stay cached
    assert lasa.run_folder("mdn", 1, 160, first_budget=80) == "mdn_s1_steps160"


@pytest.mark.slow
def test_tiny_lasa_preset_through_the_command(tmp_path, capsys):
    out, work = tmp_path / "out", tmp_path / "work"
    args = ["--benchmark=lasa", "--preset=tiny", f"--output_dir={out}", f"--work_dir={work}"]
    main(args)
    result = json.loads((out / "results.json").read_text())
    preset = lasa.PRESETS["tiny"]
    assert set(result["results"]) == {f"{h}_s{s}" for h in lasa.HEADS for s in preset.seeds}
    for run in result["results"].values():
        held = run["held_out"]
        # per σ, per episode: every head on the same episodes
        assert len(held["success"]) == len(preset.obs_scales) == len(result["obs_scales"])
        assert len(held["success"][0]) == len(preset.patterns) * preset.held_out_episodes
        assert len(run["perturbed"]["success"][0]) == len(preset.patterns) * preset.perturbed_episodes
        assert all(np.isfinite(held[k][0]).all() for k in ("final_error", "final_displacement", "dtw", "sea"))
        assert {"bias", "perturbed", *(f"plant_{p:g}" for p in lasa.PLANT_SCALES)} <= set(run)
    md = (out / "RESULTS.md").read_text()
    train = work / "tiny" / "train"
    for name, chosen in result["selection"].items():  # closed-loop selection on the training starts' success at σ = 0
        budget = result["budgets"][lasa.head_of(name)]
        assert chosen["steps"] == list(range(10, budget + 1, 10)) and chosen["criterion"] == "success at σ=0"
        assert chosen["success"][chosen["steps"].index(chosen["chosen_step"])] == max(chosen["success"])
    for head, budget in result["budgets"].items():  # raised (20 → 40 steps) exactly where the first budget was capped
        capped = []  # per seed at the first budget, from its selection's cached sweep: the last snapshot strictly best
        for seed in preset.seeds:
            swept = json.loads((train / f"{head}_s{seed}" / "selection_150000_1.json").read_text())["policies"]
            scores = [swept[f"step_{step}"]["success"][0] for step in (10, 20)]
            capped.append(scores[1] > scores[0])
        assert (budget == 2 * preset.steps) == any(capped), head
        assert budget in (preset.steps, preset.max_steps)
    assert "## Closed-loop selection" in md and (out / "selection.png").is_file()
    # the execution diagnosis: latentfb's and mdn's evaluated snapshots from the training starts, shipped and mean
    diagnosis = result["diagnosis"]["runs"]
    assert set(diagnosis) == {f"{h}_s{s}" for h in lasa.MEAN_EXECUTION for s in preset.seeds}
    for name, runs in diagnosis.items():
        chosen = result["selection"][name]
        shipped = np.mean(runs["shipped"]["success"])  # the selection's own episodes: its score of the chosen step
        assert shipped == chosen["success"][chosen["steps"].index(chosen["chosen_step"])]
        assert len(runs["mean"]["final_error"]) == len(preset.patterns) * preset.selection_episodes
    mean_config = next((tmp_path / "work" / "tiny" / "train").glob("latentfb_s0/variants/*/config.json"))
    assert json.loads(mean_config.read_text())["sample_latent"] is False
    assert "## Execution diagnosis" in md
    sections = ("## Heads", "## LatentFB against each head", "## Why episodes fail", "## Per pattern", "## Goals")
    for section in sections:
        assert section in md
    assert (out / "success.png").is_file() and (out / "rollouts.png").is_file()
    assert set(result["figure"]["rollouts"]) == set(lasa.FIGURE_RUNS) and "read from an earlier run" not in md
    # the reference policy ran every sweep on the same episodes, and is a row of the tables
    reference = result["reference"]["results"]
    assert set(reference) == set(result["results"]["latentfb_s0"])
    assert len(reference["held_out"]["success"][0]) == len(held["success"][0])
    assert "5-NN demos (reference) | — (not trained)" in md
    # Table III for every skill model (bc has no skills), and the streamline panels with LatentFB's decoded goals
    assert set(result["skills"]) == {f"{h}_s{s}" for h in lasa.HEADS if h != "bc" for s in preset.seeds}
    assert "## Table III on human demos" in md and (out / "fields.png").is_file()
    field = result["figure"]["fields"]["latentfb_s0"]["Angle"]
    grid = (lasa.FIELD_GRID, lasa.FIELD_GRID)
    assert np.asarray(field["u"]).shape == (*grid, 2) and np.asarray(field["skill"]).shape == grid
    assert np.asarray(field["goals"]).shape == (LatentFBConfig().n_skills, 2)
    assert result["figure"]["fields"]["mdn_s0"]["Angle"]["goals"] is None  # no decoder
    episode = result["figure"]["rollouts"]["latentfb_s0"]["held_out"][0]
    assert len(episode["skill"]) == len(episode["path"]) - 1  # the executed skill of every step x_t → x_{t+1}
    main([*args, "--report_only=true"])  # re-rendered from results.json alone
    assert "re-rendered from results.json" in (out / "RESULTS.md").read_text()
    main(args)  # a rerun trains and evaluates nothing again, and says so
    again = json.loads((out / "results.json").read_text())
    assert again["results"] == result["results"] and set(again["reused"]["trained"]) == set(result["results"])
    assert "read from an earlier run of this command" in (out / "RESULTS.md").read_text()
    capsys.readouterr()

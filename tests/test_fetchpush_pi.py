"""The FetchPush P-vs-PI benchmark (issue 18): its tiny preset end to end, and the report's targets on known data."""

import json

import numpy as np
import pytest

from lerobot_latentfb.benchmarks.fetchpush_pi import PRESETS
from lerobot_latentfb.reports.pi_report import EXPERT, PI, P, comparisons, targets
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


def synthetic(p_rate: float, pi_rate: float, seeds: int = 4, episodes: int = 200) -> dict:
    """A results.json's content with the given success rates under bias at every σ (and Gaussian noise equal)."""
    rng = np.random.default_rng(0)

    def arm(rate: float, n: int) -> dict:
        return {str(s): {"episode_success": (rng.random((3, episodes)) < rate).astype(float).tolist()}
                for s in range(n)}  # fmt: skip

    outcomes = {kind: {P: arm(p_rate, seeds), PI: arm(pi_rate if kind == "bias" else p_rate, seeds),
                       EXPERT: arm(0.9, 1)} for kind in ("gauss", "bias")}  # fmt: skip
    training = {f"m{i}": {"plateau_step": 1000} for i in range(2 * seeds)}
    return {"outcomes": outcomes, "scales": {"gauss": [0.0, 0.1, 0.2], "bias": [0.0, 0.1, 0.2]}, "training": training}


def test_the_bias_target_is_met_only_by_a_clear_gain_and_never_among_capped_models():
    met = synthetic(0.3, 0.7)
    assert "→ met" in targets(met, comparisons(met))[0]
    small = synthetic(0.5, 0.55)
    assert "→ NOT met" in targets(small, comparisons(small))[0]
    met["training"]["m0"]["plateau_step"] = None  # one model stopped at the cap
    assert all("no verdict" in line for line in targets(met, comparisons(met)))

"""The plant-disturbance kinds action_bias and action_drift: their draws against an independent reference built from
`noise_generator`, the plant noise's draws unchanged beside them, the std a drift reaches at the episode's end, the
errors, and a sweep through the real rollout loop (the scripted FetchPush expert, whose own action is known)."""

import json
import math

import numpy as np
import pytest
import torch
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_latentfb.envs import FetchPushEnvConfig
from lerobot_latentfb.envs.experts import EXPERTS
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.noise import (
    DISTURBANCE_STREAM,
    PAPER_SCALES,
    SEVERITIES,
    SEVERITY_GRIDS,
    ActionNoiseStep,
    noise_generator,
    noise_steps,
)
from lerobot_latentfb.evaluation.robustness import evaluate_kinds

STD = np.array([0.5, 2.0, 1.0], dtype=np.float32)
SEEDS = [7, 8]


def executed(step: ActionNoiseStep, steps: int, seeds: list[int] = SEEDS, length: int = 50) -> np.ndarray:
    """(steps, batch, 3) executed actions for zero policy actions: the perturbation alone."""
    step.reseed(seeds, length)
    return np.stack([step.action(torch.zeros(len(seeds), 3)).numpy() for _ in range(steps)])


def reference_draws(steps: int, seeds: list[int] = SEEDS) -> np.ndarray:
    """(steps, batch, 3) standard normals of each row's DISTURBANCE_STREAM generator, in draw order."""
    rngs = [noise_generator(seed, DISTURBANCE_STREAM, ACTION) for seed in seeds]
    return np.stack([np.stack([rng.standard_normal(3) for rng in rngs]) for _ in range(steps)])


def test_action_bias_is_one_offset_per_episode():
    out = executed(ActionNoiseStep({ACTION: STD}, 0.0, disturbance="action_bias", disturbance_scale=0.2), 4)
    expected = 0.2 * STD * reference_draws(1)[0]  # the episode's first draw, per row
    np.testing.assert_allclose(out, np.broadcast_to(expected, out.shape), rtol=1e-6)
    assert not np.allclose(out[0, 0], out[0, 1])  # each episode its own offset
    doubled = executed(ActionNoiseStep({ACTION: STD}, 0.0, disturbance="action_bias", disturbance_scale=0.4), 1)
    np.testing.assert_allclose(doubled[0], 2 * out[0], rtol=1e-6)  # the same draws at every severity


def test_action_drift_is_a_random_walk_reaching_sigma_std_at_the_end():
    length = 25
    out = executed(ActionNoiseStep({ACTION: STD}, 0.0, disturbance="action_drift", disturbance_scale=0.3), 5,
                   length=length)  # fmt: skip
    expected = np.cumsum(0.3 * STD / math.sqrt(length) * reference_draws(5), axis=0)
    np.testing.assert_allclose(out, expected, rtol=1e-5, atol=1e-7)
    # over many episodes, the walk's std at step T is σ × std (per dimension)
    seeds = list(range(4000))
    end = executed(ActionNoiseStep({ACTION: STD}, 0.0, disturbance="action_drift", disturbance_scale=0.3), length,
                   seeds, length)[-1]  # fmt: skip
    np.testing.assert_allclose(end.std(axis=0), 0.3 * STD, rtol=0.05)


@pytest.mark.parametrize("kind", ["action_bias", "action_drift"])
def test_a_disturbance_leaves_the_plant_noise_draws_alone(kind):
    plain = executed(ActionNoiseStep({ACTION: STD}, 0.1), 3)
    alone = executed(ActionNoiseStep({ACTION: STD}, 0.0, disturbance=kind, disturbance_scale=0.2), 3)
    both = executed(ActionNoiseStep({ACTION: STD}, 0.1, disturbance=kind, disturbance_scale=0.2), 3)
    np.testing.assert_allclose(both, plain + alone, rtol=1e-5, atol=1e-6)
    a = torch.ones(2, 3)
    off = ActionNoiseStep({ACTION: STD}, 0.0, disturbance=kind, disturbance_scale=0.0)
    off.reseed(SEEDS, 50)
    assert off.action(a) is a  # severity 0: a no-op


def test_noise_steps_put_the_disturbance_on_the_action():
    obs, act = noise_steps("action_drift", 0.2, {OBS_STATE: np.ones(4, np.float32)}, {ACTION: STD}, 0.05)
    assert obs.scale == 0 and (act.disturbance, act.disturbance_scale, act.scale, act.delay) == (
        "action_drift", 0.2, 0.05, 0)  # fmt: skip
    assert SEVERITY_GRIDS["action_bias"] == SEVERITY_GRIDS["action_drift"] == PAPER_SCALES
    assert "√T" in SEVERITIES["action_drift"] and "per episode" in SEVERITIES["action_bias"]


def test_disturbance_errors():
    with pytest.raises(LatentFBError, match="action_bias stds: expected the action std"):
        ActionNoiseStep({}, 0.0, disturbance="action_bias", disturbance_scale=0.1)
    with pytest.raises(LatentFBError, match="scale: expected a finite number ≥ 0"):
        ActionNoiseStep({ACTION: STD}, 0.0, disturbance="action_drift", disturbance_scale=-0.1)
    with pytest.raises(LatentFBError, match="noise_kind: expected one of \\('action_bias', 'action_drift'\\)"):
        ActionNoiseStep({ACTION: STD}, 0.0, disturbance="action_delay", disturbance_scale=0.1)
    step = ActionNoiseStep({ACTION: STD}, 0.0, disturbance="action_drift", disturbance_scale=0.1)
    with pytest.raises(LatentFBError, match="episode_length: expected a whole number of steps ≥ 1"):
        step.reseed(SEEDS, 0)


def test_disturbances_sweep_through_the_rollout_loop(tmp_path):
    """executed action − the expert's own action at the observed state = the disturbance, step by step."""
    stats = {OBS_STATE: {"mean": [0.0] * 28, "std": [1.0] * 28}, ACTION: {"mean": [0.0] * 3, "std": STD.tolist()}}
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "stats.json").write_text(json.dumps(stats))
    env = FetchPushEnvConfig(render_mode=None)
    result = evaluate_kinds([], env, ["action_bias", "action_drift"], [0, 0.3], n_episodes=2, batch_size=2, seed=3,
                            reference_stats=tmp_path, include_expert=True, progress=False,
                            trajectory_key=OBS_STATE)  # fmt: skip
    expert = EXPERTS["fetch_push"](env)
    draws = reference_draws(env.episode_length, [3, 4])
    for kind in ("action_bias", "action_drift"):
        row = result["kinds"][kind]["policies"]["expert"]
        assert row["noise_keys"] == [ACTION] and "2 action_bias" in result["kinds"][kind]["noise_seeding"]
        for b, episode in enumerate(row["episode_trajectories"][1]):
            actions, states = np.array(episode["action"]), np.array(episode["observation"])
            residual = actions - np.stack([expert(s.astype(np.float32)) for s in states])
            steps = len(residual)
            if kind == "action_bias":
                expected = np.broadcast_to(0.3 * STD * draws[0, b], residual.shape)
            else:
                expected = np.cumsum(0.3 * STD / math.sqrt(env.episode_length) * draws[:steps, b], axis=0)
            np.testing.assert_allclose(residual, expected, rtol=1e-4, atol=1e-5)
        control = row["episode_trajectories"][0]
        for episode in control:  # severity 0: the expert's own actions
            actions, states = np.array(episode["action"]), np.array(episode["observation"])
            np.testing.assert_allclose(actions, np.stack([expert(s.astype(np.float32)) for s in states]), atol=1e-6)

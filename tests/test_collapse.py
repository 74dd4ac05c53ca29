"""The collapse diagnostic (`evaluation.collapse`): the probe's geometry, the expert's modes against the branch it acts
in, the AUROC against scipy's Mann–Whitney U, the skill actions against the policy's own Algorithm 1, a diagnosis of a
committed demo model on real DART demos, and the errors."""

from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.utils.constants import ACTION, OBS_STATE
from scipy.stats import mannwhitneyu

from lerobot_latentfb.datasets.collect import collect_episodes
from lerobot_latentfb.envs import FetchPushEnvConfig
from lerobot_latentfb.envs.experts import FETCH_PUSH_MODES, FetchPushExpert
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.collapse import (
    BLOCK,
    GOAL,
    GRIP,
    PROBE_OFFSETS,
    ExpertFrames,
    auroc,
    diagnose,
    moved_along_line,
    push_direction,
    skill_actions,
    switch_signals,
    switcher_and_posterior,
    youden_threshold,
)
from lerobot_latentfb.evaluation.loading import load_policy

DEMO = Path(__file__).parents[1] / "benchmarks" / "fetchpush" / "demo_models" / "checkpoints"


@pytest.fixture(scope="module")
def demo_episodes() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(states, actions, episode index) of 4 DART demos (σ = 0.3, as the benchmarks collect), from the real env."""
    episodes = collect_episodes(FetchPushEnvConfig(), 4, seed=777000, progress=False, execution_noise=0.3)
    states = np.concatenate([e.observations[OBS_STATE] for e in episodes])
    actions = np.concatenate([e.actions for e in episodes])
    return states, actions, np.concatenate([np.full(len(e.actions), i) for i, e in enumerate(episodes)])


@pytest.fixture(scope="module")
def demo_states(demo_episodes) -> np.ndarray:
    return demo_episodes[0]


def random_states(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-0.3, 0.3, size=(n, 28)).astype(np.float32) + 1.0


@pytest.mark.parametrize("offset", [*PROBE_OFFSETS, 0.1])
def test_the_probe_moves_gripper_and_block_together_to_the_offset_along_the_original_push_line(offset):
    states = random_states(64)
    u = push_direction(states)
    assert np.allclose(np.linalg.norm(u, axis=1), 1.0)
    moved = moved_along_line(states, offset, u)
    # the block lies `offset` m from the goal along the ORIGINAL block→goal direction (past it for offset > 0)
    assert np.allclose(moved[:, BLOCK] - moved[:, GOAL], offset * u, atol=1e-6)
    # every relative dimension is kept: gripper − block, the goal, the gripper's height and the rest of the state
    assert np.allclose(moved[:, GRIP] - moved[:, BLOCK], states[:, GRIP] - states[:, BLOCK], atol=1e-6)
    kept = np.ones(28, dtype=bool)
    kept[GRIP], kept[BLOCK] = False, False
    assert np.array_equal(moved[:, kept], states[:, kept])
    if offset > 0:  # past the goal the moved state's own block→goal direction points back along −u
        assert np.allclose(push_direction(moved), -u, atol=1e-5)


def test_the_experts_mode_names_the_branch_it_acts_in():
    expert = FetchPushExpert()
    goal = np.array([1.3, 0.75, 0.42])
    state = np.zeros(28, dtype=np.float32)
    state[25:28] = goal

    def at(grip: list[float], block: list[float]) -> np.ndarray:
        s = state.copy()
        s[0:3], s[3:6] = grip, block
        s[6:9] = s[3:6] - s[0:3]
        return s

    hold = at([1.0, 0.75, 0.42], [1.29, 0.75, 0.42])  # block within the hold radius of the goal
    push = at([1.17, 0.75, 0.42], [1.2, 0.75, 0.42])  # gripper just behind the block on its push line, at height
    ahead = at([1.25, 0.75, 0.42], [1.2, 0.75, 0.42])  # gripper between block and goal: it must get behind first
    assert [expert.mode(s) for s in (hold, push, ahead)] == list(FETCH_PUSH_MODES)
    assert np.array_equal(expert(hold), np.zeros(3, dtype=np.float32))
    # in push mode the gripper moves toward the goal; approaching from ahead of the block it does not go straight on
    assert expert(push)[0] > 0 and not np.allclose(expert(ahead), expert(push))
    # every mode is one FETCH_PUSH_MODES names, on states the expert visits and on random ones
    assert {expert.mode(s) for s in random_states(500)} <= set(FETCH_PUSH_MODES)


def test_auroc_is_mann_whitney_u_over_the_pairs_with_ties_counted_half():
    rng = np.random.default_rng(3)
    for _ in range(20):
        scores = rng.integers(0, 6, size=17).astype(float)  # ties on purpose
        positive = rng.random(17) < 0.3
        if positive.all() or not positive.any():
            continue
        u = mannwhitneyu(scores[positive], scores[~positive]).statistic
        assert auroc(scores, positive) == pytest.approx(u / (positive.sum() * (~positive).sum()))
    assert auroc(np.array([1.0, 2.0]), np.array([True, True])) is None  # one class: nothing to separate
    assert auroc(np.array([3.0, 1.0, 2.0]), np.array([True, False, False])) == 1.0


def test_the_skill_actions_are_what_the_policy_executes_at_the_mean_latent(demo_states):
    loaded = load_policy("model", DEMO / "latentfb_C20_f100_s2", None, "cpu")
    loaded.policy.config.sample_latent = False  # the core module reads the same config object on each call
    executed, means = skill_actions(loaded, demo_states)
    assert means.shape == (len(demo_states), 20, 3) and executed.shape == (len(demo_states),)
    loaded.policy.reset()
    batch = loaded.preprocessor({OBS_STATE: torch.from_numpy(demo_states)})
    action = loaded.postprocessor(loaded.policy.select_action(batch)).numpy()
    assert np.allclose(means[np.arange(len(demo_states)), executed], action, atol=1e-5)
    assert np.array_equal(loaded.policy.last_skill.numpy(), executed)


def test_a_demo_model_is_diagnosed_on_real_demos(demo_states):
    frames = ExpertFrames.of(demo_states)
    assert (frames.modes == "push").any() and set(frames.modes) <= set(FETCH_PUSH_MODES)
    d = diagnose(load_policy("model", DEMO / "latentfb_C20_f100_s2", None, "cpu"), frames)
    assert d["push_frames"] == int((frames.modes == "push").sum())
    assert 0 <= d["push_skill"] < 20 and 0 < d["push_skill_share"] <= 1
    assert list(d["probe"]) == ["-0.03", "+0.00", "+0.03"]
    for probe in d["probe"].values():
        assert 0 <= probe["push_skill_executed"] <= 1 and np.isfinite(probe["executed"])
    # the reading of this model, on new demos: its push skill keeps pushing along u past the goal
    assert d["probe"]["+0.03"]["push_skill"] > 0
    miss = d["near_goal_miss_rate"]
    assert (miss is None) == (d["near_goal_frames"] == 0) and (miss is None or 0 <= miss <= 1)
    assert "switch_miss" not in d  # frames without actions: no task-free signals


def test_the_task_free_signals_read_the_switcher_against_the_posterior_on_the_demos_actions(demo_episodes):
    states, actions, episodes = demo_episodes
    loaded = load_policy("model", DEMO / "latentfb_C20_f100_s2", None, "cpu")
    d = diagnose(loaded, ExpertFrames.of(states, actions, episodes))
    prior, posterior = switcher_and_posterior(loaded, states, actions)
    loaded.policy.config.sample_latent = False  # infer_skills at μ(o), as the diagnostic reads it
    batch = loaded.preprocessor({OBS_STATE: torch.from_numpy(states), ACTION: torch.from_numpy(actions)})
    skills = loaded.policy.infer_skills(batch)
    assert np.array_equal(prior, skills.skill_prior.argmax(-1).numpy())
    assert np.array_equal(posterior, skills.skill_posterior.argmax(-1).numpy())
    assert d["switch_miss"] == switch_signals(prior, posterior, episodes)
    assert 0 < d["switch_miss"]["all"] < 1


def test_bad_input_to_the_diagnostic_is_refused_by_name(demo_states):
    with pytest.raises(LatentFBError, match=r"states.*\(N, 28\) FetchPush states.*\(5, 25\)"):
        ExpertFrames.of(np.zeros((5, 25)))
    held = ExpertFrames(demo_states[:3], np.array(["hold"] * 3))
    with pytest.raises(LatentFBError, match="frames.*held-out frames where the expert pushes.*none of 3"):
        diagnose(load_policy("model", DEMO / "latentfb_C20_f100_s0", None, "cpu"), held)
    loaded = load_policy("model", DEMO / "latentfb_C20_f100_s0", None, "cpu")
    loaded.policy.config.controller = "pi"
    with pytest.raises(LatentFBError, match="policy.controller.*the P law on one frame"):
        skill_actions(loaded, demo_states)


def test_the_switch_signals_count_misses_on_all_frames_on_changes_within_episodes_and_on_rare_skills():
    posterior = np.array([0, 0, 1, 1, 0, 0] + [0] * 14 + [2])  # 21 frames; skill 2 on one frame: rare (< 5%)
    episodes = np.array([0] * 4 + [1] * 17)
    prior = posterior.copy()
    prior[2] = 0  # a missed change (episode 0, 0 → 1)
    prior[4] = 1  # episode 1 starts with skill 0 after episode 0's skill 1: no change counted there
    prior[20] = 0  # the rare skill's frame missed, also a change
    signals = switch_signals(prior, posterior, episodes)
    assert signals["all"] == pytest.approx(3 / 21)
    # changes within an episode: frames 2 (0→1), 20 (0→2); frame 4 starts a new episode: not a change
    assert signals["changes"] == pytest.approx(2 / 2)
    assert signals["rare"] == 1.0  # skill 2 is the only rare one (1 of 21 frames)
    same = switch_signals(posterior, posterior, episodes)
    assert same == {"all": 0.0, "changes": 0.0, "rare": 0.0}
    assert switch_signals(np.zeros(5, int), np.zeros(5, int), np.zeros(5, int))["changes"] is None  # no change


def test_youdens_cut_is_the_best_midpoint_by_brute_force():
    rng = np.random.default_rng(4)
    for _ in range(30):
        scores = rng.integers(0, 8, size=12).astype(float)
        positive = rng.random(12) < 0.4
        cut = youden_threshold(scores, positive)
        if positive.all() or not positive.any() or len(set(scores)) < 2:
            assert cut is None
            continue
        values = sorted(set(scores))
        best = max((np.mean(scores[positive] > t) - np.mean(scores[~positive] > t), -t)
                   for t in [(a + b) / 2 for a, b in zip(values[:-1], values[1:], strict=True)])  # fmt: skip
        assert cut[1] - cut[2] == pytest.approx(best[0]) and cut[0] == pytest.approx(-best[1])

"""Skill-transition statistics against values computed by hand on hand-made sequences."""

import numpy as np
import pytest

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation import skill_stats as ss

# Episode 1: runs 0,0 | 1,1,1 | 0 → R = 3 runs over T = 6 steps, 2 switches in 5 step pairs.
E1 = np.array([0, 0, 1, 1, 1, 0])
E2 = np.array([2, 2, 2, 2])  # one skill throughout
E3 = np.array([1])  # a single step: no step pairs


def test_run_lengths():
    assert ss.run_lengths(E1).tolist() == [2, 3, 1]
    assert ss.run_lengths(E2).tolist() == [4]
    assert ss.run_lengths(E3).tolist() == [1]


def test_per_episode_statistics():
    assert [ss.skills_used(e) for e in (E1, E2, E3)] == [2, 1, 1]
    # duration = mean run length / T = (6 / 3) / 6 = 1/3; a single run gives 1.
    assert ss.skill_duration(E1) == pytest.approx(1 / 3)
    assert ss.skill_duration(E2) == 1.0 and ss.skill_duration(E3) == 1.0
    assert ss.transition_fraction(E1) == pytest.approx(2 / 5)
    assert ss.transition_fraction(E2) == 0.0 and ss.transition_fraction(E3) == 0.0
    assert ss.stay_fraction(E1) == pytest.approx(3 / 5)


def test_mean_over_episodes():
    mean, std = ss.mean_over_episodes([ss.skill_duration(e) for e in (E1, E2, E3)])
    assert mean == pytest.approx(7 / 9)
    # population std of (1/3, 1, 1) around 7/9: sqrt(((4/9)² + 2 (2/9)²) / 3) = sqrt(24/243)
    assert std == pytest.approx(np.sqrt(24 / 243))


def test_transition_matrix():
    counts, prob = ss.transition_matrix([E1, E2, E3], n_skills=4)
    # E1 pairs: 0→0, 0→1, 1→1, 1→1, 1→0; E2: 2→2 three times; E3 none; skill 3 unused.
    assert counts.tolist() == [[1, 1, 0, 0], [1, 2, 0, 0], [0, 0, 3, 0], [0, 0, 0, 0]]
    np.testing.assert_allclose(prob[0], [0.5, 0.5, 0, 0])
    np.testing.assert_allclose(prob[1], [1 / 3, 2 / 3, 0, 0])
    np.testing.assert_allclose(prob[2], [0, 0, 1, 0])
    np.testing.assert_array_equal(prob[3], 0)


def test_usage_by_task():
    tasks = ["open the drawer", "turn on the stove", "open the drawer"]
    names, usage = ss.usage_by_task([E1, E2, E3], tasks, n_skills=3)
    assert names == ["open the drawer", "turn on the stove"]
    assert usage.tolist() == [[3, 4, 0], [0, 0, 4]]  # E1 (3, 3, 0) + E3 (0, 1, 0); E2 (0, 0, 4)


def test_topic_table():
    tasks = ["open the drawer", "open the cabinet", "turn on the stove"]
    usage = np.array([[4, 0], [2, 2], [0, 4]])  # shares (1, 0), (½, ½), (0, 1)
    table = ss.topic_table(tasks, usage, n_words=3)
    # skill 0: open 1 + ½, drawer 1, cabinet ½ ("the" is a stop word)
    assert table[0] == ["open", "drawer", "cabinet"]
    # skill 1: stove 1, turn 1 (ties alphabetical), then cabinet ½ and open ½
    assert table[1] == ["stove", "turn", "cabinet"]


def test_topic_table_skips_unused_skills_and_keeps_letters():
    table = ss.topic_table(["a", "b"], np.array([[5, 0, 1], [0, 0, 3]]), n_words=2)
    assert table == {0: ["a"], 2: ["b", "a"]}  # shares: skill 2 gets 1/6 of "a" and all of "b"
    assert ss.task_words("a") == ["a"]


@pytest.mark.parametrize(
    ("sequences", "n_skills", "key"),
    [
        ([], 3, "skills"),
        ([np.zeros((2, 2), dtype=int)], 3, r"skills\[0\]"),
        ([E1, np.array([], dtype=int)], 3, r"skills\[1\]"),
        ([np.array([0.0, 1.0])], 3, r"skills\[0\]"),
        ([E1, E2], 2, r"skills\[1\]"),  # skill 2 with C = 2
        ([np.array([-1, 0])], 2, r"skills\[0\]"),
    ],
)
def test_bad_sequences(sequences, n_skills, key):
    with pytest.raises(LatentFBError, match=key):
        ss.check_sequences(sequences, n_skills)


def test_one_task_per_episode():
    with pytest.raises(LatentFBError, match="tasks"):
        ss.usage_by_task([E1, E2], ["a"], n_skills=3)

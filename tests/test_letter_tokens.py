"""Task conditioning of the writing data: every frame carries the one-hot letter as
observation.environment_state, so a state-only latentfb policy reads state ⊕ letter (§IV-E)."""

import numpy as np
import pytest
import scipy.io
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.feature_utils import dataset_to_policy_features

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.datasets import character_trajectories as ct
from lerobot_latentfb.datasets import letters
from lerobot_latentfb.envs import letter_plant
from lerobot_latentfb.errors import LatentFBError

TOKEN = "observation.environment_state"


def tokens_match_tasks(dataset: LeRobotDataset) -> None:
    hf = dataset.hf_dataset.with_format("numpy")
    tasks = {int(i): t for t, i in zip(dataset.meta.tasks.index, dataset.meta.tasks["task_index"], strict=True)}
    expected = np.stack([letter_plant.one_hot(tasks[int(i)]) for i in hf["task_index"]])
    np.testing.assert_array_equal(np.stack(hf[TOKEN]), expected)


def test_letters_dataset_has_the_one_hot_letter(tmp_path):
    letters.write_letters_dataset(tmp_path / "l", "local/l", ["a", "z"], n_per_letter=2, progress=False)
    dataset = LeRobotDataset("local/l", root=tmp_path / "l")
    feature = dataset.features[TOKEN]
    assert feature["dtype"] == "float32" and feature["shape"] == (20,)
    assert feature["names"][:3] == ["letter_a", "letter_b", "letter_c"]
    tokens_match_tasks(dataset)
    config = LatentFBConfig(device="cpu", input_features=dataset_to_policy_features(dataset.meta.features))
    assert config.state_keys == ["observation.state", TOKEN] and config.obs_dim == 23


def test_uci_dataset_has_the_one_hot_letter(tmp_path):
    rng = np.random.default_rng(0)
    mixout = np.empty((1, 3), dtype=object)
    for i in range(3):
        mixout[0, i] = rng.standard_normal((3, 6))
    key = np.empty((1, 2), dtype=object)
    key[0, 0], key[0, 1] = "o", "q"
    scipy.io.savemat(
        tmp_path / "m.mat", {"mixout": mixout, "consts": {"charlabels": np.array([[2, 1, 2]]), "key": key}}
    )
    ct.write_character_dataset(tmp_path / "m.mat", tmp_path / "c", "local/c", progress=False)
    tokens_match_tasks(LeRobotDataset("local/c", root=tmp_path / "c"))


def test_one_hot_and_template():
    token = letter_plant.one_hot("q")
    assert token.dtype == np.float32 and token.sum() == 1 and letter_plant.LETTERS[int(token.argmax())] == "q"
    with pytest.raises(LatentFBError, match="letter"):
        letter_plant.one_hot("f")
    states, actions = letter_plant.template_episode("v")
    np.testing.assert_array_equal(states[0], letter_plant.START)
    np.testing.assert_allclose(states[1:], states[:-1] + actions[:-1])
    np.testing.assert_allclose(
        (states[-1] + actions[-1])[:2], np.subtract(letter_plant.WAYPOINTS["v"][-1], (0.0, 1.0)), atol=0.05
    )
    np.testing.assert_array_equal(letter_plant.template_episode("v")[0], states)  # noise-free: deterministic


def test_writer_errors(tmp_path):
    with pytest.raises(LatentFBError, match="episodes"):
        letters.write_letter_episodes(tmp_path / "none", "local/x", 20, [])
    tmp_path.joinpath("exists").mkdir()
    with pytest.raises(LatentFBError, match="root"):
        letters.write_letter_episodes(tmp_path / "exists", "local/x", 20, letters.episodes(["a"], 1))

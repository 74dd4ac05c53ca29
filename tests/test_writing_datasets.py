"""Writing-task data: synthetic letters and the UCI Character Trajectories loader produce valid
LeRobotDatasets; a wrong .mat structure is a LatentFBError."""

import numpy as np
import pytest
import scipy.io
import torch
from conftest import lerobot_train_here
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.datasets import character_trajectories as ct
from lerobot_latentfb.datasets import letters
from lerobot_latentfb.envs import letter_plant
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.scripts import writing_data


def episode_arrays(dataset: LeRobotDataset, key: str) -> list[np.ndarray]:
    hf = dataset.hf_dataset.with_format("numpy")
    values, index = np.stack(hf[key]), np.asarray(hf["episode_index"])
    return [values[index == e] for e in range(dataset.num_episodes)]


def check_consistent(dataset: LeRobotDataset) -> None:
    """Within each episode the state moves by the recorded action: x_{t+1} = x_t + u_t."""
    per_episode = zip(episode_arrays(dataset, "observation.state"), episode_arrays(dataset, "action"), strict=True)
    for states, actions in per_episode:
        np.testing.assert_allclose(states[1:], states[:-1] + actions[:-1], atol=1e-5)


def test_letters_dataset(tmp_path):
    letters.write_letters_dataset(tmp_path / "letters", "local/letters", ["a", "o"], n_per_letter=2, seed=1)
    dataset = LeRobotDataset("local/letters", root=tmp_path / "letters")
    assert dataset.num_episodes == 4
    assert dataset.features["observation.state"]["shape"] == dataset.features["action"]["shape"] == (3,)
    assert sorted(dataset.meta.tasks.index) == ["a", "o"]
    assert [t for ts in dataset.meta.episodes["tasks"] for t in ts] == ["a", "o", "a", "o"]
    check_consistent(dataset)
    states = episode_arrays(dataset, "observation.state")
    for episode in states:
        np.testing.assert_allclose(episode[0], [0.0, 0.0, letter_plant.PEN_UP])  # starts lifted at the origin
        assert episode[:, 2].min() < letter_plant.PEN_DOWN + letter_plant.TOLERANCE  # writes on the paper
    actions = episode_arrays(dataset, "action")
    assert all(np.all(a[-letter_plant.HOLD_STEPS :] == 0) for a in actions)  # and stops
    item = dataset[0]
    assert isinstance(item["observation.state"], torch.Tensor) and item["task"] == "a"


def test_letters_vary_per_sample():
    rng = np.random.default_rng(0)
    first, second = letters.letter_episode("z", rng), letters.letter_episode("z", rng)
    assert len(first[0]) != len(second[0]) or not np.allclose(first[0], second[0])


def test_unknown_letter():
    with pytest.raises(LatentFBError, match="letters"):
        next(letters.episodes(["a", "f"]))  # 'f' needs two strokes: not in the set


def make_mat(path, samples, labels, key=("a", "b"), **overrides):
    """A file with the structure of mixoutALL_shifted.mat."""
    mixout = np.empty((1, len(samples)), dtype=object)
    for i, s in enumerate(samples):
        mixout[0, i] = s
    key_cell = np.empty((1, len(key)), dtype=object)
    for i, k in enumerate(key):
        key_cell[0, i] = k
    variables = {"mixout": mixout, "consts": {"charlabels": np.array([labels]), "key": key_cell}}
    variables.update(overrides)
    scipy.io.savemat(path, variables)
    return path


@pytest.fixture
def velocities():
    rng = np.random.default_rng(0)
    return [rng.standard_normal((3, t)) for t in (12, 9, 10, 7)]


def test_character_trajectories_dataset(tmp_path, velocities):
    mat = make_mat(tmp_path / "mixoutALL_shifted.mat", velocities, [1, 2, 1, 2])
    ct.write_character_dataset(mat, tmp_path / "chars", "local/chars")
    dataset = LeRobotDataset("local/chars", root=tmp_path / "chars")
    assert dataset.num_episodes == 4 and dataset.fps == 200
    assert [t for ts in dataset.meta.episodes["tasks"] for t in ts] == ["a", "b", "a", "b"]
    check_consistent(dataset)
    all_states, all_actions = episode_arrays(dataset, "observation.state"), episode_arrays(dataset, "action")
    for states, actions, v in zip(all_states, all_actions, velocities, strict=True):
        assert len(states) == v.shape[1]
        np.testing.assert_allclose(states[0], 0.0)
        np.testing.assert_allclose(actions, v.T, atol=1e-6)  # full rate: action = velocity
        np.testing.assert_allclose(states[-1] + actions[-1], v.sum(1), atol=1e-5)  # integrated end point


def test_character_trajectories_stride_and_filters(tmp_path, velocities):
    mat = make_mat(tmp_path / "m.mat", velocities, [1, 2, 1, 2])
    kept = list(ct.episodes(mat, letters=["a"], stride=4, max_per_letter=1))
    assert len(kept) == 1 and kept[0][2] == "a"
    states, actions, _ = kept[0]
    assert len(states) == 3  # ⌈12 / 4⌉
    np.testing.assert_allclose(states[-1] + actions[-1], velocities[0].sum(1))
    np.testing.assert_allclose(states[1], velocities[0][:, :4].sum(1))
    with pytest.raises(LatentFBError, match="letters"):
        next(ct.episodes(mat, letters=["q"]))


@pytest.mark.parametrize(
    ("build", "key"),
    [
        (lambda p, v: make_mat(p, v, [1, 2, 1, 2], mixout=np.zeros((3, 3))), "mixout"),
        (lambda p, v: make_mat(p, v, [1, 2, 1]), "charlabels"),
        (lambda p, v: make_mat(p, v, [1, 2, 3, 1]), "charlabels"),
        (lambda p, v: make_mat(p, [s[:2] for s in v], [1, 2, 1, 2]), r"mixout\{1\}"),
        (lambda p, v: make_mat(p, v, [1, 2, 1, 2], consts={"charlabels": np.array([[1, 2]])}), "consts.key"),
        (lambda p, v: scipy.io.savemat(p, {"mixout": np.zeros(2)}), "consts"),
        (lambda p, v: p.write_bytes(b"not a mat file"), "mat_path"),
    ],
)
def test_wrong_structure(tmp_path, velocities, build, key):
    path = tmp_path / "bad.mat"
    build(path, velocities)
    with pytest.raises(LatentFBError, match=key):
        ct.read_character_trajectories(path)


def test_missing_file(tmp_path):
    with pytest.raises(LatentFBError, match="mat_path"):
        ct.read_character_trajectories(tmp_path / "nope.mat")


def test_writing_data_command(tmp_path, velocities):
    writing_data.main([f"--root={tmp_path / 'l'}", "--letters=[v,w]", "--n_per_letter=1", "--progress=false"])
    assert LeRobotDataset("local/letters", root=tmp_path / "l").num_episodes == 2
    mat = make_mat(tmp_path / "m.mat", velocities, [1, 2, 1, 2])
    args = [
        f"--root={tmp_path / 'c'}",
        "--source=uci",
        f"--mat_path={mat}",
        "--stride=2",
        "--repo_id=local/c",
    ]
    writing_data.main([*args, "--progress=false"])
    dataset = LeRobotDataset("local/c", root=tmp_path / "c")
    assert dataset.num_episodes == 4 and dataset.fps == 100
    with pytest.raises(SystemExit, match="error: mat_path"):
        writing_data.main([f"--root={tmp_path / 'x'}", "--source=uci"])


@pytest.mark.slow
@pytest.mark.parametrize("source", ["synthetic", "uci"])
def test_lerobot_train_trains_on_writing_datasets_with_the_history_encoder(source, tmp_path, velocities):
    """Both writing datasets train under LeRobot's `lerobot-train` main, with the paper's LSTM history encoder. In this
    process: the dataset is what varies here, and the command's own process is tested in tests/test_lerobot_train.py
    (a subprocess pays ~10 s of LeRobot's imports)."""
    root = tmp_path / "data"
    if source == "synthetic":
        letters.write_letters_dataset(root, "local/w", ["a", "o"], n_per_letter=2, seed=1)
    else:
        ct.write_character_dataset(make_mat(tmp_path / "m.mat", velocities, [1, 2, 1, 2]), root, "local/w")
    lerobot_train_here(
        "--policy.type=latentfb", "--policy.n_obs_steps=4", "--policy.n_skills=4", "--policy.device=cpu",
        "--dataset.repo_id=local/w", f"--dataset.root={root}", f"--output_dir={tmp_path / 'run'}", "--steps=3",
        "--batch_size=8", "--save_freq=3", "--num_workers=0", "--wandb.enable=false",
    )  # fmt: skip
    assert (tmp_path / "run" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()

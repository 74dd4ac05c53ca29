"""latentfb-frechet (Fig. 6) on tiny policies: rollout latents vs each policy's own demo latents, per
time step, on the writing and FetchPush envs; report files, keys and bad input."""

import json
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.datasets import letters
from lerobot_latentfb.datasets.collect import collect_episodes, write_dataset
from lerobot_latentfb.envs import FetchPushEnvConfig
from lerobot_latentfb.envs.writing import WritingEnvConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.latent_frechet import SWEEPS, evaluate_latent_frechet, hold_end
from lerobot_latentfb.reports.frechet_report import write_frechet_report
from lerobot_latentfb.training import train_in_memory

HEADS = ("latentfb", "mdn")
SWEEP_KEYS = {"scales", "frechet", "frechet_mean", "frechet_mean_relative", "frechet_final"} | {
    "success",
    "final_displacement",
    "skills_used",
}


def tiny_policies(root: Path, repo_id: str, heads=HEADS) -> dict[str, Path]:
    dataset = LeRobotDataset(repo_id, root=root / "data")
    paths = {}
    for head in heads:
        # Deterministic execution (mean z, mean action, no persistence): the σ = 0 checks below need it.
        config = LatentFBConfig(head=head, n_skills=3, latent_dim=4, hidden_dims=(16, 16), n_latent_samples=2,
                                sample_latent=False, sample_action=False, skill_persistence=0.0)  # fmt: skip
        config.device = "cpu"
        paths[head] = train_in_memory(config, dataset, 10, 32, seed=0, output_dir=root / head, progress=False)
    return paths


@pytest.fixture(scope="module")
def writing(tmp_path_factory) -> tuple[Path, dict[str, Path]]:
    root = tmp_path_factory.mktemp("writing")
    letters.write_letters_dataset(root / "data", "local/letters", ["a", "o"], n_per_letter=3, progress=False)
    return root, tiny_policies(root, "local/letters", (*HEADS, "bc"))


def check_result(result: dict, n_scales: int) -> None:
    assert {"env", "episode_seeds", "command", "machine", "dataset", "noise_scales", "plant_noise_scales"} <= set(
        result
    )
    for p in result["policies"].values():
        assert {"path", "head", "latent_dim", "noise_keys", "n_demo_episodes", "demo_skills_used"} <= set(p)
        assert p["demo_latent_variance"] > 0
        for sweep in SWEEPS:
            assert set(p[sweep]) == SWEEP_KEYS and len(p[sweep]["frechet"]) == n_scales
            assert all(len(c) > 0 and min(c) >= 0 for c in p[sweep]["frechet"])


def test_writing_env_files_keys_and_own_space(writing, tmp_path):
    root, ckpts = writing
    result = evaluate_latent_frechet(
        [ckpts[h] for h in HEADS],
        WritingEnvConfig(letter="o"),
        "local/letters",
        root / "data",
        [0.0, 0.3],
        [0.0, 0.3],
        policy_names=list(HEADS),
        n_episodes=2,
        noise_keys=["observation.state"],
        hold_demo_end=True,
        progress=False,
    )
    check_result(result, 2)
    assert result["dataset"]["demo_task"] == "o" and result["episode_seeds"] == [1000, 1001]
    length = WritingEnvConfig(letter="o").episode_length
    for p in result["policies"].values():
        assert p["n_demo_episodes"] == 3 and p["noise_keys"] == ["observation.state"]
        assert all(len(c) == length for s in SWEEPS for c in p[s]["frechet"])  # demos held to the rollout end
        # σ = 0: rollouts and demos start at the same pen state and token, so z_0 coincide in the policy's
        # own latent space: the distance at t = 0 vanishes (up to the 1e-6 covariance ridge).
        assert p["observation"]["frechet"][0][0] < 1e-4 and p["plant"]["frechet"][0] == p["observation"]["frechet"][0]
        assert p["observation"]["frechet"][1] != p["observation"]["frechet"][0]
    paths = write_frechet_report(result, tmp_path / "out")
    assert json.loads(paths["json"].read_text())["policies"].keys() == set(HEADS)
    table = paths["md"].read_text()
    assert "## observation noise" in table and "## plant noise" in table and "| latentfb (latentfb) |" in table
    assert "OWN encoding" in table
    assert paths["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_fetch_push_env(tmp_path):
    env_cfg = FetchPushEnvConfig()
    write_dataset(collect_episodes(env_cfg, 3, seed=0, progress=False), env_cfg, "local/push", tmp_path / "data", False)
    ckpts = tiny_policies(tmp_path, "local/push")
    result = evaluate_latent_frechet(
        list(ckpts.values()),
        env_cfg,
        "local/push",
        tmp_path / "data",
        [0.0, 0.2],
        [0.0, 0.2],
        n_episodes=2,
        progress=False,
    )
    check_result(result, 2)
    assert result["dataset"]["demo_task"] is None  # the env's task id is no dataset task: all demos
    for p in result["policies"].values():
        assert p["n_demo_episodes"] == 3 and all(len(c) == 50 for c in p["plant"]["frechet"])


@pytest.mark.slow
def test_cli(writing, tmp_path, command):
    root, ckpts = writing
    done = command(
        "latentfb-frechet", f"--policy_paths=[{ckpts['latentfb']},{ckpts['mdn']}]", "--policy_names=[fb,mdn]",
        "--env.type=writing", "--env.letter=a", "--dataset.repo_id=local/letters", f"--dataset.root={root / 'data'}",
        "--noise_scales=[0,0.2]", "--plant_noise_scales=[0,0.2]", "--n_episodes=2", f"--output_dir={tmp_path}",
    )  # fmt: skip
    assert not done.failed, done.stderr[-3000:]
    result = json.loads((tmp_path / "frechet.json").read_text())
    assert set(result["policies"]) == {"fb", "mdn"} and "--env.letter=a" in result["command"]
    assert result["dataset"]["demo_task"] == "a" and (tmp_path / "frechet.png").is_file()


def test_cli_rejects_a_bad_flag_with_one_error_line(writing, tmp_path, command):
    root, ckpts = writing
    done = command("latentfb-frechet", f"--policy_paths=[{ckpts['latentfb']}]", "--env.type=writing",
                   "--dataset.repo_id=local/letters", f"--dataset.root={root / 'data'}", "--n_episodes=1",
                   f"--output_dir={tmp_path}")  # fmt: skip
    assert done.failed and "error: n_episodes" in done.stderr


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"plant_noise_scales": [0.2, 0.1]}, "plant_noise_scales"),
        ({"plant_noise_scales": [0.0, -1.0]}, "plant_noise_scales\\[1\\]"),
        ({"n_episodes": 1}, "n_episodes"),
        ({"demo_task": "z"}, "demo_task"),
        ({"heads": ["bc"]}, "policy 'bc'"),
    ],
)
def test_bad_input(writing, kwargs, key):
    root, ckpts = writing
    heads = kwargs.pop("heads", ["mdn"])
    args = {"plant_noise_scales": [0.0], "n_episodes": 2, **kwargs}
    with pytest.raises(LatentFBError, match=key):
        evaluate_latent_frechet(
            [ckpts[h] for h in heads], WritingEnvConfig(), "local/letters", root / "data", [0.0], progress=False, **args
        )


def test_hold_end_repeats_the_final_latent():
    held = hold_end([np.arange(6.0).reshape(3, 2), np.ones((5, 2))], 5)
    np.testing.assert_array_equal(held[0], [[0, 1], [2, 3], [4, 5], [4, 5], [4, 5]])
    np.testing.assert_array_equal(held[1], np.ones((5, 2)))

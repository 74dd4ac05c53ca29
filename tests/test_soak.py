"""The soak's short version: every head, on adversarial data, stays finite (benchmarks/soak.py runs 10k steps)."""

import numpy as np
import pytest
from conftest import HEADS
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.datasets.collect import collect_episodes, write_dataset
from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
from lerobot_latentfb.evaluation.soak import adversarial, soak


@pytest.fixture(scope="module")
def adversarial_root(tmp_path_factory):
    env_cfg = FetchPushEnvConfig()
    episodes = collect_episodes(env_cfg, 3, seed=0)
    bad = adversarial(episodes)
    obs = np.concatenate([e.observations["observation.state"] for e in bad])
    assert (obs[:, :3] == 0.5).all() and (bad[0].actions[:30] == 0).all()  # what the data is meant to be
    clean = np.concatenate([e.observations["observation.state"] for e in episodes])
    assert np.abs(obs).max() > 10 * np.abs(clean).max()  # the outliers
    root = tmp_path_factory.mktemp("soak") / "adversarial"
    write_dataset(bad, env_cfg, "local/fetch_push", root, progress=False)
    return root


@pytest.mark.parametrize("head", HEADS)
def test_short_soak_on_adversarial_data_stays_finite(head, adversarial_root, tmp_path):
    dataset = LeRobotDataset("local/fetch_push", root=adversarial_root)
    result = soak(LatentFBConfig(head=head, device="cpu"), dataset, 300, 64, tmp_path, every=50)
    assert result["non_finite_parameters"] == [] and result["loss_error"] is None
    if head != "bc":
        assert 0 < result["max_abs_z"] < 1e3 and 0 < result["max_sigma"] < 1e3 and 0 < result["max_gain"] < 1e3

"""metaworld_state with a small camera (--env.image_size) and LeRobot's 4 state dims (--env.state=agent_pos)."""

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from test_bad_input import raises
from test_metaworld_collect import FAST, eval_observation, to_uint8_hwc

from lerobot_latentfb.envs.metaworld import STATE_NAMES, MetaworldStateEnvConfig
from lerobot_latentfb.scripts.collect import main

CAMERA = ["--env.image_size=16", "--env.state=agent_pos"]


def test_small_camera_demos_are_what_eval_feeds(tmp_path, capsys):
    root = tmp_path / "cam"
    main(["--env.type=metaworld_state", "--env.task=reach-v3", *CAMERA, "--n_episodes=1", "--seed=2",
          f"--root={root}", "--repo_id=l/cam", *FAST])  # fmt: skip
    assert "expert success: 1/1" in capsys.readouterr().out
    ds = LeRobotDataset("l/cam", root=root)
    assert ds.features["observation.image"]["shape"] == (16, 16, 3)
    assert ds.features["observation.state"]["names"] == STATE_NAMES[:4]  # hand xyz + gripper: LeRobot's agent_pos
    first = ds[0]
    env_cfg = MetaworldStateEnvConfig(task="reach-v3", image_size=16, state="agent_pos")
    expected = eval_observation(env_cfg, seed=2)
    np.testing.assert_array_equal(to_uint8_hwc(first["observation.image"]),
                                  to_uint8_hwc(expected["observation.image"][0]))  # fmt: skip
    full = eval_observation(MetaworldStateEnvConfig(task="reach-v3"), seed=2)["observation.state"][0]
    torch.testing.assert_close(first["observation.state"], full[:4], rtol=0, atol=0)
    frames = ds.hf_dataset.with_format("numpy")["observation.image"]
    assert np.abs(frames[0].astype(int) - frames[-1]).mean() > 0  # the camera sees the arm move


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [("image_size", 4, "env.image_size.*\\[8, 480\\]"), ("state", "hand", "env.state.*agent_pos")],
)
def test_bad_camera_options_are_latentfb_errors(field, value, pattern):
    with raises(pattern):
        MetaworldStateEnvConfig(task="reach-v3", **{field: value})

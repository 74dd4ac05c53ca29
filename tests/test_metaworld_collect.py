"""latentfb-collect on MetaWorld: multi-task state demos and camera demos are what lerobot-eval feeds."""

import warnings

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs.configs import MetaworldEnv as LeRobotMetaworldConfig
from lerobot.envs.utils import preprocess_observation

from lerobot_latentfb.datasets.collect import collect_episodes, make_task_envs, resize_like_lerobot
from lerobot_latentfb.envs.metaworld import STATE_NAMES, MetaworldStateEnvConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.scripts.collect import main, parse, run

FAST = ["--progress=false"]
TASKS = {"push-v3": "Push the puck to a goal", "reach-v3": "Reach a goal position"}


def eval_observation(env_cfg, seed: int) -> dict[str, torch.Tensor]:
    """The first observation lerobot-eval's rollout gives a policy for `seed` (one env per task)."""
    vecs = make_task_envs(env_cfg, fast_render=env_cfg.type == "metaworld")
    try:
        obs, _ = vecs[0].reset(seed=[seed])
        return preprocess_observation(obs)
    finally:
        for vec in vecs:
            vec.close()


def test_multi_task_state_demos_are_what_eval_feeds(tmp_path, capsys):
    root = tmp_path / "ds"
    task_flag = "--env.task=" + ",".join(TASKS)
    run(parse(["--env.type=metaworld_state", task_flag, "--n_episodes=2", f"--root={root}", "--repo_id=l/mw", *FAST]))
    out = capsys.readouterr().out
    assert "Push the puck to a goal: 2/2 success" in out and "expert success: 4/4" in out
    ds = LeRobotDataset("l/mw", root=root)
    assert ds.num_episodes == 4 and set(ds.meta.tasks.index) == set(TASKS.values())
    assert (
        ds.features["observation.state"]["shape"] == (39,) and ds.features["observation.state"]["names"] == STATE_NAMES
    )
    assert ds.features["action"]["shape"] == (4,)
    frames = ds.hf_dataset.with_format(None)
    assert {ds.meta.tasks.index[i] for i in frames["task_index"]} == set(TASKS.values())
    for episode in range(ds.num_episodes):  # push-v3 seeds 0, 1, then reach-v3 seeds 0, 1
        first = ds[int(ds.meta.episodes["dataset_from_index"][episode])]
        name = list(TASKS)[episode // 2]
        assert first["task"] == TASKS[name]
        expected = eval_observation(MetaworldStateEnvConfig(task=name), seed=episode % 2)["observation.state"][0]
        torch.testing.assert_close(first["observation.state"], expected, rtol=0, atol=0)


def test_camera_demo_frames_are_eval_frames_resized(tmp_path, capsys):
    # Seed 3: the expert solves push-v3 in 50 steps and LeRobot's env terminates on success, so one camera
    # episode costs 50 renders at 480² (fast_render: ~0.1 s each on a CPU, ~0.5 s with shadows).
    root = tmp_path / "cam"
    args = ["--env.type=metaworld", "--env.task=push-v3", "--image_size=64", "--n_episodes=1", "--seed=3"]
    main([*args, "--fast_render=true", f"--root={root}", "--repo_id=l/cam", *FAST])
    assert "expert success: 1/1" in capsys.readouterr().out
    ds = LeRobotDataset("l/cam", root=root)
    assert ds.num_frames < 100 and ds.features["observation.image"]["dtype"] == "image"
    assert ds.features["observation.state"]["shape"] == (4,)
    frame = ds[0]
    assert frame["observation.image"].shape == (3, 64, 64) and frame["task"] == "Push the puck to a goal"
    # The frame is lerobot-eval's first 480² frame for this seed, resized as ImageCropResizeProcessorStep does.
    env_cfg = LeRobotMetaworldConfig(task="push-v3")
    eval_image = eval_observation(env_cfg, seed=3)["observation.image"][0]  # float CHW [0, 1]
    expected = resize_like_lerobot(to_uint8_hwc(eval_image), 64)
    np.testing.assert_array_equal(to_uint8_hwc(frame["observation.image"]), expected)
    # The expert reads the same raw 39-d state in both envs: the same trajectory as metaworld_state's.
    state_episode = collect_episodes(MetaworldStateEnvConfig(task="push-v3"), 1, seed=3, progress=False)[0]
    stored_states = ds.hf_dataset.with_format("numpy")["observation.state"]
    np.testing.assert_array_equal(stored_states, state_episode.observations["observation.state"][:, :4])


def to_uint8_hwc(image: torch.Tensor) -> np.ndarray:
    """A float CHW [0, 1] frame (dataset or preprocess_observation) back to the uint8 HWC it came from."""
    return (image * 255).round().to(torch.uint8).permute(1, 2, 0).numpy()


def test_unknown_metaworld_task_is_a_latentfb_error(tmp_path):
    with pytest.raises(LatentFBError, match="env.task.*unknown task.*'push-v9'"):
        MetaworldStateEnvConfig(task="push-v3,push-v9")
    with pytest.raises(SystemExit, match="error: env.task"):
        main(["--env.type=metaworld_state", "--env.task=mt11", f"--root={tmp_path / 'a'}", *FAST])
    with pytest.raises(SystemExit, match="error: env.task"):  # LeRobot's env has no mt10 group
        main(["--env.type=metaworld", "--env.task=mt10", f"--root={tmp_path / 'b'}", *FAST])
    with pytest.raises(SystemExit, match="error: image_size"):
        main(["--env.type=metaworld_state", "--image_size=64", f"--root={tmp_path / 'c'}", *FAST])


def test_the_experts_clipping_warning_stays_out_of_the_output():
    """MetaWorld's scripted policies warn on every step whose response exceeds ±1; the expert clips it, silently."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        episode = collect_episodes(MetaworldStateEnvConfig(task="button-press-topdown-v3"), 1, seed=0, progress=False)
    assert np.abs(episode[0].actions).max() <= 1.0  # clipped
    assert not [w for w in caught if "may be too high" in str(w.message)], [str(w.message) for w in caught]

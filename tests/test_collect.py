"""latentfb-collect against real MuJoCo: a loadable LeRobotDataset, filtering, and each error path."""

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_latentfb.datasets.collect import collect_episodes, write_dataset
from lerobot_latentfb.envs.experts import FetchPushExpert
from lerobot_latentfb.envs.fetch_push import STATE_NAMES, FetchPushEnvConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.scripts.collect import main

FAST = ["--progress=false"]


def test_collect_writes_a_loadable_dataset(tmp_path, capsys):
    root = tmp_path / "ds"
    main(["--env.type=fetch_push", "--n_episodes=3", "--seed=5", f"--root={root}", "--repo_id=local/t", *FAST])
    out = capsys.readouterr().out
    assert "expert success: 3/3" in out and "dropped 0" in out
    ds = LeRobotDataset("local/t", root=root)
    assert ds.num_episodes == 3 and ds.num_frames == 150 and ds.fps == 25
    assert ds.features["observation.state"]["shape"] == (28,)
    assert ds.features["observation.state"]["names"] == STATE_NAMES
    assert ds.features["action"]["names"] == ["dx", "dy", "dz"]
    for key, dim in [("observation.state", 28), ("action", 3)]:
        assert {"mean", "std", "min", "max"} <= set(ds.meta.stats[key])
        assert ds.meta.stats[key]["mean"].shape == (dim,)
    frame = ds[0]
    assert frame["observation.state"].shape == (28,) and frame["action"].shape == (3,)
    assert frame["task"] == "Push the block to the target."


def test_failed_episodes_are_dropped_or_kept(tmp_path, capsys):
    # Two steps are too few for the expert: every episode fails.
    args = ["--env.episode_length=2", "--n_episodes=2", *FAST]
    with pytest.raises(SystemExit, match="error: .*at least one successful episode"):  # one line, no traceback
        main([*args, f"--root={tmp_path / 'dropped'}"])
    assert not (tmp_path / "dropped").exists()
    assert "dropped 2 failed" in capsys.readouterr().out
    main([*args, f"--root={tmp_path / 'kept'}", "--keep_failed=true"])
    assert LeRobotDataset("local/fetch_push", root=tmp_path / "kept").num_frames == 4


def test_collect_errors(tmp_path):
    root = f"--root={tmp_path / 'ds'}"
    with pytest.raises(SystemExit, match="env.type"):
        main(["--env.type=pusht", root, *FAST])  # a registered env without a scripted expert
    with pytest.raises(SystemExit, match="env.task"):
        main(["--env.type=fetch_push", "--env.task=FetchReach-v4", root, *FAST])
    with pytest.raises(SystemExit, match="n_episodes"):
        main(["--n_episodes=0", root, *FAST])
    with pytest.raises(SystemExit, match="does not exist yet"):
        main([f"--root={tmp_path}", *FAST])
    with pytest.raises(LatentFBError, match="at least one episode"):
        write_dataset([], FetchPushEnvConfig(), "local/x", tmp_path / "empty")


def test_episode_seeds_are_reproducible():
    a = collect_episodes(FetchPushEnvConfig(), n_episodes=2, seed=7, progress=False)
    b = collect_episodes(FetchPushEnvConfig(), n_episodes=1, seed=8, progress=False)
    assert [e.seed for e in a] == [7, 8]
    assert (a[1].observations["observation.state"] == b[0].observations["observation.state"]).all()


def test_dart_records_the_clean_expert_action_while_executing_a_noisy_one():
    clean = collect_episodes(FetchPushEnvConfig(), n_episodes=1, seed=3, progress=False)[0]
    dart = collect_episodes(FetchPushEnvConfig(), n_episodes=1, seed=3, progress=False, execution_noise=0.3)[0]
    again = collect_episodes(FetchPushEnvConfig(), n_episodes=1, seed=3, progress=False, execution_noise=0.3)[0]
    states = dart.observations["observation.state"]
    assert (states[0] == clean.observations["observation.state"][0]).all()  # same reset
    assert not np.allclose(states[1:], clean.observations["observation.state"][1:])  # execution was perturbed
    # The recorded label is the expert's action at the visited (perturbed) state, not the executed one.
    expert = FetchPushExpert()
    np.testing.assert_array_equal(dart.actions, np.stack([expert(s) for s in states]))
    np.testing.assert_array_equal(dart.actions, again.actions)  # seeded
    with pytest.raises(LatentFBError, match="execution_noise"):
        collect_episodes(FetchPushEnvConfig(), n_episodes=1, seed=3, progress=False, execution_noise=-1)

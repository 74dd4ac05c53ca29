"""A multi-task, camera + state + task-string latentfb policy through LeRobot's metaworld env: latentfb-collect
(LeRobot's own `--env.type=metaworld`, in this process) → lerobot-train → lerobot-eval, LeRobot's two as real
subprocesses on real MuJoCo envs.

lerobot-eval runs `--env.type=metaworld_state` at 480² with `agent_pos`: LeRobot's MetaworldEnv (a subclass: its
render, its upright flip, its 4 state dims) with shadows off and a step limit it honours. LeRobot's own env type runs
every episode to 500 steps at 2–4 steps/s here (5 to 10 minutes for one episode), the same code path."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import lerobot_eval

from lerobot_latentfb.scripts.collect import main as collect_main

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
TASKS = "reach-v3,button-press-topdown-v3"


@pytest.mark.slow
def test_lerobot_eval_runs_a_multi_task_camera_policy_on_lerobots_metaworld_env(tmp_path):
    data = tmp_path / "metaworld"
    # 64² frames resized as the policy's preprocessor resizes eval's 480² renders. --fast_render (no shadows)
    # makes collection ~7x faster but changes the pixels: fine for this plumbing test, not for training a policy.
    collect_main(["--env.type=metaworld", f"--env.task={TASKS}", "--n_episodes=1", "--image_size=64",
                  "--fast_render=true", f"--root={data}", "--repo_id=local/metaworld", "--progress=false"])  # fmt: skip
    train = [
        str(BIN / "lerobot-train"), "--policy.type=latentfb", "--policy.device=cpu", "--policy.n_skills=4",
        "--policy.vision_backbone=small_cnn", "--policy.resize_shape=[64,64]", "--policy.task_encoder=table",
        "--dataset.repo_id=local/metaworld", f"--dataset.root={data}", f"--output_dir={tmp_path / 'run'}",
        "--steps=4", "--batch_size=8", "--save_freq=4", "--num_workers=0", "--wandb.enable=false",
    ]  # fmt: skip
    result = subprocess.run(train, env=ENV, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    ckpt = tmp_path / "run" / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((ckpt / "config.json").read_text())
    assert len(config["task_names"]) == 2 and config["input_features"]["observation.image"]["shape"] == [3, 64, 64]
    # One 10-step episode of one task: the env renders 480², the saved preprocessor resizes it, the policy reads the
    # env's task description (an unknown string would stop the run with a LatentFBError).
    info = lerobot_eval(ckpt, tmp_path / "eval", "--env.type=metaworld_state", "--env.task=reach-v3",
                        "--env.image_size=480", "--env.state=agent_pos", "--env.episode_length=10",
                        "--eval.n_episodes=1", "--eval.batch_size=1", timeout=600)  # fmt: skip
    assert info["overall"]["n_episodes"] == 1 and 0.0 <= info["overall"]["pc_success"] <= 100.0

"""Real `lerobot-train` subprocesses on a local LeRobotDataset; checkpoints load through LeRobot's factory."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from conftest import exception_chain, lerobot_eval, lerobot_train_here, run_rerun_once
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class, make_pre_post_processors

from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.scripts.collect import main as collect_main

LEROBOT_TRAIN = str(Path(sys.executable).with_name("lerobot-train"))


def lerobot_train(dataset_root: Path, output_dir: Path, *flags: str) -> subprocess.CompletedProcess:
    cmd = [
        LEROBOT_TRAIN, "--policy.type=latentfb", "--policy.device=cpu", "--dataset.repo_id=local/switching",
        f"--dataset.root={dataset_root}", f"--output_dir={output_dir}", "--steps=4", "--batch_size=16",
        "--save_freq=4", "--log_freq=2", "--num_workers=0", "--wandb.enable=false", *flags,
    ]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)


@pytest.mark.slow
# latentfb and mdn: a feedback head and a plain mixture (mdn_fb and bc save and load through the same class and
# processors; tests/test_contract.py checks every head's save/load in this process, without a subprocess each).
@pytest.mark.parametrize("head", ["latentfb", "mdn"])
def test_lerobot_train_writes_a_checkpoint_that_loads_and_acts(head, switching_dataset, tmp_path):
    result = lerobot_train(switching_dataset, tmp_path / "run", f"--policy.head={head}", "--policy.n_skills=4")
    assert result.returncode == 0, result.stderr[-3000:]
    ckpt = tmp_path / "run" / "checkpoints" / "last" / "pretrained_model"
    assert (ckpt / "model.safetensors").is_file() and (ckpt / "policy_preprocessor.json").is_file()

    # Load exactly as lerobot-eval does: config type → class via the factory, processors from the JSON.
    config = PreTrainedConfig.from_pretrained(ckpt)
    assert config.type == "latentfb" and config.head == head and config.n_skills == 4
    policy_cls = get_policy_class(config.type)
    assert policy_cls is LatentFBPolicy
    policy = policy_cls.from_pretrained(ckpt)
    pre, post = make_pre_post_processors(config, pretrained_path=str(ckpt))
    observation = {"observation.state": torch.tensor([-0.5, -0.5])}
    action = post(policy.select_action(pre(observation)))
    assert action.shape == (1, 2) and torch.isfinite(action).all()
    if head != "bc":
        assert policy.last_skill.shape == (1,)


def test_unknown_head_error_reaches_the_lerobot_train_user(switching_dataset, tmp_path):
    # LeRobot's lerobot-train main in this process: the same parser and config checks as the command
    with pytest.raises((Exception, SystemExit)) as raised:  # LeRobot's parser exits on a bad config
        lerobot_train_here("--policy.type=latentfb", "--policy.head=gmm", "--dataset.repo_id=local/switching",
                           f"--dataset.root={switching_dataset}", f"--output_dir={tmp_path / 'run'}")  # fmt: skip
    assert "policy.head: expected one of" in exception_chain(raised.value)
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["pi"])  # p through lerobot-train → lerobot-eval: tests/test_lasa.py
def test_lerobot_eval_runs_a_trained_policy_on_the_fetch_push_env(controller, tmp_path):
    """collect → lerobot-train → lerobot-eval --env.type=fetch_push, LeRobot's two as real subprocesses;
    controller=pi trains on LeRobot's delta-timestamp windows of 3 frames (with their `_is_pad` masks) and runs its
    integral in the env."""
    data = tmp_path / "fetch_push"
    collect_main(["--n_episodes=3", f"--root={data}", "--progress=false"])
    pi = ["--policy.controller=pi", "--policy.integral_window=3"] if controller == "pi" else []
    train = lerobot_train(data, tmp_path / "run", "--dataset.repo_id=local/fetch_push", "--policy.n_skills=4", *pi)
    assert train.returncode == 0, train.stderr[-3000:]
    ckpt = tmp_path / "run" / "checkpoints" / "last" / "pretrained_model"
    config = PreTrainedConfig.from_pretrained(ckpt)
    assert config.controller == controller and config.observation_delta_indices == ([-2, -1, 0] if pi else None)
    info = lerobot_eval(ckpt, tmp_path / "eval", "--env.type=fetch_push", "--eval.n_episodes=2", "--eval.batch_size=2")
    assert info["overall"]["n_episodes"] == 2 and 0.0 <= info["overall"]["pc_success"] <= 100.0
    assert list(info["per_group"]) == ["fetch_push"]


@pytest.mark.slow
def test_lerobot_train_with_a_history_encoder(switching_dataset, tmp_path):
    """--policy.n_obs_steps=3: LeRobot's loader delivers (B, 3, D) histories; the checkpoint acts step by step."""
    result = lerobot_train(switching_dataset, tmp_path / "run", "--policy.n_obs_steps=3", "--policy.n_skills=4")
    assert result.returncode == 0, result.stderr[-3000:]
    ckpt = tmp_path / "run" / "checkpoints" / "last" / "pretrained_model"
    policy = LatentFBPolicy.from_pretrained(ckpt)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(ckpt))
    assert policy.config.n_obs_steps == 3 and policy.model.backbone.history is not None
    for _ in range(4):
        action = post(policy.select_action(pre({"observation.state": torch.tensor([-0.5, -0.5])})))
    assert action.shape == (1, 2) and len(policy._obs_queue) == 3


TORCHRUN_TIMEOUT = 240  # s: 12× a run's time on 2 loaded cores


@pytest.mark.slow
def test_multi_process_training_across_two_cpu_processes(switching_dataset, tmp_path):
    """LeRobot's own multi-process training (its Accelerator) with this policy, 2 CPU processes over gloo.

    `accelerate launch --cpu --num_processes=2` starts ONE process here: accelerate's multi-CPU launch needs MPI
    (`--mpirun_hostfile`), which this machine lacks. torchrun, the launcher `accelerate launch --multi_gpu` uses,
    starts the two processes, and LeRobot's Accelerator picks them up from the environment (MULTI_CPU)."""
    torchrun = str(Path(sys.executable).with_name("torchrun"))
    script = str(Path(__file__).with_name("torchrun_train.py"))  # LeRobot's main, without its teardown (see there)
    cmd = [
        torchrun, "--standalone", "--nnodes=1", "--nproc_per_node=2", script, "--policy.type=latentfb",
        "--policy.device=cpu", "--policy.n_skills=4", "--dataset.repo_id=local/switching",
        f"--dataset.root={switching_dataset}", f"--output_dir={tmp_path / 'run'}", "--steps=4", "--batch_size=8",
        "--save_freq=4", "--log_freq=2", "--num_workers=0", "--wandb.enable=false",
    ]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    # about 20 s on 2 loaded cores; a rank can still hang inside gloo (seen once in a CI run at 4bdde65, after the
    # teardown fix in torchrun_train.py; 3 reruns under the same load took 20–23 s)
    clean = lambda: shutil.rmtree(tmp_path / "run", ignore_errors=True)  # noqa: E731
    result = run_rerun_once(cmd, env, TORCHRUN_TIMEOUT, "torchrun", clean)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Effective batch size: 8 x 2 = 16" in result.stdout + result.stderr  # two processes really trained
    ckpt = tmp_path / "run" / "checkpoints" / "last" / "pretrained_model"
    policy = LatentFBPolicy.from_pretrained(ckpt)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(ckpt))
    action = post(policy.select_action(pre({"observation.state": torch.tensor([-0.5, -0.5])})))
    assert action.shape == (1, 2) and torch.isfinite(action).all()

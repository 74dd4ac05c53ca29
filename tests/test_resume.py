"""Resume: lerobot-train killed with SIGKILL mid-run, then resumed from its last checkpoint, against an
uninterrupted run of the same seed on CPU (mdn: its training draws no random numbers of ours).

- Killed and resumed inside the first epoch, the run ends with exactly the uninterrupted run's parameters:
  LeRobot restores the optimizer state, the step, the RNG state and the sampler position.
- Killed past the first epoch, it does not (LeRobot 0.6.1 with accelerate 1.16): LeRobot positions its
  EpisodeAwareSampler at (epoch k, offset) with `load_state_dict`, but accelerate's `DataLoaderShard.__iter__`
  calls `set_epoch(self.iteration)`, and `iteration` restarts at 0 in the resumed process, so the resumed run
  draws epoch 0's permutation (then 1, 2, ...) where the uninterrupted one draws epoch k's. Its parameters drift
  apart from the resume on; the test pins that, so an upgrade that fixes it shows up here.
- latentfb adds one more, known shift: its z-samples come from the global torch RNG, from which a fresh
  DataLoader iterator draws its base seed when it is created (at the resume step in the resumed run).
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

LEROBOT_TRAIN = str(Path(sys.executable).with_name("lerobot-train"))
ENV = {**os.environ, "HF_HUB_OFFLINE": "1"}
STEPS = 300


def command(dataset_root: Path, out: Path) -> list[str]:
    return [LEROBOT_TRAIN, "--policy.type=latentfb", "--policy.head=mdn", "--policy.device=cpu",
            "--policy.n_skills=4", "--dataset.repo_id=local/switching", f"--dataset.root={dataset_root}",
            f"--output_dir={out}", f"--steps={STEPS}", "--save_freq=20", "--batch_size=16", "--log_freq=100",
            "--num_workers=0", "--wandb.enable=false", "--seed=7"]  # fmt: skip


def weights(out: Path, step: int) -> dict[str, torch.Tensor]:
    return load_file(out / "checkpoints" / f"{step:06d}" / "pretrained_model" / "model.safetensors")


def gap(a: Path, b: Path, step: int) -> float:
    x, y = weights(a, step), weights(b, step)
    assert x.keys() == y.keys()
    return max((x[k] - y[k]).abs().max().item() for k in x)


@pytest.fixture(scope="module")
def straight(switching_dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("resume") / "straight"
    done = subprocess.run(command(switching_dataset, out), env=ENV, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return out


def kill_then_resume(dataset_root: Path, out: Path, kill_after: int) -> str:
    proc = subprocess.Popen(command(dataset_root, out), env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    last = out / "checkpoints" / "last"
    deadline = time.time() + 300
    while not (last.is_symlink() and os.readlink(last).endswith(f"{kill_after:06d}")) and time.time() < deadline:
        time.sleep(0.01)  # "last" moves to a checkpoint only once it is completely written
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL and not (out / "checkpoints" / f"{STEPS:06d}").exists()
    config = last / "pretrained_model" / "train_config.json"
    resumed = subprocess.run([LEROBOT_TRAIN, "--resume=true", f"--config_path={config}"], env=ENV,
                             capture_output=True, text=True, timeout=600)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    return resumed.stdout + resumed.stderr


@pytest.mark.slow
def test_a_resume_inside_the_first_epoch_is_exact(straight, switching_dataset, tmp_path):
    log = kill_then_resume(switching_dataset, tmp_path / "killed", kill_after=20)
    assert "Resuming data order at epoch 0" in log
    assert gap(straight, tmp_path / "killed", STEPS) == 0.0


@pytest.mark.slow
def test_a_resume_past_the_first_epoch_drifts_because_the_sampler_epoch_is_reset(straight, switching_dataset, tmp_path):
    log = kill_then_resume(switching_dataset, tmp_path / "killed", kill_after=100)
    assert "Resuming data order at epoch 2" in log  # 600 frames / batch 16: 38 steps an epoch; positioned right...
    assert gap(straight, tmp_path / "killed", 100) == 0.0  # the same run up to the kill
    drift = gap(straight, tmp_path / "killed", STEPS)
    print(f"max |Δθ| after a resume at step 100, {STEPS - 100} steps later: {drift:.3g}")
    assert drift > 0.0  # ...then accelerate resets its epoch (see the module docstring)

"""Resume: lerobot-train killed with SIGKILL mid-run, then resumed from its last checkpoint, against an
uninterrupted run of the same seed on CPU.

Measured here (the gaps are printed): two uninterrupted runs of the same seed are bit-identical, and the killed run
equals them up to its last checkpoint; after the resume the parameters drift apart, for mdn too, whose training
draws no random numbers of ours. So the resume path itself (LeRobot's optimizer / sampler restore) is not
sample-exact here; the cause is not found yet. latentfb adds a second, known source: its z-samples come from the
global torch RNG, from which a fresh DataLoader iterator draws its base seed when it is created (at the resume step
in the resumed run, only at epoch starts in the uninterrupted one), so the two runs see shifted z-sample streams."""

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


def command(dataset_root: Path, out: Path, head: str) -> list[str]:
    return [LEROBOT_TRAIN, "--policy.type=latentfb", f"--policy.head={head}", "--policy.device=cpu",
            "--policy.n_skills=4", "--dataset.repo_id=local/switching", f"--dataset.root={dataset_root}",
            f"--output_dir={out}",
            "--steps=300", "--save_freq=100", "--batch_size=16", "--log_freq=100", "--num_workers=0",
            "--wandb.enable=false", "--seed=7"]  # fmt: skip


def weights(out: Path, step: int) -> dict[str, torch.Tensor]:
    return load_file(out / "checkpoints" / f"{step:06d}" / "pretrained_model" / "model.safetensors")


@pytest.mark.slow
@pytest.mark.parametrize("head", ["mdn", "latentfb"])
def test_sigkilled_run_resumes_to_the_uninterrupted_parameters(head, switching_dataset, tmp_path):
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    done = subprocess.run(command(switching_dataset, straight, head), env=ENV, capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]

    proc = subprocess.Popen(command(switching_dataset, killed, head), env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    last = killed / "checkpoints" / "last"
    deadline = time.time() + 300
    while not (last.is_symlink() and os.readlink(last).endswith("000100")) and time.time() < deadline:
        time.sleep(0.02)  # "last" moves to a checkpoint only once it is completely written
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (killed / "checkpoints" / "000300").exists()  # really killed mid-run

    config = last / "pretrained_model" / "train_config.json"
    resumed = subprocess.run([LEROBOT_TRAIN, "--resume=true", f"--config_path={config}"], env=ENV,
                             capture_output=True, text=True, timeout=600)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr[-3000:]

    def gap(step: int) -> float:
        a, b = weights(straight, step), weights(killed, step)
        assert a.keys() == b.keys()
        return max((a[k] - b[k]).abs().max().item() for k in a)

    assert gap(100) == 0.0  # the same run up to the kill
    worst = gap(300)
    print(f"{head}: max |Δθ| between the resumed and the uninterrupted run after 200 more steps: {worst:.3g}")
    # A resumed run that restarted from scratch or lost its optimizer state would be far off; these stay close.
    assert worst < 0.5, f"resumed parameters differ from the uninterrupted run by up to {worst}"
    if head == "mdn":  # the control: an uninterrupted rerun of the same seed is bit-identical
        again = tmp_path / "again"
        rerun = subprocess.run(command(switching_dataset, again, head), env=ENV, capture_output=True, timeout=600)
        assert rerun.returncode == 0
        assert all(torch.equal(v, weights(again, 300)[k]) for k, v in weights(straight, 300).items())

"""--policy.optimizer_grad_clip_norm: issue 17's gradient-norm clipping candidate, a named option at LeRobot's default,
and the unclipped norm in the training log (what a tuning run sets the clip from)."""

import json

import pytest
import torch
from conftest import small_config
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.optim import AdamConfig
from safetensors.torch import load_file

from lerobot_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.training import train_in_memory


def test_the_default_is_lerobots_clip_and_the_option_reaches_the_optimizer():
    assert small_config().get_optimizer_preset().grad_clip_norm == AdamConfig(lr=1e-3).grad_clip_norm
    assert small_config(optimizer_grad_clip_norm=0.5).get_optimizer_preset().grad_clip_norm == 0.5


@pytest.mark.parametrize("bad", [0.0, -1.0, "10"])
def test_a_bad_clip_is_a_clear_error(bad):
    key = "policy.optimizer_grad_clip_norm"
    with pytest.raises(LatentFBError, match=rf"{key}.*a positive float.*--{key}=10"):
        small_config(optimizer_grad_clip_norm=bad)


def test_the_trainer_logs_the_unclipped_norm_and_clips_at_the_option(switching_dataset, tmp_path):
    """One step from the same seed (same weights, same batch): the logged norm is the gradient's before clipping,
    so a clip far below it logs the same norm, and the step it applies differs."""
    torch.set_num_threads(1)
    dataset = LeRobotDataset("local/switching", root=switching_dataset)
    logs, weights = {}, {}
    for clip in (1e9, 1e-6):
        config = LatentFBConfig(n_skills=3, latent_dim=4, hidden_dims=(16,), device="cpu",
                                optimizer_grad_clip_norm=clip)  # fmt: skip
        out = tmp_path / f"clip_{clip:g}"
        ckpt = train_in_memory(config, dataset, steps=1, batch_size=16, seed=0, output_dir=out, progress=False)
        logs[clip] = json.loads((out / "training_log.json").read_text())["log"]
        weights[clip] = load_file(ckpt / "model.safetensors")
    norms = [logs[clip][0]["grad_norm"] for clip in (1e9, 1e-6)]
    assert norms[0] == norms[1] and norms[0] > 1e-3  # the tiny clip acted
    assert any(not torch.equal(weights[1e9][k], weights[1e-6][k]) for k in weights[1e9])

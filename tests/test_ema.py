"""--policy.ema_decay: the weights' moving average, which execution reads (issue 17's reliability candidate)."""

import json

import pytest
import torch
from conftest import lerobot_train_here, random_batch, small_config, small_policy
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from safetensors import safe_open

from lerobot_latentfb import equations as eq
from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.training import held_out_metrics, train_in_memory


def test_the_moving_average_follows_the_float64_recursion_and_execution_reads_it():
    policy = small_policy(ema_decay=0.9)
    batch = random_batch(16)
    model_params = list(policy.model.parameters())
    optimized = {id(p) for group in policy.get_optim_params() for p in group["params"]}
    assert optimized == {id(p) for p in model_params}  # the optimizer: weights only
    assert not any(p.requires_grad for p in policy.ema.parameters())
    reference = [p.detach().double().clone() for p in model_params]
    optimizer = torch.optim.Adam(policy.get_optim_params(), lr=1e-2)
    for step in range(1, 31):
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        policy.update()
        d = eq.ema_decay(step, 0.9)
        reference = [d * r + (1 - d) * p.detach().double() for r, p in zip(reference, model_params, strict=True)]
    assert int(policy.ema_step) == 30
    for average, ref, trained in zip(policy.ema.parameters(), reference, model_params, strict=True):
        torch.testing.assert_close(average.double(), ref, rtol=1e-5, atol=1e-6)
        assert not torch.equal(average, trained)  # 30 steps apart from the weights: the test can tell them apart
    observation = random_batch(4, with_action=False)
    policy.eval()
    expected = policy.ema.act(observation, policy.ema.backbone.observation_vector(observation))[0]
    trained_action = policy.model.act(observation, policy.model.backbone.observation_vector(observation))[0]
    torch.testing.assert_close(policy.select_action(observation), expected)
    assert not torch.allclose(expected, trained_action)
    policy.train()
    val = random_batch(32)
    with torch.no_grad():
        mse = ((policy.ema.act(val, policy.ema.backbone.observation_vector(val))[0] - val["action"]) ** 2).mean()
    assert held_out_metrics(policy, val)["val_action_mse"] == pytest.approx(mse.item(), rel=1e-6)


def test_without_ema_decay_the_policy_and_its_checkpoint_are_as_before():
    policy = small_policy()
    assert policy.ema is None and policy.acting is policy.model
    assert all(k.startswith("model.") for k in policy.state_dict())  # the checkpoint format's keys, unchanged
    before = [p.clone() for p in policy.parameters()]
    policy.update()  # LeRobot's train loop calls it on every step: a no-op here
    assert all(torch.equal(a, b) for a, b in zip(before, policy.parameters(), strict=True))


def test_a_saved_moving_average_loads_and_acts_identically(tmp_path):
    policy = small_policy(ema_decay=0.5)
    optimizer = torch.optim.Adam(policy.get_optim_params(), lr=1e-2)
    for _ in range(5):
        loss, _ = policy.forward(random_batch(16))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        policy.update()
    policy.save_pretrained(tmp_path)
    loaded = LatentFBPolicy.from_pretrained(tmp_path)
    assert int(loaded.ema_step) == 5
    observation = random_batch(4, with_action=False)
    policy.eval()
    torch.testing.assert_close(loaded.select_action(observation), policy.select_action(observation))


@pytest.mark.parametrize("bad", [1.0, -0.1, "0.9"])
def test_an_ema_decay_outside_zero_one_is_a_clear_error(bad):
    with pytest.raises(LatentFBError, match=r"policy\.ema_decay.*\[0, 1\).*--policy\.ema_decay=0\.999"):
        small_config(ema_decay=bad)


def test_both_trainers_step_the_moving_average(switching_dataset, tmp_path):
    """lerobot-train (LeRobot's `policy.update()` hook, its main in this process) and `train_in_memory` both step the
    average once per optimizer step, and save it in the checkpoint."""
    lerobot_train_here(
        "--policy.type=latentfb", "--policy.device=cpu", "--policy.n_skills=3", "--policy.ema_decay=0.9",
        "--dataset.repo_id=local/switching", f"--dataset.root={switching_dataset}", f"--output_dir={tmp_path / 'lr'}",
        "--steps=4", "--batch_size=16", "--save_freq=4", "--log_freq=2", "--num_workers=0", "--wandb.enable=false",
    )  # fmt: skip
    config = LatentFBConfig(head="latentfb", n_skills=3, latent_dim=4, hidden_dims=(16,), device="cpu", ema_decay=0.9)
    dataset = LeRobotDataset("local/switching", root=switching_dataset)
    in_memory = train_in_memory(config, dataset, steps=6, batch_size=16, seed=0, output_dir=tmp_path / "im",
                                progress=False)  # fmt: skip
    for ckpt, steps in ((tmp_path / "lr" / "checkpoints" / "last" / "pretrained_model", 4), (in_memory, 6)):
        assert json.loads((ckpt / "config.json").read_text())["ema_decay"] == 0.9
        with safe_open(str(ckpt / "model.safetensors"), framework="pt") as f:
            assert int(f.get_tensor("ema_step")) == steps
            key = next(k for k in f.keys() if k.startswith("model."))  # noqa: SIM118
            assert not torch.equal(f.get_tensor(key), f.get_tensor("ema." + key.removeprefix("model.")))

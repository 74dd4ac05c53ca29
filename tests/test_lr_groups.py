"""--policy.switcher_lr_scale / feedback_lr_scale: issue 17's per-group learning rates (the switcher, the feedback
law's goals and gains, the rest at η), through LeRobot's optimizer preset as both trainers build it."""

import pytest
import torch
from conftest import random_batch, small_policy

from lerobot_latentfb.errors import LatentFBError

LR = 1e-3


def one_adam_step(policy) -> dict[str, torch.Tensor]:
    """|Δθ| per parameter after one step of the optimizer LeRobot builds from the policy's preset and groups."""
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    before = {n: p.detach().clone() for n, p in policy.model.named_parameters()}
    loss, _ = policy.forward(random_batch())
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return {n: (p.detach() - before[n]).abs() for n, p in policy.model.named_parameters()}


def test_at_one_lr_every_weight_is_in_one_group():
    policy = small_policy(optimizer_lr=LR)
    (group,) = policy.get_optim_params()
    assert group["lr"] == LR and {id(p) for p in group["params"]} == {id(p) for p in policy.model.parameters()}


@pytest.mark.parametrize("head", ["latentfb", "mdn_fb"])
def test_each_group_steps_at_its_share_of_the_learning_rate(head):
    policy = small_policy(head, optimizer_lr=LR, switcher_lr_scale=0.5, feedback_lr_scale=0.1)
    groups = policy.get_optim_params()
    assert [g["lr"] for g in groups] == pytest.approx([LR, 0.5 * LR, 0.1 * LR])
    ids = [id(p) for g in groups for p in g["params"]]
    assert len(ids) == len(set(ids)) and set(ids) == {id(p) for p in policy.model.parameters()}  # a partition
    moved = one_adam_step(policy)
    # Adam's first step moves each weight by ≈ its group's lr (m̂/√v̂ = ±1 where |g| ≫ ε), never by more
    for names, lr in ((("head.goals", "head.gains"), 0.1 * LR), (("head.switcher.weight",), 0.5 * LR),
                      (("head.encoder.weight",), LR)):  # fmt: skip
        for name in names:
            assert 0.5 * lr < moved[name].max().item() <= lr * 1.01, name  # 1%: float32 differences of O(1) weights


@pytest.mark.parametrize(("key", "bad"), [("switcher_lr_scale", 0.0), ("feedback_lr_scale", -1.0)])
def test_a_bad_scale_is_a_clear_error(key, bad):
    with pytest.raises(LatentFBError, match=rf"policy\.{key}.*a positive share.*--policy\.{key}="):
        small_policy(**{key: bad})


def test_a_feedback_scale_on_a_head_without_goals_is_a_clear_error():
    with pytest.raises(LatentFBError, match=r"policy\.feedback_lr_scale.*latentfb, mdn_fb.*--policy\.head=latentfb"):
        small_policy("mdn", feedback_lr_scale=0.1)

"""policy.switcher_hidden_dims: f_switcher as an MLP on z (a named departure; () keeps the paper's linear layer): its
layers, its p(δ|z), its learning-rate group, a save/load round trip, the command-line flag, and the errors."""

import draccus
import pytest
import torch
from conftest import adam_steps, random_batch, small_config, small_policy
from torch import nn

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy


def test_the_default_is_the_papers_one_linear_layer():
    switcher = small_policy().model.head.switcher
    assert isinstance(switcher, nn.Linear) and (switcher.in_features, switcher.out_features) == (4, 5)


@pytest.mark.parametrize("head", ["latentfb", "mdn_fb", "mdn"])
def test_an_mlp_switcher_gives_p_delta_given_z_from_its_layers(head):
    policy = small_policy(head, switcher_hidden_dims=(16, 8))
    switcher = policy.model.head.switcher
    linears = [m for m in switcher if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(4, 16), (16, 8), (8, 5)]
    z = torch.randn(7, 4)
    by_hand = linears[2](torch.relu(linears[1](torch.relu(linears[0](z)))))
    log_prior, _, _ = policy.model.head.components(z)
    torch.testing.assert_close(log_prior, torch.log_softmax(by_hand, -1))
    before = [p.clone() for p in switcher.parameters()]
    adam_steps(policy, random_batch(16), 3)
    assert all(not torch.equal(b, p) for b, p in zip(before, switcher.parameters(), strict=True))  # it trains


def test_every_layer_of_an_mlp_switcher_is_in_the_switcher_learning_rate_group():
    policy = small_policy(switcher_hidden_dims=(16,), switcher_lr_scale=0.5)
    groups = policy.get_optim_params()
    switcher_group = next(g for g in groups if g["lr"] == pytest.approx(0.5 * policy.config.optimizer_lr))
    assert {id(p) for p in switcher_group["params"]} == {id(p) for p in policy.model.head.switcher.parameters()}


def test_an_mlp_switcher_round_trips_through_save_and_load(tmp_path):
    policy = small_policy(switcher_hidden_dims=(16,))
    policy.save_pretrained(tmp_path)
    loaded = LatentFBPolicy.from_pretrained(tmp_path)
    assert loaded.config.switcher_hidden_dims == (16,)
    batch = random_batch(4, with_action=False)
    policy.eval()
    torch.testing.assert_close(loaded.select_action(batch), policy.select_action(batch))


def test_the_flag_parses_from_the_command_line():
    config = draccus.parse(LatentFBConfig, args=["--switcher_hidden_dims=[64,32]"])
    assert config.switcher_hidden_dims == (64, 32)


@pytest.mark.parametrize(("head", "value", "match"), [
    ("latentfb", (0,), r"policy.switcher_hidden_dims.*positive integer widths.*\(0,\)"),
    ("bc", (16,), r"policy.switcher_hidden_dims.*\(\) with head=bc.*pick a skill head"),
])  # fmt: skip
def test_a_bad_switcher_is_refused_by_name(head, value, match):
    with pytest.raises(LatentFBError, match=match):
        small_config(head, switcher_hidden_dims=value)

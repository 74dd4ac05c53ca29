"""policy.switcher_balance: the KL(δ) term's per-frame weights (`equations.skill_balance_weights`) against a float64
reference written from the formula, what β = 0 and a uniform usage give, the optimised loss against eq. 14's logged
ELBO, and the errors."""

import numpy as np
import pytest
import torch
from conftest import random_batch, small_config, small_policy

from lerobot_latentfb import equations as eq
from lerobot_latentfb.errors import LatentFBError


def reference_weights(posterior: np.ndarray, beta: float) -> np.ndarray:
    b, c = posterior.shape
    usage = [sum(posterior[i, k] for i in range(b)) / b for k in range(c)]
    raw = np.array([sum(posterior[i, k] * usage[k] ** -beta for k in range(c)) for i in range(b)])
    return raw / raw.mean()


@pytest.mark.parametrize("beta", [0.0, 0.5, 1.0, 2.0])
def test_the_weights_match_the_formula_in_float64(beta):
    rng = np.random.default_rng(0)
    logits = rng.normal(size=(32, 6)) * 3
    posterior = np.exp(logits) / np.exp(logits).sum(1, keepdims=True)
    got = eq.skill_balance_weights(torch.from_numpy(posterior), beta).numpy()
    np.testing.assert_allclose(got, reference_weights(posterior, beta), rtol=1e-12)
    assert got.mean() == pytest.approx(1.0)


def test_beta_zero_and_a_uniform_usage_weigh_every_frame_alike_and_a_rare_skill_is_lifted():
    posterior = torch.softmax(torch.randn(16, 4, dtype=torch.float64), -1)
    torch.testing.assert_close(eq.skill_balance_weights(posterior, 0.0), torch.ones(16, dtype=torch.float64))
    one_hot = torch.eye(4, dtype=torch.float64).repeat(4, 1)  # each skill on 4 of 16 frames
    torch.testing.assert_close(eq.skill_balance_weights(one_hot, 1.0), torch.ones(16, dtype=torch.float64))
    rare = torch.eye(4, dtype=torch.float64)[[0] * 15 + [1]]  # skill 1 on one frame of 16
    w = eq.skill_balance_weights(rare, 1.0)
    assert w[-1] / w[0] == pytest.approx(15.0)  # inverse usage: 15/16 against 1/16


def test_the_option_changes_the_optimised_kl_delta_only_and_the_log_keeps_eq_14():
    batch = random_batch(32)
    plain, balanced = small_policy(), small_policy(switcher_balance=1.0)  # the same seed: the same weights
    losses, infos = [], []
    for policy in (plain, balanced):
        policy.train()
        torch.manual_seed(3)  # the same z ~ q(z|o) draws
        loss, info = policy.forward(batch)
        losses.append(loss.item())
        infos.append(info)
    assert infos[0] == pytest.approx(infos[1])  # the logged terms and the ELBO are eq. 14's
    # by hand, at the same draws: loss = mean_b −(recon + action − kl_z − w_b · kl_delta_b), kl_delta weight 1
    head = plain.model.head
    with torch.no_grad():
        obs, h = plain.model.features(batch)
        mean, std = head.encode(h)
        torch.manual_seed(3)
        z = mean + std * torch.randn((head.n_samples, *mean.shape))
        log_prior, means, stds = head.components(z)
        comp_ll = eq.diag_gaussian_log_prob(batch["action"].unsqueeze(-2), means, stds)
        posterior = eq.skill_log_posterior(log_prior, comp_ll).exp().mean(0)
        kl_delta = eq.kl_categorical(eq.skill_log_posterior(log_prior, comp_ll), log_prior).mean(0)
    w = eq.skill_balance_weights(posterior, 1.0)
    assert not torch.allclose(w, torch.ones_like(w))  # the weights act on this batch
    expected = ((w - 1) * kl_delta).mean().item()
    assert losses[1] - losses[0] == pytest.approx(expected, rel=1e-3, abs=1e-5)  # float32 losses


@pytest.mark.parametrize(("head", "value", "match"), [
    ("latentfb", -0.5, r"policy.switcher_balance.*β ≥ 0.*-0.5"),
    ("mdn", 1.0, r"policy.switcher_balance.*0 unless head=latentfb"),
])  # fmt: skip
def test_a_bad_balance_is_refused_by_name(head, value, match):
    with pytest.raises(LatentFBError, match=match):
        small_config(head, switcher_balance=value)

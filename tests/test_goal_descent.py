"""policy.goal_descent_weight: the goal-descent penalty (`equations.goal_descent_penalty`) against a float64 reference
written from the formula, the loss it adds (λ_V times the penalty, on (previous, current) frame pairs, for both
feedback heads), a policy that trains on pairs and acts on single frames, and the errors."""

import numpy as np
import pytest
import torch
from conftest import ACTION_DIM, STATE_DIM, small_config, small_policy
from lerobot.configs import FeatureType, PolicyFeature

from lerobot_latentfb import equations as eq
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy


def reference_penalty(z_prev, z, goals, r, valid):
    b, c = r.shape
    out = np.zeros(b)
    for i in range(b):
        for k in range(c):
            now = sum((goals[k, d] - z[i, d]) ** 2 for d in range(goals.shape[1]))
            before = sum((goals[k, d] - z_prev[i, d]) ** 2 for d in range(goals.shape[1]))
            out[i] += valid[i] * r[i, k] * max(0.0, now - before)
    return out


def test_the_penalty_matches_the_formula_in_float64():
    rng = np.random.default_rng(0)
    z_prev, z, goals = rng.normal(size=(16, 4)), rng.normal(size=(16, 4)), rng.normal(size=(5, 4))
    r = rng.dirichlet(np.ones(5), size=16)
    valid = (rng.random(16) > 0.2).astype(float)
    got = eq.goal_descent_penalty(*map(torch.from_numpy, (z_prev, z, goals, r, valid))).numpy()
    np.testing.assert_allclose(got, reference_penalty(z_prev, z, goals, r, valid), rtol=1e-12)
    assert (got[valid == 0] == 0).all() and (got > 0).any()


def test_a_step_toward_every_goal_costs_nothing():
    goals = torch.zeros(3, 2, dtype=torch.float64)  # every goal at the origin
    z_prev = torch.tensor([[2.0, 0.0], [0.0, -3.0]], dtype=torch.float64)
    r, valid = torch.full((2, 3), 1 / 3, dtype=torch.float64), torch.ones(2, dtype=torch.float64)
    assert (eq.goal_descent_penalty(z_prev, 0.5 * z_prev, goals, r, valid) == 0).all()
    away = eq.goal_descent_penalty(z_prev, 2 * z_prev, goals, r, valid)  # V from 4 to 16 and from 9 to 36
    torch.testing.assert_close(away, torch.tensor([12.0, 27.0], dtype=torch.float64))


def pair_batch(batch_size: int = 32, first_padded: int = 4) -> dict:
    """(previous, current) frame pairs as LeRobot's delta timestamps give them; the first rows' previous frame lies
    before their episode's start (padded)."""
    torch.manual_seed(1)
    pad = torch.zeros(batch_size, 2, dtype=torch.bool)
    pad[:first_padded, 0] = True
    return {"observation.state": torch.randn(batch_size, 2, STATE_DIM), "observation.state_is_pad": pad,
            "action": torch.randn(batch_size, ACTION_DIM)}  # fmt: skip


@pytest.mark.parametrize("head", ["latentfb", "mdn_fb"])
def test_the_option_adds_lambda_times_the_penalty_to_the_loss(head):
    pairs = pair_batch()
    current = {"observation.state": pairs["observation.state"][:, -1], "action": pairs["action"]}
    plain, descent = small_policy(head), small_policy(head, goal_descent_weight=2.0)  # the same seed: same weights
    assert descent.config.window_steps == 2 and plain.config.window_steps == 1
    losses, infos = [], []
    for policy, batch in ((plain, current), (descent, pairs)):
        policy.train()
        torch.manual_seed(3)  # the same z ~ q(z|o) draws
        loss, info = policy.forward(batch)
        losses.append(loss.item())
        infos.append(info)
    model = plain.model
    with torch.no_grad():  # by hand: the posterior at the current frame, the encoder means of both frames
        h_prev, h = model.backbone(pairs["observation.state"][:, 0]), model.backbone(pairs["observation.state"][:, 1])
        mean = model.head.encoder(h)
        torch.manual_seed(3)
        head_ = model.head
        if head_.variational:
            std = head_.encode(h)[1]
            z = mean + std * torch.randn((head_.n_samples, *mean.shape))
        else:
            z = mean
        log_prior, means, stds = head_.components(z)
        comp_ll = eq.diag_gaussian_log_prob(pairs["action"].unsqueeze(-2), means, stds)
        r = eq.skill_log_posterior(log_prior, comp_ll).exp()
        r = r.mean(0) if r.ndim == 3 else r
        valid = torch.ones(32)
        valid[:4] = 0
        penalty = eq.goal_descent_penalty(head_.encoder(h_prev), mean, head_.goals, r, valid)
    assert penalty[:4].eq(0).all() and penalty.sum() > 0  # padded pairs cost nothing; the others do here
    assert losses[1] - losses[0] == pytest.approx(2.0 * penalty.mean().item(), rel=1e-3, abs=1e-5)
    assert infos[1]["goal_descent"] == pytest.approx(penalty.mean().item(), rel=1e-4)
    assert "goal_descent" not in infos[0]


def test_a_goal_descent_policy_acts_on_single_frames_and_reads_pairs_in_evaluations():
    policy = small_policy(goal_descent_weight=1.0)
    policy.eval()
    action = policy.select_action({"observation.state": torch.randn(3, STATE_DIM)})
    assert action.shape == (3, ACTION_DIM)
    pairs = pair_batch(8)
    executed = policy.model.act(pairs, policy.model.backbone.observation_vector(pairs))[0]  # a held-out window
    single = policy.model.act({"observation.state": pairs["observation.state"][:, -1]},
                              pairs["observation.state"][:, -1])[0]  # fmt: skip
    torch.testing.assert_close(executed, single)
    inference = policy.infer_skills(pairs)
    assert inference.z.shape == (8, policy.config.latent_dim)


@pytest.mark.parametrize(("overrides", "match"), [
    ({"goal_descent_weight": -1.0}, r"policy.goal_descent_weight.*λ_V ≥ 0.*-1.0"),
    ({"goal_descent_weight": float("nan")}, r"policy.goal_descent_weight.*finite"),
    ({"head": "mdn", "goal_descent_weight": 1.0}, r"policy.goal_descent_weight.*head='mdn'"),
    ({"goal_descent_weight": 1.0, "controller": "pi"}, r"policy.goal_descent_weight.*controller='pi'"),
    ({"goal_descent_weight": 1.0, "n_obs_steps": 2}, r"policy.goal_descent_weight.*n_obs_steps=2"),
])  # fmt: skip
def test_a_bad_goal_descent_setting_is_refused_by_name(overrides, match):
    head = overrides.pop("head", "latentfb")
    with pytest.raises(LatentFBError, match=match):
        small_config(head, **overrides)


def test_cameras_are_refused_when_the_policy_is_built():
    camera = {"observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 32, 32))}
    config = small_config(goal_descent_weight=1.0)
    config.input_features = {**config.input_features, **camera}
    with pytest.raises(LatentFBError, match=r"policy.goal_descent_weight.*cameras"):
        LatentFBPolicy(config)

"""The policy's behaviour: losses, gradients, execution (Algorithm 1), skills, checkpoints."""

import json

import draccus
import pytest
import torch
from conftest import HEADS, random_batch, small_config, small_policy

from lerobot_latentfb import equations as eq
from lerobot_latentfb.configuration_latentfb import HEAD_DEFAULTS, LatentFBConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy


@pytest.mark.parametrize("head", HEADS)
def test_forward_returns_scalar_loss_and_per_sample_losses(head):
    policy = small_policy(head)
    batch = random_batch(8)
    torch.manual_seed(1)  # same z samples in both calls
    loss, info = policy.forward(batch)
    assert loss.ndim == 0 and torch.isfinite(loss)
    assert all(isinstance(v, float) for v in info.values())
    torch.manual_seed(1)
    per_sample, _ = policy.forward(batch, reduction="none")
    assert per_sample.shape == (8,)
    torch.testing.assert_close(per_sample.mean(), loss)


def test_latentfb_reports_each_elbo_term_and_loss_is_minus_elbo():
    loss, info = small_policy("latentfb").forward(random_batch(16))
    assert {"recon", "action", "kl_z", "kl_delta", "elbo"} <= set(info)
    assert info["kl_z"] >= 0 and info["kl_delta"] >= 0
    assert info["recon"] + info["action"] - info["kl_z"] - info["kl_delta"] == pytest.approx(info["elbo"], rel=1e-5)
    assert loss.item() == pytest.approx(-info["elbo"], rel=1e-6)


def test_term_weights_scale_the_loss():
    torch.manual_seed(0)
    batch = random_batch(16)
    base = small_policy("latentfb")
    no_recon = small_policy("latentfb", recon_weight=0.0)  # same seed → same parameters
    torch.manual_seed(3)
    _, info = base.forward(batch)
    torch.manual_seed(3)
    loss, weighted_info = no_recon.forward(batch)
    expected = -(info["action"] - info["kl_z"] - info["kl_delta"])
    assert loss.item() == pytest.approx(expected, rel=1e-5)
    assert weighted_info["elbo"] == pytest.approx(info["elbo"], rel=1e-5)  # the log keeps the true ELBO


def test_gradients_reach_every_parameter_group():
    policy = small_policy("latentfb")
    loss, _ = policy.forward(random_batch(16))
    loss.backward()
    head = policy.model.head
    groups = {
        "encoder": head.encoder.weight,
        "encoder_std": head.encoder_raw_std.weight,
        "trunk": policy.model.backbone.trunk[0].weight,
        "decoder": head.decoder[0].weight,
        "decoder_std": head.decoder_raw_std,
        "prior_mean": head.prior_mean,
        "prior_std": head.prior_raw_std,
        "switcher": head.switcher.weight,
        "goals": head.goals,
        "gains": head.gains,
        "sigma_u": head.action_std.weight,
    }
    for name, param in groups.items():
        assert param.grad is not None and param.grad.abs().sum() > 0, name
    assert all(p.grad is not None for p in policy.parameters())


def test_mdn_heads_have_no_variational_parts():
    for head in ("mdn", "mdn_fb"):
        names = {n for n, _ in small_policy(head).named_parameters()}
        assert not any("decoder" in n or "prior" in n for n in names), head
    assert any("gains" in n for n, _ in small_policy("mdn_fb").named_parameters())
    assert not any("gains" in n for n, _ in small_policy("mdn").named_parameters())


def test_mdn_loss_is_mixture_same_family_nll():
    policy = small_policy("mdn", mdn_tanh_means=True)
    batch = random_batch(8)
    loss, _ = policy.forward(batch)
    _, h = policy.model.features(batch)
    z, _ = policy.model.head.encode(h)
    gmm = policy.model.head.action_distribution(z)
    torch.testing.assert_close(loss, -gmm.log_prob(batch["action"]).mean())
    assert gmm.component_distribution.mean.abs().max() <= 1  # tanh-bounded means


def test_select_action_is_algorithm_1():
    """z = encoder mean, c = argmax switcher, u = K_c (g_c − z); last skill / latent are kept."""
    policy = small_policy("latentfb")
    batch = random_batch(6, with_action=False)
    action = policy.select_action(batch)
    assert action.shape == (6, 3)
    head = policy.model.head
    _, h = policy.model.features(batch)
    z, _ = head.encode(h)
    skill = head.switcher(z).argmax(-1)
    expected = torch.stack([head.gains[c] @ (head.goals[c] - z[i]) for i, c in enumerate(skill.tolist())])
    torch.testing.assert_close(action, expected)
    torch.testing.assert_close(policy.last_latent, z)
    assert torch.equal(policy.last_skill, skill)
    policy.reset()
    assert policy.last_skill is None and policy.last_latent is None


def test_sampling_options_change_actions_only_when_asked():
    batch = random_batch(4, with_action=False)
    deterministic = small_policy("latentfb")
    assert torch.equal(deterministic.select_action(batch), deterministic.select_action(batch))
    sampled = small_policy("latentfb", sample_latent=True, skill_selection="sample", sample_action=True)
    assert not torch.equal(sampled.select_action(batch), sampled.select_action(batch))


@pytest.mark.parametrize("head", ["latentfb", "mdn"])
def test_skill_persistence_keeps_the_previous_skill_within_the_margin(head):
    """Hysteresis: c_t = c_{t−1} unless log p(c*|z) − log p(c_{t−1}|z) > margin; skill switches are counted."""
    torch.manual_seed(1)
    batches = [random_batch(64, with_action=False) for _ in range(4)]
    plain, sticky = small_policy(head), small_policy(head, skill_persistence=1.0)
    weight = 30 * torch.randn_like(plain.model.head.switcher.weight)
    for policy in (plain, sticky):  # a decisive switcher that depends on z (random init is near-uniform)
        with torch.no_grad():
            policy.model.head.switcher.weight.copy_(weight)
            policy.model.head.switcher.bias.zero_()
    first = plain.select_action(batches[0])
    torch.testing.assert_close(sticky.select_action(batches[0]), first)  # no previous skill: plain argmax
    assert torch.equal(sticky.skill_switches, torch.zeros(64, dtype=torch.long))
    for batch in batches[1:]:
        previous = sticky.last_skill
        plain.select_action(batch)
        sticky.select_action(batch)
        _, h = sticky.model.features(batch)
        logits = sticky.model.head.switcher(sticky.model.head.encoder(h))
        best = logits.argmax(-1)
        margin = logits.gather(-1, best[:, None]) - logits.gather(-1, previous[:, None])
        expected = torch.where(margin.squeeze(-1) > 1.0, best, previous)
        assert torch.equal(sticky.last_skill, expected) and torch.equal(plain.last_skill, best)
    assert (sticky.skill_switches <= plain.skill_switches.max()).all() and plain.skill_switches.sum() > 0
    assert sticky.skill_switches.sum() < plain.skill_switches.sum()
    with pytest.raises(LatentFBError, match="skill_persistence"):
        small_config(head, skill_persistence=-1.0)


def test_predict_action_chunk_is_one_step():
    assert small_policy("mdn").predict_action_chunk(random_batch(2, with_action=False)).shape == (2, 1, 3)


@pytest.mark.parametrize("head", ["latentfb", "mdn_fb", "mdn"])
def test_infer_skills_posterior_is_bayes_rule(head):
    policy = small_policy(head)
    batch = random_batch(8)
    out = policy.infer_skills(batch)
    assert out.z.shape == (8, 4) and out.skill_prior.shape == (8, 5) and out.skill_posterior.shape == (8, 5)
    torch.testing.assert_close(out.skill_prior.sum(-1), torch.ones(8))
    log_prior, means, stds = policy.model.head.components(out.z)
    lik = eq.diag_gaussian_log_prob(batch["action"].unsqueeze(-2), means, stds).exp()
    by_hand = lik * log_prior.exp() / (lik * log_prior.exp()).sum(-1, keepdim=True)
    torch.testing.assert_close(out.skill_posterior, by_hand)
    assert torch.equal(out.skill, out.skill_posterior.argmax(-1))
    prior_only = policy.infer_skills(batch, use_actions=False)
    assert prior_only.skill_posterior is None and torch.equal(prior_only.skill, prior_only.skill_prior.argmax(-1))
    # LeRobot's preprocessor passes `action: None` through for an observation-only batch: read as no action
    unlabelled = policy.infer_skills({**batch, "action": None})
    assert unlabelled.skill_posterior is None and torch.equal(unlabelled.skill_prior, prior_only.skill_prior)


def test_goals_and_gains_of_mdn_reproduce_its_means():
    """The mdn head's linear mean layer, read with eq. 2, gives the same component means."""
    policy = small_policy("mdn")
    head = policy.model.head
    goals, gains = policy.goals_and_gains()  # the public way in
    z = torch.randn(7, 4)
    _, means, _ = head.components(z)
    torch.testing.assert_close(eq.feedback_law(z, goals, gains), means, atol=1e-4, rtol=1e-4)


def test_bc_has_no_goals_or_gains():
    with pytest.raises(LatentFBError, match="policy.head.*bc has no goals"):
        small_policy("bc").goals_and_gains()


@pytest.mark.parametrize("head", HEADS)
def test_save_and_load_round_trip_gives_identical_actions(head, tmp_path):
    policy = small_policy(head)
    policy.save_pretrained(tmp_path)
    loaded = LatentFBPolicy.from_pretrained(tmp_path)
    batch = random_batch(5, with_action=False)
    assert torch.equal(policy.select_action(batch), loaded.select_action(batch))
    assert loaded.config.head == head and loaded.config.push_to_hub is False


def test_default_config_is_the_papers_fetchpush_architecture_with_each_heads_tuned_settings():
    default = LatentFBConfig()
    # n_latent_samples departs from the authors' 10 (a named, documented default; see the config comment).
    assert (default.n_skills, default.latent_dim, default.n_latent_samples) == (20, 16, 1)
    assert default.skill_selection == "argmax" and default.push_to_hub is False and default.head == "latentfb"
    # Fields left None take the head's shipped defaults (the FetchPush study's tuning seeds, the tuning rule).
    for head in HEADS:
        cfg = LatentFBConfig(head=head)
        for key, value in HEAD_DEFAULTS[head].items():
            assert getattr(cfg, key) == value, (head, key)
        assert cfg.get_optimizer_preset().lr == HEAD_DEFAULTS[head]["optimizer_lr"]
    lfb = LatentFBConfig()
    assert (lfb.recon_weight, lfb.kl_z_weight, lfb.sample_latent, lfb.optimizer_lr) == (0.1, 0.1, True, 1e-3)
    assert LatentFBConfig(head="bc").hidden_dims == (256, 256)  # the tuning rule reset 512×512 (a tie)
    assert LatentFBConfig(head="mdn_fb").skill_persistence == 0.0  # the rule: Algorithm 1's argmax, not persistence
    mdn = LatentFBConfig(head="mdn")  # the rule reset lr 3e-4 and the sampled action (ties): Algorithm 1's mean
    assert (mdn.optimizer_lr, mdn.sample_action) == (1e-3, False)
    # An explicit value wins, also from the command line (draccus parses the optional fields).
    paper = draccus.parse(LatentFBConfig, args=["--head=latentfb", "--recon_weight=1.0", "--sample_latent=false",
                                                "--optimizer_lr=1e-4", "--hidden_dims=[64,64]"])  # fmt: skip
    assert (paper.recon_weight, paper.kl_z_weight, paper.sample_latent) == (1.0, 0.1, False)
    assert (paper.optimizer_lr, paper.hidden_dims) == (1e-4, (64, 64))


def test_head_defaults_are_saved_resolved_in_config_json(tmp_path):
    policy = small_policy("mdn", sample_action=None, optimizer_lr=None)  # take mdn's defaults
    policy.save_pretrained(tmp_path)
    saved = json.loads((tmp_path / "config.json").read_text())
    assert saved["sample_action"] is False and saved["optimizer_lr"] == 1e-3  # no None: reloads identically
    assert LatentFBPolicy.from_pretrained(tmp_path).config.sample_action is False


def test_history_encoder_trains_on_sequences_and_queues_observations_at_inference():
    """n_obs_steps > 1: an LSTM over the last frames; select_action keeps an observation queue."""
    policy = small_policy("latentfb", n_obs_steps=3)
    assert policy.config.observation_delta_indices == [-2, -1, 0]
    batch = {"observation.state": torch.randn(8, 3, 28), "action": torch.randn(8, 3)}
    loss, _ = policy.forward(batch)
    loss.backward()
    assert all(p.grad is not None for p in policy.model.backbone.history.parameters())
    frames = [torch.randn(2, 28) for _ in range(4)]
    actions = [policy.select_action({"observation.state": f}) for f in frames]
    # the queue holds the last 3 frames: the 4th action equals the model on frames 1..3
    h = policy.model.backbone(torch.stack(frames[1:], dim=1))
    expected, _, _, _ = policy.model.head.act(h, False, "argmax", False)
    torch.testing.assert_close(actions[-1], expected)
    # a fresh rollout fills the queue with copies of its first frame
    policy.reset()
    first = policy.select_action({"observation.state": frames[0]})
    expected, _, _, _ = policy.model.head.act(
        policy.model.backbone(frames[0].unsqueeze(1).expand(-1, 3, -1)), False, "argmax", False
    )
    torch.testing.assert_close(first, expected)
    with pytest.raises(LatentFBError, match=r"observation.state: expected a tensor of shape \(B, 3, 28\)"):
        policy.forward({"observation.state": torch.randn(8, 28), "action": torch.randn(8, 3)})

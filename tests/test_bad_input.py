"""Bad input raises a LatentFBError that names the key, what was expected, what was found, the fix."""

from contextlib import contextmanager

import pytest
import torch
from conftest import random_batch, small_config, small_policy
from lerobot.configs import FeatureType, PolicyFeature

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.processor_latentfb import make_latentfb_pre_post_processors


@contextmanager
def raises(pattern: str):
    """The error matches `pattern` and has all four parts: key, expected, found, fix."""
    with pytest.raises(LatentFBError, match=pattern) as info:
        yield
    err = info.value
    assert err.key and err.expected and err.found and err.fix
    assert str(err).startswith(f"{err.key}: expected ") and " found " in str(err) and "Fix: " in str(err)


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        ({"n_skills": 0}, "policy.n_skills"),
        ({"latent_dim": 0}, "policy.latent_dim"),
        ({"std_floor": 0.0}, "policy.std_floor"),
        ({"std_floor": -1e-3}, "policy.std_floor"),
        ({"action_std_floor": 0.0}, "policy.action_std_floor"),
        ({"head": "transformer"}, "policy.head"),
        ({"skill_selection": "softmax"}, "policy.skill_selection"),
        ({"n_latent_samples": 0}, "policy.n_latent_samples"),
        ({"kl_z_weight": -1.0}, "policy.kl_z_weight"),
        ({"hidden_dims": ()}, "policy.hidden_dims"),
        ({"n_obs_steps": 0}, "policy.n_obs_steps"),
    ],
)
def test_bad_config_values(overrides, key):
    with raises(key):
        LatentFBConfig(**overrides)


def test_no_action_feature():
    cfg = small_config(output_features={})
    with raises("output_features"):
        LatentFBPolicy(cfg)


def test_no_state_or_camera_input():
    cfg = small_config(input_features={"observation.reward": PolicyFeature(FeatureType.REWARD, (1,))})
    with raises("input_features"):
        LatentFBPolicy(cfg)


def test_wrong_feature_dimension_in_batch():
    policy = small_policy()
    with raises("observation.state.*shape \\(B, 28\\)"):
        policy.forward(random_batch(4, state_dim=27))
    with raises("observation.state"):
        policy.select_action({"observation.state": torch.randn(28)})  # unbatched
    bad_action = random_batch(4)
    bad_action["action"] = torch.randn(4, 2)
    with raises("action"):
        policy.forward(bad_action)


def test_missing_key_in_batch():
    with raises("observation.state"):
        small_policy().select_action({"observation.environment_state": torch.randn(2, 28)})


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_observation_at_select_action(bad):
    batch = random_batch(3, with_action=False)
    batch["observation.state"][1, 5] = bad
    with raises("observation.state.*finite values.*1 NaN/inf"):
        small_policy().select_action(batch)


@pytest.mark.parametrize("key", ["observation.state", "action"])
def test_non_finite_training_batch_names_the_key(key):
    batch = random_batch(4)
    batch[key][2, 0] = float("nan")
    with raises(f"{key}.*finite values in the training batch.*1 NaN/inf"):
        small_policy().forward(batch)


@pytest.mark.parametrize("head", ["latentfb", "mdn_fb", "mdn", "bc"])
def test_non_finite_loss_stops_training_before_the_optimizer_step(head):
    """Finite inputs, weights driven to inf: the loss names the terms, the step and the batch's frames, and the
    error comes before backward(), so the optimizer never steps on it and no weight becomes NaN."""
    policy = small_policy(head)
    policy.train()
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    batch = {**random_batch(4), "index": torch.tensor([10, 11, 12, 13])}
    policy.forward(batch)[0].backward()  # step 1 is fine
    optimizer.step()
    optimizer.zero_grad()
    with torch.no_grad():
        policy.model.backbone.trunk[0].weight.fill_(float("inf"))
    before = {n: p.clone() for n, p in policy.named_parameters()}
    with raises("loss.*non-finite term\\(s\\) \\[.+\\] at training step 2.*frame indices \\[10, 11, 12, 13\\]"):
        loss, _ = policy.forward(batch)
        loss.backward()
        optimizer.step()
    for name, p in policy.named_parameters():
        torch.testing.assert_close(p, before[name], equal_nan=True)  # no step was taken


def test_missing_normalisation_stats():
    cfg = small_config()
    stats = {"action": {"mean": torch.zeros(3), "std": torch.ones(3)}}
    with raises("dataset_stats\\['observation.state'\\]"):
        make_latentfb_pre_post_processors(cfg, dataset_stats=stats)
    stats["observation.state"] = {"mean": torch.zeros(28)}  # std missing
    with raises("dataset_stats\\['observation.state'\\].*\\['mean'\\]"):
        make_latentfb_pre_post_processors(cfg, dataset_stats=stats)
    with raises("dataset_stats"):
        make_latentfb_pre_post_processors(cfg, dataset_stats=None)


def test_complete_stats_build_processors():
    stats = {
        "observation.state": {"mean": torch.zeros(28), "std": torch.ones(28)},
        "action": {"mean": torch.zeros(3), "std": torch.ones(3)},
    }
    pre, post = make_latentfb_pre_post_processors(small_config(), dataset_stats=stats)
    assert pre is not None and post is not None


@pytest.mark.parametrize("override", [{"n_skills": 7}, {"latent_dim": 6}, {"head": "mdn"}])
def test_checkpoint_of_another_shape(tmp_path, override):
    small_policy("latentfb").save_pretrained(tmp_path)
    with raises("model.safetensors.*parameters matching"):
        LatentFBPolicy.from_pretrained(tmp_path, config=small_config(**{"head": "latentfb", **override}))


def test_skill_inference_on_bc_is_an_error():
    with raises("policy.head"):
        small_policy("bc").infer_skills(random_batch(2))

"""Our LeRobot contract: what LeRobot v0.6.1's generic policy tests (tests/policies/test_policies.py) check of its own
policies, checked of ours for every head. Found by type, builds from its defaults, saves and loads every weight,
leaves the batch alone, gives per-sample losses, hands the optimizer every parameter, acts on a real LeRobotDataset
batch through its preprocessor, and compiles with torch.compile."""

import inspect
from copy import deepcopy
from typing import Any

import pytest
import torch
from conftest import HEADS
from lerobot.configs import FeatureType
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import get_policy_class, make_policy, make_policy_config, make_pre_post_processors
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION
from lerobot.utils.feature_utils import dataset_to_policy_features

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy
from lerobot_latentfb.processor_latentfb import make_latentfb_pre_post_processors

BATCH = 4


@pytest.fixture(scope="module")
def dataset(switching_dataset) -> LeRobotDataset:
    return LeRobotDataset("local/switching", root=switching_dataset)


@pytest.fixture(scope="module")
def frames(dataset) -> dict[str, Any]:
    """One DataLoader batch of the dataset, as lerobot-train draws it (before the policy preprocessor)."""
    loader = torch.utils.data.DataLoader(dataset, batch_size=BATCH, shuffle=True,
                                         generator=torch.Generator().manual_seed(0))  # fmt: skip
    return next(iter(loader))


def build(head: str, dataset: LeRobotDataset, frames: dict[str, Any], **overrides) -> tuple[LatentFBPolicy, dict]:
    """A policy of `head` at its defaults, made as lerobot-train makes it (make_policy on the dataset's metadata),
    and the frames through its preprocessor (normalised with the dataset's stats)."""
    torch.manual_seed(0)
    config = make_policy_config("latentfb", head=head, device="cpu", **overrides)
    policy = make_policy(config, ds_meta=dataset.meta)
    preprocessor, _ = make_latentfb_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    return policy, preprocessor(deepcopy(frames))


def assert_unchanged(batch: dict[str, Any], before: dict[str, Any]) -> None:
    assert set(batch) == set(before)
    for key, value in batch.items():
        assert torch.equal(value, before[key]) if isinstance(value, torch.Tensor) else value == before[key], key


@pytest.mark.parametrize("head", HEADS)
def test_lerobot_finds_our_classes_by_type(head, dataset):
    policy_cls = get_policy_class("latentfb")
    config = make_policy_config("latentfb", head=head, device="cpu")
    assert policy_cls is LatentFBPolicy and policy_cls.name == "latentfb" and type(config) is LatentFBConfig
    assert isinstance(config, inspect.signature(policy_cls.__init__).parameters["config"].annotation)
    make_policy(config, ds_meta=dataset.meta)  # gives the config the dataset's features
    pre, post = make_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    ours = make_latentfb_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    assert [[type(s) for s in p.steps] for p in (pre, post)] == [[type(s) for s in p.steps] for p in ours]
    with pytest.raises(LatentFBError, match="dataset_stats"):  # our stats check: LeRobot's default chain has none
        make_pre_post_processors(config, dataset_stats={})


@pytest.mark.parametrize("head", HEADS)
def test_defaults_build_a_policy(head, dataset):
    config = make_policy_config("latentfb", head=head, device="cpu")
    features = dataset_to_policy_features(dataset.meta.features)
    config.output_features = {k: f for k, f in features.items() if f.type is FeatureType.ACTION}
    config.input_features = {k: f for k, f in features.items() if k not in config.output_features}
    assert isinstance(get_policy_class("latentfb")(config), PreTrainedPolicy)


@pytest.mark.parametrize("head", HEADS)
def test_save_and_load_give_identical_weights(head, dataset, frames, tmp_path):
    policy, _ = build(head, dataset, frames)
    policy.save_pretrained(tmp_path)
    saved, loaded = policy.state_dict(), LatentFBPolicy.from_pretrained(tmp_path).state_dict()
    assert set(saved) == set(loaded)
    assert all(torch.equal(saved[k], loaded[k]) for k in saved)


@pytest.mark.parametrize("head", HEADS)
def test_forward_leaves_the_batch_unchanged_and_gives_one_loss_per_sample(head, dataset, frames):
    policy, batch = build(head, dataset, frames)
    before = deepcopy(batch)
    loss, _ = policy.forward(batch)
    assert loss.ndim == 0 and torch.isfinite(loss)
    assert_unchanged(batch, before)
    per_sample, _ = policy.forward(batch, reduction="none")
    assert per_sample.shape == (BATCH,)


@pytest.mark.parametrize("head", HEADS)
def test_the_optimizer_gets_every_trainable_parameter(head, dataset, frames):
    policy, _ = build(head, dataset, frames)
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())  # what lerobot-train does
    optimized = {id(p) for group in optimizer.param_groups for p in group["params"]}
    missing = [name for name, p in policy.named_parameters() if p.requires_grad and id(p) not in optimized]
    assert not missing


@pytest.mark.parametrize("head", HEADS)
def test_select_action_and_predict_action_chunk_on_a_real_dataset_batch(head, dataset, frames):
    policy, batch = build(head, dataset, frames)
    policy.eval()
    action_dim = dataset.meta.features[ACTION]["shape"][0]
    before = deepcopy(batch)
    with torch.inference_mode():  # as LeRobot's rollout calls it
        action = policy.select_action(batch)
    assert action.shape == (BATCH, action_dim) and torch.isfinite(action).all()
    assert_unchanged(batch, before)
    chunk = policy.predict_action_chunk(batch, noise=None)  # PreTrainedPolicy's keyword arguments are accepted
    assert chunk.shape == (BATCH, policy.config.n_action_steps, action_dim)


@pytest.mark.parametrize("head", HEADS)
def test_no_graph_break_from_the_finiteness_check(head, dataset, frames):
    policy, batch = build(head, dataset, frames)
    policy.eval()
    explanation = torch._dynamo.explain(policy.predict_action_chunk)(batch)
    for reason in explanation.break_reasons:
        assert ".item()" not in str(reason.reason), reason.reason
        assert all(frame.name != "_check_finite" for frame in reason.user_stack), reason.user_stack


@pytest.mark.parametrize("head", HEADS)
def test_compiled_predict_action_chunk_matches_eager(head, dataset, frames):
    policy, batch = build(head, dataset, frames, sample_latent=False, sample_action=False)  # deterministic
    policy.eval()
    eager = policy.predict_action_chunk(batch)
    eager_skill = policy.last_skill
    policy.reset()
    # Every policy is a new `self` for the same code: a fresh cache keeps this compile under dynamo's recompile limit
    # (past it, dynamo would silently run eager code and this comparison would prove nothing).
    torch._dynamo.reset()
    compiled = torch.compile(policy.predict_action_chunk)(batch)
    torch.testing.assert_close(compiled, eager)
    if policy.config.has_skills:
        assert torch.equal(policy.last_skill, eager_skill)  # the compiled call records the skill too


@pytest.mark.parametrize("steps", [0, 8])
def test_n_action_steps_other_than_one_is_a_clear_error(steps):
    with pytest.raises(LatentFBError, match=rf"policy.n_action_steps: expected 1 .*found {steps}.*n_action_steps=1"):
        make_policy_config("latentfb", n_action_steps=steps)

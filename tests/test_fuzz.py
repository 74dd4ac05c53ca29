"""Property-based fuzzing of the policy's entry points: random shapes, dtypes, missing keys, NaN/inf and non-tensor
values. Every call gives a finite result of the right shape or a LatentFBError, never another exception."""

import math

import pytest
import torch
from conftest import ACTION_DIM, STATE_DIM, small_policy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lerobot_latentfb.errors import LatentFBError

KEYS = ["observation.state", "action", "observation.environment_state", "junk"]
DTYPES = [torch.float32, torch.float32, torch.float32, torch.float64, torch.float16, torch.int64, torch.bool]
SPECIAL = [0.0, 1.0, -1e6, 1e6, math.nan, math.inf, -math.inf]


@st.composite
def values(draw):
    kind = draw(st.sampled_from(["tensor", "tensor", "tensor", "tensor", "list", "none", "float"]))
    if kind == "list":
        return [0.0] * draw(st.integers(0, 30))
    if kind == "none":
        return None
    if kind == "float":
        return draw(st.floats(allow_nan=True))
    ndim = draw(st.integers(0, 3))
    # Mostly the right sizes, so the deeper checks (dtype, finiteness) are reached too.
    dims = [draw(st.sampled_from([0, 1, 2, 4, ACTION_DIM, STATE_DIM, 5])) for _ in range(ndim)]
    x = torch.randn(dims) if dims else torch.randn(())
    if draw(st.booleans()) and x.numel():
        x.view(-1)[draw(st.integers(0, x.numel() - 1))] = draw(st.sampled_from(SPECIAL))
    return x.to(draw(st.sampled_from(DTYPES)))


@st.composite
def batches(draw):
    if draw(st.integers(0, 19)) == 0:
        return draw(st.sampled_from([None, [], "observation.state", torch.zeros(2, STATE_DIM)]))
    keys = draw(st.lists(st.sampled_from(KEYS), unique=True))
    batch = {k: draw(values()) for k in keys}
    if draw(st.booleans()):  # a well-formed core, with one field perturbed
        batch = {"observation.state": torch.randn(3, STATE_DIM), "action": torch.randn(3, ACTION_DIM),
                 **({keys[0]: batch[keys[0]]} if keys else {})}  # fmt: skip
    return batch


POLICIES = {head: small_policy(head) for head in ("latentfb", "mdn_fb", "mdn", "bc")}
FUZZ = settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def check(call, batch, shape_of):
    try:
        out = call(batch)
    except LatentFBError:
        return
    tensors = out if isinstance(out, tuple) else (out,)
    for t in tensors:
        assert torch.isfinite(t).all(), (batch, out)
    assert tuple(tensors[0].shape) == shape_of(batch), (batch, out)


@pytest.mark.parametrize("head", POLICIES)
@FUZZ
@given(batch=batches())
def test_select_action_gives_a_finite_action_or_a_latentfb_error(head, batch):
    policy = POLICIES[head]
    policy.reset()
    check(policy.select_action, batch, lambda b: (b["observation.state"].shape[0], ACTION_DIM))


@pytest.mark.parametrize("head", POLICIES)
@FUZZ
@given(batch=batches())
def test_forward_gives_a_finite_loss_or_a_latentfb_error(head, batch):
    check(lambda b: POLICIES[head].forward(b)[0], batch, lambda b: ())


@pytest.mark.parametrize("head", ["latentfb", "mdn_fb", "mdn"])
@FUZZ
@given(batch=batches())
def test_infer_skills_gives_finite_skills_or_a_latentfb_error(head, batch):
    def infer(b):
        s = POLICIES[head].infer_skills(b)
        return tuple(t for t in (s.z, s.skill_prior, s.skill_posterior) if t is not None)

    check(infer, batch, lambda b: (b["observation.state"].shape[0], POLICIES[head].config.latent_dim))

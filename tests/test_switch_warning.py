"""policy.switch_miss_warning: the switch miss share read during training (switcher p(δ|μ(o)) vs posterior
q(δ|μ(o),u) argmax), its running mean in the log (through LeRobot's own lerobot-train), the one warning at a checkpoint
saved once the share has settled, and the errors."""

import logging
import sys

import pytest
import torch
from conftest import lerobot_train_switching, random_batch, small_config, small_policy

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import SWITCH_CHECK_EVERY, SWITCH_MISS_DECAY, SWITCH_WARN_AFTER

WARNING = "policy.switch_miss_warning: at step"


def reference_share(policy, batch: dict) -> float:
    """The share by hand: z = μ(o), log p(δ|z) from the switcher, q(δ|z,u) ∝ p(δ|z) N(u; mean_c, σ_c) in float64."""
    model = policy.model
    with torch.no_grad():
        z = model.head.encoder(model.features(batch)[1])
        log_prior, means, stds = (t.double() for t in model.head.components(z))
        u = batch["action"].double().unsqueeze(-2)
        log_lik = torch.distributions.Normal(means, stds).log_prob(u).sum(-1)
    return float((log_prior.argmax(-1) != (log_prior + log_lik).argmax(-1)).double().mean())


@pytest.mark.parametrize("head", ["latentfb", "mdn_fb", "mdn"])
def test_the_share_is_read_every_few_steps_into_a_running_mean_in_each_steps_info(head):
    policy = small_policy(head)
    assert policy.config.switch_miss_warning == 0.16  # on by default (the collapse diagnostic's cut)
    policy.train()
    torch.manual_seed(1)
    batches = [random_batch(64) for _ in range(4)]
    running = None
    for step in range(1, SWITCH_CHECK_EVERY * 4 + 1):
        batch = batches[step % 4]
        if step % SWITCH_CHECK_EVERY == 0:  # a reading: the running mean takes this batch's share
            share = reference_share(policy, batch)
            running = share if running is None else SWITCH_MISS_DECAY * running + (1 - SWITCH_MISS_DECAY) * share
        _, info = policy.forward(batch)
        # the running mean in every training step's info from the first reading on (LeRobot logs each step's)
        assert info.get("switch_miss") == (None if running is None else pytest.approx(running))
    assert policy.switch_miss == pytest.approx(running)


def test_a_checkpoint_saved_after_the_share_settled_warns_once_above_the_threshold(tmp_path, caplog):
    torch.manual_seed(2)
    batch = random_batch(64)
    cases = [(0.01, SWITCH_WARN_AFTER, 1), (0.01, SWITCH_WARN_AFTER - 1, 0), (0.99, SWITCH_WARN_AFTER, 0),
             (0.0, SWITCH_WARN_AFTER, 0)]  # fmt: skip
    for threshold, steps, warnings in cases:
        policy = small_policy(switch_miss_warning=threshold)
        policy.train()
        for _ in range(SWITCH_CHECK_EVERY):
            policy.forward(batch)
        assert (policy.switch_miss is not None) == (threshold > 0)  # off: nothing is read
        policy.training_forwards = steps  # the step count lerobot-train would have reached
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            policy.save_pretrained(tmp_path / "a")  # LeRobot's writer, as lerobot-train's checkpoints call it
            policy.save_pretrained(tmp_path / "b")
        warned = [r.getMessage() for r in caplog.records if WARNING in r.getMessage()]
        assert len(warned) == warnings, (threshold, steps, warned)  # once per process, however many checkpoints
        assert all("latentfb-select" in w and "--policy.switch_miss_warning=0" in w for w in warned)
        assert (tmp_path / "b" / "model.safetensors").is_file()  # the checkpoint is written either way


def test_bc_reads_nothing():
    policy = small_policy("bc")
    policy.train()
    assert "switch_miss" not in policy.forward(random_batch(8))[1] and policy.switch_miss is None


@pytest.mark.slow
def test_lerobot_train_logs_the_running_mean(switching_dataset, tmp_path, capfd):
    """LeRobot's train loop, in this process (its logging set-up replaces pytest's handler: read the console): the
    running mean in its log line; no warning before the share has settled."""
    root = logging.getLogger()
    try:
        lerobot_train_switching(switching_dataset, tmp_path / "out", 4 * SWITCH_CHECK_EVERY)
    finally:  # LeRobot's console handler writes to this test's capture of stderr, closed after it: later tests in
        for handler in [h for h in root.handlers if getattr(h, "stream", None) is sys.stderr]:  # this process would
            root.removeHandler(handler)  # print "--- Logging error ---" tracebacks
    console = capfd.readouterr()
    assert "switch_miss:" in console.out + console.err
    assert WARNING not in console.out + console.err


@pytest.mark.parametrize(("head", "value", "match"), [
    ("latentfb", 1.0, r"policy.switch_miss_warning.*a share of training frames in \[0, 1\).*1.0"),
    ("latentfb", -0.1, r"policy.switch_miss_warning.*a share of training frames in \[0, 1\)"),
])  # fmt: skip
def test_a_bad_threshold_is_refused_by_name(head, value, match):
    with pytest.raises(LatentFBError, match=match):
        small_config(head, switch_miss_warning=value)

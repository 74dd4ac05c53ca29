"""policy.switch_miss_warning: the switch miss share read during training (switcher p(δ|μ(o)) vs posterior
q(δ|μ(o),u) argmax), its running mean, the one warning through LeRobot's own lerobot-train, and the errors."""

import logging

import pytest
import torch
from conftest import lerobot_train_switching, random_batch, small_config, small_policy

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.modeling_latentfb import SWITCH_CHECK_EVERY, SWITCH_MISS_DECAY, SWITCH_WARM_UP

WARNING = "policy.switch_miss_warning: the switcher"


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
def test_the_share_is_read_every_few_steps_and_warns_once_above_the_threshold(head, caplog):
    policy = small_policy(head, switch_miss_warning=0.01)
    policy.train()
    torch.manual_seed(1)
    batches = [random_batch(64) for _ in range(4)]
    running = None
    with caplog.at_level(logging.WARNING):
        for step in range(1, SWITCH_CHECK_EVERY * (SWITCH_WARM_UP + 2) + 1):
            batch = batches[step % 4]
            if step % SWITCH_CHECK_EVERY == 0:  # a reading: the running mean takes this batch's share
                share = reference_share(policy, batch)
                running = share if running is None else SWITCH_MISS_DECAY * running + (1 - SWITCH_MISS_DECAY) * share
            _, info = policy.forward(batch)
            # the running mean in every training step's info from the first reading on (LeRobot logs each step's)
            assert info.get("switch_miss") == (None if running is None else pytest.approx(running))
            warned = [r for r in caplog.records if WARNING in r.getMessage()]
            # none before the warm-up's last reading, then exactly one
            assert len(warned) == (step >= SWITCH_CHECK_EVERY * SWITCH_WARM_UP)
    assert policy.switch_miss == pytest.approx(running) and running > 0.01


def test_no_warning_below_the_threshold_and_no_reading_when_off(caplog):
    torch.manual_seed(2)
    batch = random_batch(64)
    for threshold in (0.0, 0.99):
        policy = small_policy(switch_miss_warning=threshold)
        policy.train()
        with caplog.at_level(logging.WARNING):
            infos = [policy.forward(batch)[1] for _ in range(SWITCH_CHECK_EVERY * (SWITCH_WARM_UP + 1))]
        assert not any(WARNING in r.getMessage() for r in caplog.records)
        assert any("switch_miss" in info for info in infos) == (threshold > 0)
    policy.eval()  # an evaluation forward is no training step: no reading
    assert "switch_miss" not in policy.forward(batch)[1]


@pytest.mark.slow
def test_lerobot_train_users_see_the_warning(switching_dataset, tmp_path, capfd):
    """LeRobot's train loop, in this process (its logging set-up replaces pytest's handler: read the console)."""
    lerobot_train_switching(switching_dataset, tmp_path / "out", SWITCH_CHECK_EVERY * SWITCH_WARM_UP + 10,
                            "--policy.switch_miss_warning=0.001")  # fmt: skip
    console = capfd.readouterr()
    warned = [line for line in (console.out + console.err).splitlines() if WARNING in line]
    assert len(warned) == 1 and "latentfb-select" in warned[0], warned
    assert "switch_miss:" in console.out + console.err  # LeRobot's log line shows the running mean


@pytest.mark.parametrize(("head", "value", "match"), [
    ("latentfb", 1.0, r"policy.switch_miss_warning.*a share of training frames in \[0, 1\).*1.0"),
    ("latentfb", -0.1, r"policy.switch_miss_warning.*a share of training frames in \[0, 1\)"),
    ("bc", 0.2, r"policy.switch_miss_warning.*0 with head=bc.*pick a skill head"),
])  # fmt: skip
def test_a_bad_threshold_is_refused_by_name(head, value, match):
    with pytest.raises(LatentFBError, match=match):
        small_config(head, switch_miss_warning=value)

"""The ready `lerobot-train --config_path` files parse into the intended policy variants."""

from pathlib import Path

import draccus
import pytest
from lerobot.configs.train import TrainPipelineConfig

import lerobot_latentfb  # noqa: F401  (registers the latentfb policy type)

CONFIGS = sorted((Path(__file__).parents[1] / "configs").glob("*.yaml"))


def test_there_is_one_config_per_head():
    heads = {draccus.parse(TrainPipelineConfig, config_path=p, args=[]).policy.head for p in CONFIGS}
    assert heads == {"latentfb", "mdn_fb", "mdn", "bc"}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_config_parses_with_the_papers_fetchpush_settings(path):
    cfg = draccus.parse(TrainPipelineConfig, config_path=path, args=["--steps=7"])
    assert cfg.policy.type == "latentfb" and cfg.steps == 7
    assert cfg.policy.push_to_hub is False and cfg.wandb.enable is False
    assert cfg.policy.latent_dim == 16 and cfg.policy.optimizer_lr == 1e-4 and cfg.batch_size == 32
    assert cfg.policy.n_skills == (10 if cfg.policy.head == "mdn" else 20)
    # The paper's ELBO and Algorithm 1 are pinned (the shipped head defaults differ, HEAD_DEFAULTS).
    p = cfg.policy
    assert (p.recon_weight, p.kl_z_weight, p.sample_latent, p.sample_action, p.skill_persistence) == (
        1.0, 1.0, True, False, 0.0)  # fmt: skip

"""latentfb-robustness for LeRobot's own policy types: ACT, Diffusion and latentfb checkpoints in one run.

The slow tests train tiny ACT, Diffusion and latentfb checkpoints with LeRobot's `lerobot-train` main (in this
process) on a synthetic letters dataset (the `writing` env: a 3-d pen state plus the letter one-hot as
`observation.environment_state`, the non-image input ACT and Diffusion accept, with no rendering), then run the
command's `run` on all three. The fast ones save a tiny camera ACT as lerobot-train saves one, with LeRobot's
default ImageNet backbone named in its config.
"""

import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import lerobot_train_here
from lerobot.configs import FeatureType, PolicyFeature, PreTrainedConfig
from lerobot.policies import make_pre_post_processors
from lerobot.policies.factory import get_policy_class
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGE, OBS_STATE
from safetensors.torch import load_file, save_file
from torchvision.models._api import WeightsEnum

from lerobot_latentfb.datasets import letters
from lerobot_latentfb.envs.writing import WritingEnvConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation import rollouts
from lerobot_latentfb.evaluation.loading import load_policy
from lerobot_latentfb.evaluation.noise import NOISE_SALT, SEEDING, ObservationNoiseStep
from lerobot_latentfb.evaluation.robustness import evaluate_robustness
from lerobot_latentfb.scripts import robustness

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
LETTER = "o"
# Tiny configs of LeRobot's own policies: a few seconds of CPU per training step. ACT and Diffusion default to
# ImageNet backbones that would be downloaded; with no camera input they build none anyway.
TYPES = {
    "act": ["--policy.type=act", "--policy.dim_model=32", "--policy.n_heads=2", "--policy.dim_feedforward=64",
            "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1", "--policy.chunk_size=4",
            "--policy.n_action_steps=4", "--policy.use_vae=false", "--policy.pretrained_backbone_weights=null"],
    "diffusion": ["--policy.type=diffusion", "--policy.down_dims=[16,32]", "--policy.horizon=8",
                  "--policy.n_action_steps=4", "--policy.num_inference_steps=2",
                  "--policy.diffusion_step_embed_dim=16", "--policy.pretrained_backbone_weights=null"],
    "latentfb": ["--policy.type=latentfb", "--policy.n_skills=3"],
}  # fmt: skip


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, Path]:
    """One 2-step checkpoint per policy type, all trained on the same 2 demos of the letter."""
    root = tmp_path_factory.mktemp("lerobot_policies")
    letters.write_letters_dataset(root / "data", "local/letters", [LETTER], n_per_letter=2, progress=False)
    for name, flags in TYPES.items():
        lerobot_train_here(*flags, "--policy.device=cpu", "--policy.push_to_hub=false",
                           "--dataset.repo_id=local/letters", f"--dataset.root={root / 'data'}", "--steps=2",
                           "--batch_size=8", "--save_freq=2", "--num_workers=0", "--wandb.enable=false",
                           f"--output_dir={root / name}")  # fmt: skip
    return {name: root / name / "checkpoints" / "last" / "pretrained_model" for name in TYPES}


def strip_stats(ckpt: Path, processor: str, key: str) -> None:
    """Delete every saved stat of `key` from the (un)normaliser of `processor` (policy_preprocessor / ...)."""
    for state_file in ckpt.glob(f"{processor}_step_*normalizer_processor.safetensors"):
        save_file({k: v for k, v in load_file(state_file).items() if not k.startswith(f"{key}.")}, state_file)


@pytest.mark.slow
def test_act_diffusion_and_latentfb_in_one_run(checkpoints, tmp_path, monkeypatch):
    """The command on all three types: the same episode seeds and the same noise draws for every policy, a
    fresh queue per rollout (chunked ACT, 2-frame Diffusion), and lerobot-eval's interval fields."""
    calls: list[tuple[str, float, list[int]]] = []  # per rollout(): policy type, σ, episode seeds
    noise: dict[tuple[str, float], list[torch.Tensor]] = {}  # per arm: what the noise step added at each step
    real_rollout, real_observation = rollouts.rollout, ObservationNoiseStep.observation

    def recording_rollout(**kwargs):
        arm = (kwargs["policy"].config.type, kwargs["env_preprocessor"].steps[-1].scale)
        calls.append((*arm, list(kwargs["seeds"])))
        noise.setdefault(arm, [])
        return real_rollout(**kwargs)

    def recording_observation(self, observation):
        before = observation[OBS_STATE].clone()
        out = real_observation(self, observation)
        noise[(calls[-1][0], calls[-1][1])].append(out[OBS_STATE] - before)
        return out

    monkeypatch.setattr(rollouts, "rollout", recording_rollout)
    monkeypatch.setattr(ObservationNoiseStep, "observation", recording_observation)
    out = tmp_path / "out"
    paths = ",".join(str(checkpoints[name]) for name in TYPES)
    monkeypatch.setattr(sys, "argv", [
        "latentfb-robustness", f"--policy_paths=[{paths}]", f"--policy_names=[{','.join(TYPES)}]",
        "--env.type=writing", f"--env.letter={LETTER}", "--noise_scales=[0,0.5]", "--n_episodes=3",
        "--batch_size=2", "--seed=1000", "--device=cpu", f"--output_dir={out}",
    ])  # fmt: skip
    result = robustness.run()

    assert json.loads((out / "robustness.json").read_text()) == result
    assert list(result["policies"]) == list(TYPES) and result["episode_seeds"] == [1000, 1001, 1002]
    assert result["noise_seeding"] == SEEDING and result["noise_salt"] == NOISE_SALT
    for name in TYPES:
        # every policy: both σ arms, each over the same seed batches (the last one padded with seed 1003)
        assert [(s, seeds) for t, s, seeds in calls if t == name] == [
            (s, seeds) for s in (0.0, 0.5) for seeds in ([1000, 1001], [1002, 1003])
        ]
        p = result["policies"][name]
        assert p["type"] == name and p["path"] == str(checkpoints[name]) and p["noise_keys"] == [OBS_STATE]
        assert p["n_episodes"] == 3 and [len(s) for s in p["episode_success"]] == [3, 3]
        assert p["n_success"] == [sum(s) for s in p["episode_success"]]
        assert p["pc_success"] == pytest.approx([100 * k / 3 for k in p["n_success"]])
        np.testing.assert_allclose(p["pc_success_ci95"], 100 * np.array([p["ci_low"], p["ci_high"]]).T)
        assert all(lo <= pc <= hi for pc, (lo, hi) in zip(p["pc_success"], p["pc_success_ci95"], strict=True))
    # the writing env is fixed-horizon: every arm ran the same steps, and got the same noise at each of them (up to
    # float32 round-off: `after - before` of different pen positions; other draws would differ by ~0.1)
    clean, noisy = ([torch.stack(noise[(name, s)]) for name in TYPES] for s in (0.0, 0.5))
    assert all(torch.equal(n, torch.zeros_like(n)) for n in clean) and noisy[0].abs().mean() > 0.05
    for other in noisy[1:]:
        torch.testing.assert_close(other, noisy[0], rtol=0, atol=1e-6)
    table = (out / "robustness.md").read_text()
    assert "| policy | σ=0 | σ=0.5 | AUC |" in table and all(f"| {name} (n=3) |" in table for name in TYPES)
    assert OBS_ENV_STATE in result["token_keys"]  # the letter one-hot ACT and Diffusion read: not noised


@pytest.mark.slow
def test_an_act_checkpoint_without_state_stats_fails_before_any_rollout(checkpoints, tmp_path):
    """LeRobot would run it with observation.state unnormalised (silently); the reference (the first policy,
    latentfb) has the std, so only the ACT row's own normaliser is missing it."""
    ckpt = Path(shutil.copytree(checkpoints["act"], tmp_path / "act"))
    strip_stats(ckpt, "policy_preprocessor", OBS_STATE)
    with pytest.raises(LatentFBError, match=r"normaliser stats\['observation.state'\] of policy 'act': expected "
                                            r"\['mean', 'std'\] \(MEAN_STD"):  # fmt: skip
        evaluate_robustness([checkpoints["latentfb"], ckpt], WritingEnvConfig(letter=LETTER), [0.0],
                            policy_names=["latentfb", "act"], progress=False)  # fmt: skip


@pytest.fixture(scope="module")
def camera_act(tmp_path_factory) -> Path:
    """A tiny ACT with a 32² camera, saved as lerobot-train saves a checkpoint, whose config names LeRobot's
    default ImageNet backbone (as every ACT trained with the defaults does)."""
    path = tmp_path_factory.mktemp("camera_act")
    features = {OBS_STATE: PolicyFeature(FeatureType.STATE, (3,)), OBS_IMAGE: PolicyFeature(FeatureType.VISUAL,
                (3, 32, 32))}  # fmt: skip
    cfg = PreTrainedConfig.get_choice_class("act")(
        input_features=features, output_features={ACTION: PolicyFeature(FeatureType.ACTION, (3,))},
        dim_model=32, n_heads=2, dim_feedforward=64, n_encoder_layers=1, n_decoder_layers=1, chunk_size=4,
        n_action_steps=4, use_vae=False, pretrained_backbone_weights=None, device="cpu", push_to_hub=False,
    )  # fmt: skip
    torch.manual_seed(0)
    get_policy_class("act")(cfg).save_pretrained(path)
    stats = {OBS_STATE: {"mean": torch.zeros(3), "std": torch.ones(3)}, ACTION: {"mean": torch.zeros(3),
             "std": torch.ones(3)}, OBS_IMAGE: {"mean": torch.zeros(3, 1, 1), "std": torch.ones(3, 1, 1)}}  # fmt: skip
    for processor in make_pre_post_processors(cfg, dataset_stats=stats):
        processor.save_pretrained(path)
    config = json.loads((path / "config.json").read_text())
    (path / "config.json").write_text(
        json.dumps({**config, "pretrained_backbone_weights": "ResNet18_Weights.IMAGENET1K_V1"})
    )
    return path


def test_a_checkpoint_naming_imagenet_backbone_weights_loads_offline(camera_act, monkeypatch):
    def no_network(*args, **kwargs):
        raise OSError("no network")

    monkeypatch.setattr(WeightsEnum, "get_state_dict", no_network)
    cfg = PreTrainedConfig.from_pretrained(camera_act)
    with pytest.raises(OSError, match="no network"):  # LeRobot's own load (lerobot-eval's) downloads them first
        get_policy_class("act").from_pretrained(camera_act, config=cfg)
    loaded = load_policy("act", camera_act, None, "cpu")
    state = loaded.policy.state_dict()
    saved = load_file(camera_act / "model.safetensors")
    assert any("backbone" in key for key in saved) and all(torch.equal(state[k], v) for k, v in saved.items())


@pytest.mark.parametrize(
    ("processor", "key", "needed"),
    [("policy_preprocessor", OBS_IMAGE, "['mean', 'std']"), ("policy_postprocessor", ACTION, "['mean', 'std']")],
)
def test_a_normaliser_without_the_stats_of_a_key_is_an_error(camera_act, tmp_path, processor, key, needed):
    ckpt = Path(shutil.copytree(camera_act, tmp_path / "ckpt"))
    strip_stats(ckpt, processor, key)
    with pytest.raises(LatentFBError) as error:
        load_policy("act", ckpt, None, "cpu")
    assert error.value.key == f"normaliser stats[{key!r}] of policy 'act'"
    assert error.value.expected.startswith(needed) and processor in error.value.expected
    assert error.value.found == f"no stats for it in {ckpt}" and "re-save" in error.value.fix

"""latentfb-robustness as a measuring instrument: the σ = 0 arm IS lerobot-eval's eval_main (stochastic
policy included), one reference noise std for every policy, task tokens left clean, and the scripted expert
as a reference row under the same noise. Tiny policies are trained in memory on a few expert demos."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs import PreTrainedConfig
from lerobot.configs.default import EvalConfig
from lerobot.configs.eval import EvalPipelineConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs import make_env, make_env_pre_post_processors
from lerobot.policies import make_policy, make_pre_post_processors
from lerobot.scripts import lerobot_eval
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from lerobot.utils.random_utils import set_seed

from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.datasets import letters
from lerobot_latentfb.datasets.collect import collect_episodes, write_dataset
from lerobot_latentfb.envs import FetchPushEnvConfig
from lerobot_latentfb.envs.writing import WritingEnvConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation import rollouts
from lerobot_latentfb.evaluation.noise import ActionNoiseStep, ObservationNoiseStep, load_normalizer_stats
from lerobot_latentfb.evaluation.robustness import EXPERT_NAME, env_token_keys, evaluate_robustness
from lerobot_latentfb.reports.robustness_report import markdown
from lerobot_latentfb.training import train_in_memory

SEED = 1000


def tiny_policy(dataset_root: Path, repo_id: str, out: Path, head: str = "latentfb", **overrides) -> Path:
    config = LatentFBConfig(head=head, n_skills=3, latent_dim=4, hidden_dims=(16, 16), n_latent_samples=2, **overrides)
    config.device = "cpu"
    dataset = LeRobotDataset(repo_id, root=dataset_root)
    return train_in_memory(config, dataset, 10, 32, seed=0, output_dir=out, progress=False)


@pytest.fixture(scope="module")
def push(tmp_path_factory) -> dict[str, Path]:
    """Two FetchPush expert datasets (different seeds, so different stats) and a policy on each: a
    STOCHASTIC latentfb (`sample_action`) on `data_a`, a deterministic mdn on `data_b`."""
    root, env_cfg = tmp_path_factory.mktemp("push"), FetchPushEnvConfig(render_mode=None)
    for name, seed in (("data_a", 0), ("data_b", 100)):
        episodes = collect_episodes(env_cfg, 3, seed=seed, progress=False)
        write_dataset(episodes, env_cfg, "local/push", root / name, progress=False)
    return {
        "data_a": root / "data_a",
        "data_b": root / "data_b",
        "stochastic": tiny_policy(root / "data_a", "local/push", root / "stochastic", sample_action=True),
        "mdn_b": tiny_policy(root / "data_b", "local/push", root / "mdn_b", head="mdn"),
    }


def recorded(monkeypatch, module, run) -> tuple[object, list[dict]]:
    """`run()`'s result and, per rollout() call it makes through `module.rollout`: the seeds, the noise
    steps' stds and scale, and the rollout data."""
    calls, real_rollout = [], lerobot_eval.rollout

    def recording_rollout(**kwargs):
        data = real_rollout(**kwargs)
        obs_noise = next((s for s in kwargs["env_preprocessor"].steps if isinstance(s, ObservationNoiseStep)), None)
        action_noise = next((s for s in kwargs["env_postprocessor"].steps if isinstance(s, ActionNoiseStep)), None)
        calls.append(
            {
                "seeds": list(kwargs["seeds"]),
                "obs_stds": getattr(obs_noise, "stds", None),
                "action_stds": getattr(action_noise, "stds", None),
                "scale": getattr(obs_noise, "scale", None),
                "policy": kwargs["policy"],
                "data": data,
            }
        )
        return data

    monkeypatch.setattr(module, "rollout", recording_rollout)
    out = run()
    monkeypatch.undo()
    return out, calls


def test_control_arm_reproduces_eval_main_for_a_stochastic_policy(push, tmp_path, monkeypatch):
    """σ = 0 of our tool and a real `eval_main(--seed=1000)`: the same sampled actions, rewards, successes."""
    ckpt = push["stochastic"]
    env_cfg = FetchPushEnvConfig(visualization_width=32, visualization_height=32)  # eval_main renders videos
    assert PreTrainedConfig.from_pretrained(ckpt).sample_action

    def run_eval_main():
        policy_cfg = PreTrainedConfig.from_pretrained(ckpt)
        policy_cfg.pretrained_path = ckpt
        eval_cfg = EvalConfig(n_episodes=3, batch_size=2, use_async_envs=False)
        cfg = EvalPipelineConfig(env=env_cfg, eval=eval_cfg, policy=policy_cfg, output_dir=tmp_path / "eval", seed=SEED)
        lerobot_eval.eval_main(cfg)

    def ours():
        return evaluate_robustness([ckpt], env_cfg, [0.0], n_episodes=3, batch_size=2, seed=SEED, progress=False)

    def seeded_after_building():  # the old order: policy and env first, set_seed just before the rollouts
        cfg = PreTrainedConfig.from_pretrained(ckpt)
        cfg.pretrained_path = ckpt
        policy = make_policy(cfg=cfg, env_cfg=env_cfg)
        pre, post = make_pre_post_processors(cfg, pretrained_path=str(ckpt))
        env_pre, env_post = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=cfg)
        env = make_env(env_cfg, n_envs=2)["fetch_push"][0]
        set_seed(SEED)
        lerobot_eval.eval_policy(env, policy, env_pre, env_post, pre, post, n_episodes=3, start_seed=SEED)
        env.close()

    _, reference = recorded(monkeypatch, lerobot_eval, run_eval_main)
    result, control = recorded(monkeypatch, rollouts, ours)
    _, old_order = recorded(monkeypatch, lerobot_eval, seeded_after_building)
    assert [c["seeds"] for c in reference] == [c["seeds"] for c in control] == [[1000, 1001], [1002, 1003]]
    for key in (ACTION, "reward", "success", "done"):
        assert all(torch.equal(a["data"][key], b["data"][key]) for a, b in zip(reference, control, strict=True))
    eval_successes = [bool(s) for s in lerobot_eval_successes(tmp_path / "eval")]
    assert result["policies"]["stochastic"]["episode_success"] == [[int(s) for s in eval_successes]]
    # The comparison has power: seeding after building the policy samples other actions.
    assert not torch.equal(reference[0]["data"][ACTION], old_order[0]["data"][ACTION])


def lerobot_eval_successes(output_dir: Path) -> list[bool]:
    info = json.loads((output_dir / "eval_info.json").read_text())
    return info["per_task"][0]["metrics"]["successes"]


def test_every_policy_gets_the_reference_noise_std(push, monkeypatch):
    """Two policies trained on different data: both get the FIRST policy's std by default, or the std of
    `reference_stats` (here a dataset root) — never their own."""
    a, b = push["stochastic"], push["mdn_b"]
    own_a, own_b = (load_normalizer_stats(p)[OBS_STATE]["std"] for p in (a, b))
    assert not np.allclose(own_a, own_b)
    env_cfg = FetchPushEnvConfig(render_mode=None)

    def run(paths, **kwargs):
        return lambda: evaluate_robustness(
            paths, env_cfg, [0.0, 0.2], n_episodes=2, batch_size=2, progress=False, **kwargs
        )

    result, calls = recorded(monkeypatch, rollouts, run([a, b], policy_names=["a", "b"], plant_noise_scale=0.1))
    assert len(calls) == 4 and {id(c["policy"]) for c in calls[2:]}.isdisjoint({id(c["policy"]) for c in calls[:2]})
    assert all(np.array_equal(c["obs_stds"][OBS_STATE], own_a) for c in calls)
    own_action_a = load_normalizer_stats(a)[ACTION]["std"]
    assert all(np.array_equal(c["action_stds"][ACTION], own_action_a) for c in calls)
    ref = result["noise_reference"]
    assert ref["source"] == str(a) and ref["kind"] == "checkpoint"
    assert ref["std"][OBS_STATE] == own_a.tolist() and ref["std"][ACTION] == own_action_a.tolist()
    assert set(ref["unperturbed_dims"]) == {OBS_STATE, ACTION}
    assert f"Noise std reference (every row): checkpoint `{a}`" in markdown(result)

    dataset_std = LeRobotDataset("local/push", root=push["data_b"]).meta.stats[OBS_STATE]["std"]
    result, calls = recorded(monkeypatch, rollouts, run([a], reference_stats=push["data_b"]))
    assert all(np.allclose(c["obs_stds"][OBS_STATE], dataset_std) for c in calls)
    assert result["noise_reference"]["source"] == str(push["data_b"])
    assert result["noise_reference"]["kind"] == "dataset"


def test_reference_stats_must_fit_the_features(push, tmp_path):
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "stats.json").write_text('{"observation.state": {"mean": [0, 0], "std": [1, 2]}}')
    with pytest.raises(LatentFBError, match="reference std of 'observation.state'.*shape \\(28,\\)"):
        evaluate_robustness([push["mdn_b"]], FetchPushEnvConfig(), [0.0], reference_stats=tmp_path, progress=False)
    with pytest.raises(LatentFBError, match="reference_stats: expected"):
        evaluate_robustness([push["mdn_b"]], FetchPushEnvConfig(), [0.0], reference_stats=tmp_path / "x")


@pytest.fixture(scope="module")
def letters_policy(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("letters")
    letters.write_letters_dataset(root / "data", "local/letters", ["a", "o"], n_per_letter=2, progress=False)
    return tiny_policy(root / "data", "local/letters", root / "run")


def test_env_configs_declare_their_token_keys():
    assert env_token_keys(WritingEnvConfig()) == (OBS_ENV_STATE,)
    assert env_token_keys(FetchPushEnvConfig()) == ()


def test_task_tokens_are_not_noised_unless_named(letters_policy, monkeypatch):
    env_cfg = WritingEnvConfig(letter="a")

    def run(**kwargs):
        return lambda: evaluate_robustness(
            [letters_policy], env_cfg, [0.0, 0.3], n_episodes=2, batch_size=2, progress=False, **kwargs
        )

    result, calls = recorded(monkeypatch, rollouts, run())
    assert result["token_keys"] == [OBS_ENV_STATE]
    assert result["policies"]["run"]["noise_keys"] == [OBS_STATE]
    assert all(set(c["obs_stds"]) == {OBS_STATE} for c in calls)
    # Named explicitly, the token is noised; its dimensions of letters absent from the data have std 0.
    result, calls = recorded(monkeypatch, rollouts, run(noise_keys=[OBS_STATE, OBS_ENV_STATE]))
    assert result["policies"]["run"]["noise_keys"] == [OBS_ENV_STATE, OBS_STATE]
    absent = [i for i, letter in enumerate(letters.LETTERS) if letter not in "ao"]
    assert result["noise_reference"]["unperturbed_dims"] == {OBS_ENV_STATE: absent, OBS_STATE: []}
    assert f"`{OBS_ENV_STATE}` dims {absent}" in markdown(result)


def test_expert_row_under_the_same_noise(push, monkeypatch):
    """The scripted expert through the same rollout loop, seeds and reference noise: 100% clean on FetchPush."""
    ckpt = push["mdn_b"]

    def run():
        return evaluate_robustness(
            [ckpt], FetchPushEnvConfig(render_mode=None), [0.0, 0.3], n_episodes=10, batch_size=10,
            include_expert=True, progress=False,
        )  # fmt: skip

    result, calls = recorded(monkeypatch, rollouts, run)
    expert = result["policies"][EXPERT_NAME]
    assert list(result["policies"]) == ["mdn_b", EXPERT_NAME]
    assert expert["type"] == "scripted_expert" and expert["path"] is None and expert["noise_keys"] == [OBS_STATE]
    assert expert["episode_success"][0] == [1] * 10
    assert expert["success"][1] <= expert["success"][0]
    policy_calls, expert_calls = calls[:2], calls[2:]
    assert [c["seeds"] for c in expert_calls] == [c["seeds"] for c in policy_calls]
    assert [c["scale"] for c in expert_calls] == [0.0, 0.3]
    own_std = load_normalizer_stats(ckpt)[OBS_STATE]["std"]
    assert all(np.array_equal(c["obs_stds"][OBS_STATE], own_std) for c in expert_calls)
    assert "| expert (scripted expert, reference) (n=10) |" in markdown(result)


def test_expert_row_needs_an_expert_and_its_name():
    with pytest.raises(LatentFBError, match="include_expert: expected an env type with a scripted expert"):
        evaluate_robustness(["/nonexistent"], WritingEnvConfig(), [0.0], include_expert=True)
    with pytest.raises(LatentFBError, match="policy_names: expected names other than 'expert'"):
        evaluate_robustness(["/nonexistent"], FetchPushEnvConfig(), [0.0], policy_names=["expert"], include_expert=True)


def test_expert_only_needs_reference_stats():
    from lerobot_latentfb.envs.fetch_push import FetchPushEnvConfig
    from lerobot_latentfb.errors import LatentFBError as Error
    from lerobot_latentfb.evaluation.robustness import evaluate_robustness

    with pytest.raises(Error, match="reference_stats"):
        evaluate_robustness([], FetchPushEnvConfig(render_mode=None), [0.0, 0.3], include_expert=True)

"""latentfb-robustness end to end on two tiny lerobot-train checkpoints, plus its matched-seed guarantees.

The slow tests train two 2-step `latentfb` checkpoints (heads latentfb and mdn) on a few random-action
FetchPush episodes with LeRobot's `lerobot-train` main, in this process.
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
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs import make_env, make_env_pre_post_processors
from lerobot.policies import make_policy, make_pre_post_processors
from lerobot.scripts import lerobot_eval
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from lerobot.utils.random_utils import set_seed
from safetensors.torch import load_file, save_file

from lerobot_latentfb.envs import FetchPushEnvConfig, make_fetch_push_env
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation import rollouts
from lerobot_latentfb.evaluation.loading import check_features
from lerobot_latentfb.evaluation.noise import SEVERITY_GRIDS, ObservationNoiseStep
from lerobot_latentfb.evaluation.robustness import evaluate_robustness
from lerobot_latentfb.evaluation.rollouts import episode_successes, seed_batches

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1"}
HEADS = ("latentfb", "mdn")


def write_random_dataset(root: Path, n_episodes: int = 3) -> None:
    """Random-action FetchPush episodes as a LeRobotDataset with the env's features (28-d state, 3-d act)."""
    env = make_fetch_push_env(render_mode=None)
    features = {
        OBS_STATE: {"dtype": "float32", "shape": (28,), "names": None},
        ACTION: {"dtype": "float32", "shape": (3,), "names": None},
    }
    dataset = LeRobotDataset.create(repo_id="local/random_push", fps=25, features=features, root=root)
    rng = np.random.default_rng(0)
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=episode)
        for _ in range(50):
            action = rng.uniform(-1, 1, 3).astype(np.float32)
            dataset.add_frame({OBS_STATE: obs["agent_pos"], ACTION: action, "task": "push"})
            obs, *_ = env.step(action)
        dataset.save_episode()
    dataset.finalize()
    env.close()


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("robustness")
    write_random_dataset(root / "dataset")
    for head in HEADS:
        lerobot_train_here(
            "--policy.type=latentfb",
            f"--policy.head={head}",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            # Deterministic execution (the shipped defaults of mdn and latentfb sample): these tests compare
            # actions across seeding orders; the stochastic case is tests/test_robustness_reference.py's.
            "--policy.sample_latent=false",
            "--policy.sample_action=false",
            "--steps=2",
            "--batch_size=8",
            "--num_workers=0",
            "--save_freq=2",
            "--dataset.repo_id=local/random_push",
            f"--dataset.root={root / 'dataset'}",
            "--wandb.enable=false",
            f"--output_dir={root / head}",
        )
    return {head: root / head / "checkpoints" / "last" / "pretrained_model" for head in HEADS}


@pytest.mark.slow
def test_cli_writes_json_markdown_and_plot(checkpoints, tmp_path, command):
    out = tmp_path / "out"
    dataset = checkpoints["mdn"].parents[3] / "dataset"  # what both checkpoints were trained on
    done = command(
        "latentfb-robustness",
        f"--policy_paths=[{checkpoints['latentfb']},{checkpoints['mdn']}]",
        "--policy_names=[latentfb,mdn]",
        "--env.type=fetch_push",
        "--noise_scales=[0,0.2]",
        "--n_episodes=3",
        "--batch_size=2",
        "--seed=1000",
        f"--reference_stats={dataset}",
        "--include_expert=true",
        f"--output_dir={out}",
    )
    assert not done.failed, done.stderr[-3000:]
    result = json.loads((out / "robustness.json").read_text())
    assert {"noise_scales", "episode_seeds", "command", "machine", "policies"} <= set(result)
    assert {"noise_reference", "token_keys", "noise_seeding", "arm_seeding"} <= set(result)
    assert result["noise_scales"] == [0.0, 0.2] and result["episode_seeds"] == [1000, 1001, 1002]
    assert "--noise_scales=[0,0.2]" in result["command"] and result["machine"]["cpu_count"]
    assert result["noise_reference"]["source"] == str(dataset) and result["noise_reference"]["kind"] == "dataset"
    assert len(result["noise_reference"]["std"][OBS_STATE]) == 28 and result["token_keys"] == []
    assert list(result["policies"]) == ["latentfb", "mdn", "expert"]
    for name, p in result["policies"].items():
        assert {"success", "ci_low", "ci_high", "auc", "n_episodes", "path", "episode_success"} <= set(p)
        assert p["n_episodes"] == 3 and p["path"] == (str(checkpoints[name]) if name != "expert" else None)
        assert all(lo <= s <= hi for s, lo, hi in zip(p["success"], p["ci_low"], p["ci_high"], strict=True))
        assert len(p["success"]) == 2 and 0 <= p["auc"] <= 1 and p["noise_keys"] == [OBS_STATE]
    table = (out / "robustness.md").read_text()
    assert (
        "| policy | σ=0 | σ=0.2 | AUC |" in table
        and "| latentfb (n=3) |" in table
        and "| expert (scripted expert, reference) (n=3) |" in table
        and f"Noise std reference (every row): dataset `{dataset}`" in table
        and "latentfb-robustness" in table
    )
    assert (out / "robustness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_cli_sweeps_a_list_of_kinds_on_their_own_grids(checkpoints, tmp_path, command):
    out = tmp_path / "out"
    done = command(
        "latentfb-robustness",
        f"--policy_paths=[{checkpoints['mdn']}]",
        "--env.type=fetch_push",
        "--noise_kind=dropout,action_delay",
        "--n_episodes=2",
        "--batch_size=2",
        "--seed=1000",
        f"--output_dir={out}",
    )
    assert not done.failed, done.stderr[-3000:]
    result = json.loads((out / "robustness.json").read_text())
    assert result["noise_kinds"] == ["dropout", "action_delay"] and result["episode_seeds"] == [1000, 1001]
    assert "--noise_kind=dropout,action_delay" in result["command"]
    assert list(result["kinds"]) == ["dropout", "action_delay"]
    for kind, sweep in result["kinds"].items():
        # no --noise_scales: each kind sweeps its own default grid, on the same episode seeds
        assert sweep["noise_kind"] == kind and sweep["noise_scales"] == list(SEVERITY_GRIDS[kind])
        assert sweep["episode_seeds"] == [1000, 1001]
        p = sweep["policies"]["mdn"]
        assert len(p["success"]) == len(SEVERITY_GRIDS[kind]) and 0 <= p["auc"] <= 1 and p["n_episodes"] == 2
        # each kind's usual single-sweep report, in its subfolder
        assert json.loads((out / kind / "robustness.json").read_text()) == sweep
        assert "| mdn (n=2) |" in (out / kind / "robustness.md").read_text()
        assert (out / kind / "robustness.png").is_file()
    assert result["kinds"]["dropout"]["policies"]["mdn"]["noise_keys"] == [OBS_STATE]
    assert result["kinds"]["action_delay"]["policies"]["mdn"]["noise_keys"] == [ACTION]
    controls = [result["kinds"][kind]["policies"]["mdn"]["episode_success"][0] for kind in result["noise_kinds"]]
    assert controls[0] == controls[1]  # severity 0: the same unperturbed episodes in both sweeps
    table = (out / "robustness.md").read_text()
    assert "| policy | dropout | action_delay |" in table and "| mdn (n=2) |" in table
    assert "[dropout/robustness.md](dropout/robustness.md)" in table


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--noise_kind=gauss,drift"], "noise_kind: expected one of ('gauss', 'bias', 'hold', 'delay', 'dropout'"),
        (["--noise_kind=hold", "--noise_scales=[0,1.5]"], "noise_scales[1]: expected a probability in [0, 1]"),
        (["--policy_arms=[a,b]"], "policy_arms: expected one arm per policy path (1), found 2: ['a', 'b']"),
        (["--noise_kind=camera_blur"], "noise_kind: expected one of ("),
    ],
)
def test_cli_rejects_bad_kinds_before_loading(tmp_path, flags, message, command):
    done = command("latentfb-robustness", "--policy_paths=[/nonexistent/pretrained_model]", "--env.type=fetch_push",
                   *flags, f"--output_dir={tmp_path}")  # fmt: skip
    assert done.failed and message in done.stderr
    assert not (tmp_path / "robustness.json").exists()


@pytest.mark.slow
def test_same_episode_seeds_at_every_scale(checkpoints, monkeypatch):
    calls = []
    real_rollout = rollouts.rollout

    def recording_rollout(**kwargs):
        noise = kwargs["env_preprocessor"].steps[-1]
        assert isinstance(noise, ObservationNoiseStep)
        calls.append((noise.scale, list(kwargs["seeds"])))
        return real_rollout(**kwargs)

    monkeypatch.setattr(rollouts, "rollout", recording_rollout)
    scales = [0.0, 0.1, 0.3]
    result = evaluate_robustness(
        [checkpoints["latentfb"]],
        FetchPushEnvConfig(),
        scales,
        n_episodes=3,
        batch_size=2,
        seed=7,
        progress=False,
    )
    padded = [[7, 8], [9, 10]]  # the last batch is padded with seed 10, whose episode is discarded
    assert calls == [(s, seeds) for s in scales for seeds in padded]
    assert result["episode_seeds"] == [7, 8, 9]
    assert [len(x) for x in result["policies"]["latentfb"]["episode_success"]] == [3, 3, 3]


def actions_of(monkeypatch, module, run) -> list[torch.Tensor]:
    """The action tensors of every rollout() call that `run()` makes through `module.rollout`."""
    actions, real_rollout = [], lerobot_eval.rollout

    def recording_rollout(**kwargs):
        data = real_rollout(**kwargs)
        actions.append(data[ACTION])
        return data

    monkeypatch.setattr(module, "rollout", recording_rollout)
    run()
    monkeypatch.undo()
    return actions


@pytest.mark.slow
def test_control_arm_is_exactly_lerobot_eval(checkpoints, monkeypatch):
    env_cfg, ckpt = FetchPushEnvConfig(), checkpoints["mdn"]

    def lerobot_eval_run():
        cfg = PreTrainedConfig.from_pretrained(ckpt)
        cfg.pretrained_path = ckpt
        policy = make_policy(cfg=cfg, env_cfg=env_cfg)
        pre, post = make_pre_post_processors(cfg, pretrained_path=str(ckpt))
        env_pre, env_post = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=cfg)
        env = make_env(env_cfg, n_envs=2)["fetch_push"][0]
        set_seed(1000)  # as eval_main does
        lerobot_eval.eval_policy(env, policy, env_pre, env_post, pre, post, n_episodes=4, start_seed=1000)
        env.close()

    def ours(scale: float):
        return lambda: evaluate_robustness([ckpt], env_cfg, [scale], n_episodes=4, batch_size=2, progress=False)

    reference = actions_of(monkeypatch, lerobot_eval, lerobot_eval_run)
    control = actions_of(monkeypatch, rollouts, ours(0.0))
    noisy = actions_of(monkeypatch, rollouts, ours(0.2))
    assert len(reference) == len(control) == 2
    assert all(torch.equal(a, b) for a, b in zip(reference, control, strict=True))
    assert not any(torch.allclose(a, b) for a, b in zip(reference, noisy, strict=True))


@pytest.mark.slow
def test_checkpoint_without_state_stats_is_an_error(checkpoints, tmp_path):
    ckpt = Path(shutil.copytree(checkpoints["latentfb"], tmp_path / "no_stats"))
    for state_file in ckpt.glob("policy_preprocessor_step_*_normalizer_processor.safetensors"):
        kept = {k: v for k, v in load_file(state_file).items() if not k.startswith(OBS_STATE)}
        save_file(kept, state_file)
    with pytest.raises(LatentFBError, match="normaliser stats\\['observation.state'\\]"):
        evaluate_robustness([ckpt], FetchPushEnvConfig(), [0.0, 0.1], n_episodes=2, progress=False)


@pytest.mark.slow
def test_policy_env_mismatch_names_the_keys(checkpoints):
    # use_gripper gives the env a 4-d action; the policy was trained on 3-d actions.
    with pytest.raises(LatentFBError, match="features \\['action'\\]"):
        evaluate_robustness([checkpoints["mdn"]], FetchPushEnvConfig(use_gripper=True), [0.0], progress=False)


@pytest.mark.parametrize(
    ("scales", "message"),
    [("[0,-0.1]", "noise_scales[1]: expected a finite number ≥ 0"), ("[0,abc]", "Couldn't parse 'abc'")],
)
def test_cli_rejects_bad_scales(tmp_path, scales, message, command):
    done = command("latentfb-robustness", "--policy_paths=[/nonexistent/pretrained_model]", "--env.type=fetch_push",
                   f"--noise_scales={scales}", f"--output_dir={tmp_path}")  # fmt: skip
    assert done.failed and message in done.stderr
    assert not (tmp_path / "robustness.json").exists()


def test_feature_check_names_missing_and_misshaped_keys():
    act = PreTrainedConfig.get_choice_class("act")(
        input_features={
            OBS_STATE: PolicyFeature(FeatureType.STATE, (28,)),
            OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (16,)),
        },
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (4,))},
    )
    with pytest.raises(LatentFBError, match="'act' features \\['action', 'observation.environment_state'\\]"):
        check_features("act", act, FetchPushEnvConfig())


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"noise_scales": [0.1, 0.0]}, "noise_scales"),
        ({"noise_scales": [0.0, "abc"]}, "noise_scales\\[1\\]"),
        ({"noise_scales": [0.0, -1.0]}, "noise_scales\\[1\\]"),
        ({"noise_scales": [0.0], "plant_noise_scale": -0.5}, "plant_noise_scale"),
        ({"noise_scales": [0.0], "n_episodes": 0}, "n_episodes"),
        ({"noise_scales": [0.0], "policy_names": ["a", "b"]}, "policy_names"),
        ({"noise_scales": [0.0], "seed": -1}, "seed"),
    ],
)
def test_bad_arguments_fail_before_any_loading(kwargs, key):
    with pytest.raises(LatentFBError, match=key):
        evaluate_robustness(["/nonexistent/pretrained_model"], FetchPushEnvConfig(), **kwargs)


def test_seed_batches_pad_the_last_batch():
    assert seed_batches([5, 6, 7], 2) == [([5, 6], 2), ([7, 8], 1)]
    assert seed_batches([5, 6], 2) == [([5, 6], 2)]


def test_success_counts_up_to_the_first_done_only():
    done = torch.tensor([[0, 1, 1, 1], [0, 0, 0, 1], [0, 0, 1, 1]]).bool()
    success = torch.tensor([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1]]).bool()  # row 2: only after its done
    assert episode_successes(success, done) == [True, False, False]


@pytest.mark.slow
def test_select_keeps_the_best_checkpoint_of_every_run(checkpoints, tmp_path, command):
    """latentfb-select on the two lerobot-train output dirs: every checkpoint runs the same episodes, the best AUC's
    checkpoint is copied to best_model (loadable), and the report tells the user to evaluate it on other seeds."""
    runs = [checkpoints[head].parents[2] for head in HEADS]  # <output_dir>/checkpoints/last/pretrained_model
    out = tmp_path / "select"
    done = command("latentfb-select", f"--policy_paths=[{runs[0]},{runs[1]}]", "--env.type=fetch_push",
                   "--noise_scales=[0,0.2]", "--n_episodes=3", "--batch_size=3", f"--output_dir={out}")  # fmt: skip
    assert not done.failed, done.stderr[-3000:]
    result = json.loads((out / "selection.json").read_text())
    selection = result["selection"]
    assert result["episode_seeds"] == [100_000, 100_001, 100_002]  # tuning episodes apart from lerobot-eval's 1000
    assert [c["name"] for c in selection["candidates"]] == [f"{head}_step2" for head in HEADS]
    assert [c["path"] for c in selection["candidates"]] == [str(r / "checkpoints" / "000002" / "pretrained_model")
                                                             for r in runs]  # fmt: skip
    scores = [result["policies"][c["name"]]["auc"] for c in selection["candidates"]]
    assert [c["score"] for c in selection["candidates"]] == scores and selection["criterion"] == "auc"
    pick = selection["candidates"][int(np.argmax(scores))]
    assert selection["chosen"] == pick["name"] and selection["best_model"] == str(out / "best_model")
    weights = "model.safetensors"
    assert (out / "best_model" / weights).read_bytes() == (Path(pick["path"]) / weights).read_bytes()
    assert PreTrainedConfig.from_pretrained(out / "best_model").type == "latentfb"
    table = (out / "selection.md").read_text()
    assert f"| {pick['run']} | 2 | **{100 * pick['score']:.1f}** (chosen) |" in table
    assert f"lerobot-eval --policy.path={out / 'best_model'} --env.type=fetch_push --seed=100003" in table
    assert "| policy | σ=0 | σ=0.2 | AUC |" in table  # the sweep it was chosen on
    assert (out / "selection.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

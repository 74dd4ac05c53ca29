"""The segmentation benchmark: the `switching` env against the demos it must reproduce (fast), the report's targets on
hand-built scores (fast), and the tiny preset end to end through latentfb-bench with its re-render (slow)."""

import copy
import json

import numpy as np
import pytest
from lerobot.envs import make_env
from lerobot.envs.configs import EnvConfig

from lerobot_latentfb.benchmarks import segmentation
from lerobot_latentfb.datasets import switching_family as sf
from lerobot_latentfb.envs.switching import SwitchingEnv, SwitchingEnvConfig
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.reports.segmentation_report import arm_targets, targets
from lerobot_latentfb.scripts.bench import main


@pytest.fixture(scope="module")
def members(tmp_path_factory) -> dict[str, tuple[sf.SystemSpec, str]]:
    """The tiny family written once: observed state and the nonlinear map."""
    out = {}
    for spec in sf.family("tiny"):
        root = tmp_path_factory.mktemp("switching") / spec.name
        sf.write_system(spec, root, f"local/{spec.name}")
        out[spec.observed] = (spec, str(root))
    return out


@pytest.mark.parametrize("observed", sf.OBSERVED)
def test_env_replays_the_demos_with_their_truth(members, observed):
    spec, root = members[observed]
    system = sf.make_system(spec)
    env = SwitchingEnv(root)
    assert env._max_episode_steps == spec.steps and env.task == f"reach the {spec.n_skills} goals in turn"
    for demo in sf.episodes(spec, system):
        env.reset(seed=0)
        env.x = demo["state"][0].copy()  # the demo's start; the plant and the rule must do the rest
        observations, skills, states = [env.observe(env.x)], [], []
        for u in demo["action"].astype(np.float32):  # as the dataset stores them
            states.append(env.x.copy())
            skills.append(env.true_skill(env.x))
            obs, reward, terminated, truncated, info = env.step(u)
            observations.append(obs["agent_pos"])
            assert info["true_skill"] == env.true_skill(info["true_state"])
        np.testing.assert_allclose(states, demo["state"], atol=1e-5)  # float32 actions: one rounding apart
        np.testing.assert_array_equal(skills, demo["skill"])
        np.testing.assert_allclose(observations[:-1], system.observe(demo["state"]), atol=1e-4)
        assert truncated and not terminated and info["is_success"]  # every demo ends in the last skill's slab


def test_env_resets_in_the_start_region_and_through_lerobot(members):
    spec, root = members["nonlinear"]
    env = SwitchingEnv(root)
    starts = [env.reset(seed=s) for s in range(20)]
    assert all(info["true_skill"] == 0 and not info["is_success"] for _, info in starts)  # every start is in slab 0
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(again["agent_pos"], starts[3][0]["agent_pos"])  # the seed decides the start
    assert starts[3][0]["agent_pos"].shape == (sf.OBS_FACTOR * spec.state_dim,)
    cfg = EnvConfig.get_choice_class("switching")(system=root)
    assert isinstance(cfg, SwitchingEnvConfig) and cfg.features["agent_pos"].shape == (sf.OBS_FACTOR * spec.state_dim,)
    assert cfg.fps == sf.FPS and cfg.features["action"].shape == (spec.state_dim,)
    envs = make_env(cfg, n_envs=2)
    obs, _ = envs["switching"][0].reset(seed=[5, 6])
    assert obs["agent_pos"].shape == (2, sf.OBS_FACTOR * spec.state_dim)
    envs["switching"][0].close()


def test_env_bad_input_names_the_key(members, tmp_path):
    with pytest.raises(LatentFBError, match=r"env\.system: expected a switching-family dataset root .*Fix: pass"):
        SwitchingEnvConfig(system=str(tmp_path))
    with pytest.raises(LatentFBError, match=r"env\.system: expected .*found None"):
        SwitchingEnvConfig()
    spec, root = members["state"]
    env = SwitchingEnv(root)
    env.reset(seed=0)
    with pytest.raises(LatentFBError, match=rf"action: expected a finite displacement of shape \({spec.state_dim},\)"):
        env.step(np.zeros(spec.state_dim + 1, dtype=np.float32))
    with pytest.raises(LatentFBError, match=r"action: .*finite: False"):
        env.step(np.full(spec.state_dim, np.nan, dtype=np.float32))


def scores(ari: float, gap: int, goal: float) -> dict:
    return {"posterior": {"ari": ari, "skills_used_gap": gap}, "goals": {"mean": goal}}


def test_targets_met_not_met_and_capped():
    # two members (one with 2 skills), two seeds per head: LatentFB at ARI 0.95 / 0.96, MDN 0.5 / 0.55
    members = {"two": {"spec": {"n_skills": 2}}, "four": {"spec": {"n_skills": 4}}}
    result = {"heads": ["latentfb", "mdn"], "members": members, "results": {}, "training": {}}
    for m in members:
        result["results"][m] = {"latentfb_s0": scores(0.95, 0, 0.05), "latentfb_s1": scores(0.96, 1, 0.06),
                                "mdn_s0": scores(0.5, 2, 0.0), "mdn_s1": scores(0.55, 3, 0.0)}  # fmt: skip
        result["training"][m] = {r: {"plateau_step": 1000} for r in result["results"][m]}
    lines = arm_targets(result, "latentfb", list(members))
    assert len(lines) == 5 and all(line.endswith("→ met") for line in lines[:4]), lines
    assert lines[4].endswith("exactly (skills used = true count) in 2 of 4 models (members × seeds)")  # gaps 0, 1
    worse = copy.deepcopy(result)
    worse["results"]["four"]["latentfb_s1"] = scores(0.6, 3, 0.5)
    lines = arm_targets(worse, "latentfb", list(members))
    assert lines[1].endswith("→ met")  # the 2-skill member is untouched
    assert [line.endswith("→ NOT met") for line in lines[:4]] == [True, False, True, True], lines
    capped = copy.deepcopy(result)
    capped["training"]["two"]["mdn_s1"]["plateau_step"] = None
    lines = arm_targets(capped, "latentfb", list(members))
    assert lines[0].endswith("(1 models, e.g. two/mdn_s1): no verdict") and lines[1].endswith("→ met")
    # every LatentFB arm gets its own block of targets, each read from its own models
    pruned = copy.deepcopy(worse)
    pruned["arms"] = {"latentfb": {"head": "latentfb", "settings": {}}, "mdn": {"head": "mdn", "settings": {}},
                      "latentfb_pruned": {"head": "latentfb", "settings": {"skill_prune_mass": 0.05}}}  # fmt: skip
    pruned["heads"] = list(pruned["arms"])
    for m in members:
        pruned["results"][m].update({f"latentfb_pruned_s{t}": result["results"][m][f"latentfb_s{t}"] for t in (0, 1)})
        pruned["training"][m].update({f"latentfb_pruned_s{t}": {"plateau_step": 1000} for t in (0, 1)})
    lines = targets(pruned, list(members))
    blocks = [i for i, line in enumerate(lines) if line.startswith("**")]
    assert [lines[i] for i in blocks] == ["**LatentFB** (settings shipped):",
                                          "**LatentFB pruned** (settings {'skill_prune_mass': 0.05}):"]  # fmt: skip
    assert lines[blocks[0] + 2].endswith("NOT met") and lines[blocks[1] + 2].endswith("→ met")  # the ARI margins


@pytest.mark.slow
def test_tiny_segmentation_preset_through_the_command(tmp_path, capsys):
    out, work = tmp_path / "out", tmp_path / "work"
    args = ["--benchmark=segmentation", "--preset=tiny", f"--output_dir={out}", f"--work_dir={work}"]
    main(args)
    result = json.loads((out / "results.json").read_text())
    preset = segmentation.PRESETS["tiny"]
    assert set(result["members"]) == {s.name for s in preset.members}
    for name, member in result["members"].items():
        spec = next(s for s in preset.members if s.name == name)
        assert member["split"] == {"train": list(range(preset.n_train)),
                                   "held_out": list(range(preset.n_train, spec.n_episodes))}  # fmt: skip
        assert set(result["results"][name]) == {f"{a}_s{s}" for a in segmentation.ARMS for s in preset.seeds}
        for run, s in result["results"][name].items():
            assert s["posterior"]["frames"] == spec.steps * (spec.n_episodes - preset.n_train)
            assert s["closed_loop"]["frames"] == spec.steps * preset.closed_loop_episodes
            assert -1 <= s["posterior"]["ari"] <= 1 and 0 <= s["closed_loop"]["nmi"] <= 1
            assert (s["goals"] is not None) == run.startswith("latentfb_")  # goals and a decoder: latentfb only
        # the tiny cap (10 steps) ends inside the pruning warm-up: every model keeps its C skills
        assert {s["skills_alive"] for s in result["results"][name].values()} == {preset.n_skills}
        obs_dim = len(member["observed_goals"][0])
        assert all(len(g) == obs_dim for g in result["results"][name]["latentfb_s0"]["goals"]["decoded"])
    assert set(result["figure"]["runs"]) == set(segmentation.FIGURE_RUNS)
    md = (out / "RESULTS.md").read_text()
    for section in ("## Heads over the family", "## Goals (each computed from the per-model scores)", "## Per member",
                    "## Training"):  # fmt: skip
        assert section in md
    latentfb_arms = [a for a, (head, _) in segmentation.ARMS.items() if head == "latentfb"]
    # the tiny cap stops every model: no verdict anywhere (4 targets an arm, and each option against shipped LatentFB)
    assert md.count("no verdict") == 4 * len(latentfb_arms) + len(latentfb_arms) - 1
    assert (out / "segmentation.png").is_file() and "read from an earlier run" not in md
    main([*args, "--report_only=true"])  # re-rendered from results.json alone: the same tables
    again = (out / "RESULTS.md").read_text()
    assert "re-rendered from results.json" in again
    assert [line for line in again.splitlines() if line.startswith("|")] == [
        line for line in md.splitlines() if line.startswith("|")
    ]
    capsys.readouterr()

"""The peers benchmark (latentfb vs ACT vs Diffusion, issue 20 §3) through `latentfb-bench` on its tiny preset: every
policy trained on the same split-state demos, evaluated on the same episodes, compared at the training-seed level."""

import json

import pytest

from lerobot_latentfb.benchmarks import peers
from lerobot_latentfb.scripts.bench import main


@pytest.mark.slow
def test_tiny_peers_preset_through_the_command(tmp_path):
    out, work = tmp_path / "out", tmp_path / "work"
    args = ["--benchmark=peers", "--preset=tiny", f"--output_dir={out}", f"--work_dir={work}"]
    main(args)
    result = json.loads((out / "results.json").read_text())
    preset = peers.PRESETS["tiny"]
    assert result["seeds_done"] == [0, 1] and set(result["policies"]) == {"latentfb", "act", "diffusion"}
    assert {result["policies"][p]["type"] for p in result["policies"]} == {"latentfb", "act", "diffusion"}
    assert all(c["parameters"] > 0 and c["select_action_ms"]["mean"] > 0 for c in result["policies"].values())
    robust = result["robustness"]
    assert robust["noise_kinds"] == ["gauss", "bias"]
    for kind in robust["noise_kinds"]:
        sweep = robust["kinds"][kind]
        assert set(sweep["policies"]) == {f"{p}_s{s}" for p in preset.policies for s in (0, 1)} | {"expert"}
        assert {len(p["episode_success"][0]) for p in sweep["policies"].values()} == {preset.n_episodes}
        c = robust["arm_comparisons"][kind]
        assert c["reference"] == "latentfb" and set(c["comparisons"]) == {"act", "diffusion", "expert"}
        assert c["arms"]["act"]["n_training_seeds"] == 2 and c["arms"]["expert"]["fixed"]
    # a policy's observation.state and environment_state are both perturbed; the expert reads and gets both too
    gauss = robust["kinds"]["gauss"]["policies"]
    assert gauss["act_s0"]["noise_keys"] == ["observation.environment_state", "observation.state"]
    assert all(t["plateau_step"] is None for t in result["training"].values())  # the tiny cap stops every model
    # each peer's execution is tuned on seed 0's model and the tuning episodes; every seed is evaluated with the pick
    tuning = result["execution"]
    assert tuning["tuning_seed"] == 100_000 and set(tuning["chosen"]) == {"act", "diffusion"}
    for name, chosen in tuning["chosen"].items():
        candidates = preset.policies[name].execution
        assert chosen["chosen"] in candidates and set(chosen["rule"]) == set(candidates)
        for label in candidates:
            assert (work / "tiny" / "tuning" / f"{name}.{label}.json").is_file()
        settings = dict(candidates[chosen["chosen"]])
        for seed in (0, 1):
            model = f"{name}_s{seed}"
            evaluated = json.loads(
                (work / "tiny" / "variants" / f"{model}.{chosen['chosen']}" / "config.json").read_text()
            )
            assert {k: evaluated[k] for k in settings} == settings
            assert gauss[model]["path"].endswith(f"{model}.{chosen['chosen']}")
    md = (out / "RESULTS.md").read_text()
    targets = [line for line in md.splitlines() if line.startswith("- ") and "→" in line]
    assert "## Execution, tuned" in md and "| act | chunk | n_action_steps=4 |" in md
    assert len(targets) == 6 and "## Arms at the training-seed level" in md  # 2 kinds × 2 peers, σ=0, latency
    assert sum(line.endswith("no verdict") for line in targets) == 5  # the tiny cap stops every model
    assert "| act | act |" in md and (out / "robustness_kinds.png").is_file()
    main([*args, "--report_only=true"])  # re-rendered from results.json alone: the same tables
    assert (out / "RESULTS.md").read_text().split("## Policies")[1] == md.split("## Policies")[1]


def test_a_policy_s_own_step_cap_replaces_the_preset_s(tmp_path):
    preset = peers.PRESETS["default"]
    jobs = peers.train_jobs(preset, tmp_path, tmp_path / "dart", {"train": [0, 1], "held_out": [2]})
    assert {n: j.plateau.max_steps for n, j in jobs.items() if n.endswith("_s0")} == {
        "latentfb_s0": preset.policies["latentfb"].max_steps, "act_s0": preset.plateau.max_steps,
        "diffusion_s0": preset.plateau.max_steps}  # fmt: skip
    assert preset.policies["latentfb"].max_steps != preset.plateau.max_steps
    assert {j.plateau.patience for j in jobs.values()} == {preset.plateau.patience}  # only the cap differs

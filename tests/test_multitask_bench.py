"""latentfb-bench --benchmark=multitask: the MetaWorld multi-task pipeline end to end at its tiny preset."""

import json
from dataclasses import replace

import numpy as np
import pytest

from lerobot_latentfb.benchmarks.jobs import reusable, same_config
from lerobot_latentfb.benchmarks.multitask import HEADS, PRESETS, train_job, trained_models
from lerobot_latentfb.scripts.bench import main


def test_image_seeds_adds_bc_seeds_to_the_image_variants_models():
    """Issue 17 §3's baseline trains BC on 3 seeds and the old recon_cameras default; its other models are the image
    preset's (shared cache)."""
    image, seeds = trained_models(PRESETS["image"]), trained_models(PRESETS["image_seeds"])
    assert [m for m in seeds if m[1] == "bc"] == [("BC", "bc", s) for s in (0, 1, 2)]
    assert [m for m in seeds if m[0] == "LatentFB-camera-recon"] == [
        ("LatentFB-camera-recon", "latentfb", s) for s in (0, 1, 2)
    ]
    assert [m for m in seeds if m[0] != "LatentFB-camera-recon" and (m[1] != "bc" or m[2] == 0)] == image
    added = ("reference_seeds", "variants", "rows", "plateau")  # the variants run the trained models again
    assert {k: v for k, v in vars(PRESETS["image_seeds"]).items() if k not in added} == {
        k: v for k, v in vars(PRESETS["image"]).items() if k not in added
    }
    assert PRESETS["image_seeds"].plateau == replace(PRESETS["image"].plateau, max_steps=40000)
    assert PRESETS["image_seeds"].variants == (("LatentFB-mean-z", "LatentFB", (("sample_latent", False),)),)


@pytest.mark.slow
def test_tiny_multitask_preset_through_the_command(tmp_path, capsys):
    out, work = tmp_path / "out", tmp_path / "work"
    args = ["--benchmark=multitask", "--preset=tiny", f"--output_dir={out}", f"--work_dir={work}"]
    main(args)
    result = json.loads((out / "results.json").read_text())
    preset = PRESETS["tiny"]
    assert result["tasks"] == preset.tasks.split(",")  # MetaWorld names, not the vector-env labels
    for label in [*HEADS, "LatentFB-mean-z"]:  # [seed][task][σ][episode]: every row on the same episodes
        assert np.array(result["success"][label]).shape == (1, 2, len(preset.scales), preset.episodes)
    # the variant runs LatentFB's weights on z = μ(o): its own config, the trained model's files
    variant = work / "reach-v3+button-press-topdown-v3_2x1" / "variants" / "LatentFB-mean-z_s0"
    assert json.loads((variant / "config.json").read_text())["sample_latent"] is False
    assert (variant / "model.safetensors").resolve().parent.parent.name == "LatentFB_s0"
    skill_models = {f"{label}_s0" for label, head in HEADS.items() if head != "bc"}
    assert set(result["skills"]) == skill_models
    # Table IV: every model's held-out action error by source; BC has one deterministic action, so no skill sources
    assert set(result["action_error"]) == set(result["training"])
    assert set(result["action_error"]["BC_s0"]) == {"executed"}
    for name in skill_models:
        e = result["action_error"][name]
        assert e["nearest_skill"] <= e["mean_latent"] and 0.0 <= e["switch_agreement"] <= 1.0
    # the task table is the dataset's: the checkpoints were conditioned on both task strings
    ckpt = work / "reach-v3+button-press-topdown-v3_2x1" / "train_runs" / "LatentFB_s0" / "pretrained_model"
    assert len(json.loads((ckpt / "config.json").read_text())["task_names"]) == 2
    md = (out / "RESULTS.md").read_text()
    sections = ("## Table I", "## Table II", "## Paired comparisons with MDN", "## Table III", "## Table IV")
    for section in (*sections, "## Table V", "## Execution variants against their trained row", "## Goals"):
        assert section in md
    assert (out / "skill_usage.png").is_file() and (out / "curves.png").is_file()
    # Table V reads each model's learning curve: its training log, with LatentFB's ELBO terms
    assert result["curves"]["LatentFB_s0"][-1]["step"] == result["training"]["LatentFB_s0"]["steps"]
    assert "recon" in result["curves"]["LatentFB_s0"][0] and "recon" not in result["curves"]["MDN_s0"][0]
    main([*args, "--report_only=true"])  # re-rendered from results.json alone
    assert "re-rendered from results.json" in (out / "RESULTS.md").read_text()
    assert result["reused"] == {"trained": [], "evaluated": []} and "earlier run" not in md
    main(args)  # a rerun trains and evaluates nothing again, and says so
    again = json.loads((out / "results.json").read_text())
    assert again["success"] == result["success"] and again["reused"]["trained"] == list(result["training"])
    assert "LatentFB-mean-z_s0" in again["reused"]["evaluated"]
    assert "read from an earlier run of this command" in (out / "RESULTS.md").read_text()
    # a model trained under another default of a field its job does not name is a different model: not reused
    data = work / "reach-v3+button-press-topdown-v3_2x1"
    job = train_job("LatentFB", 0, data / "train", data / "val", preset, data / "train_runs" / "LatentFB_s0")
    assert "recon_cameras" not in job.settings and same_config(job) and reusable(job)
    saved = json.loads((job.checkpoint / "config.json").read_text())
    (job.checkpoint / "config.json").write_text(json.dumps({**saved, "recon_cameras": not saved["recon_cameras"]}))
    assert not same_config(job) and not reusable(job)
    # and one saved before a field existed counts as the value it was trained with (PRE_FIELD_VALUES): recon_cameras
    # was true then, today's default is false, so it is trained again; the gradient clip was LeRobot's 10, as today
    (job.checkpoint / "config.json").write_text(json.dumps({k: v for k, v in saved.items() if k != "recon_cameras"}))
    assert not same_config(job) and not reusable(job)
    older = {k: v for k, v in saved.items() if k != "optimizer_grad_clip_norm"}
    (job.checkpoint / "config.json").write_text(json.dumps(older))
    assert same_config(job) and reusable(job)
    (job.checkpoint / "config.json").write_text(json.dumps({k: v for k, v in saved.items() if k != "latent_dim"}))
    assert not same_config(job)  # a field missing from that table: which value it had is not known
    # the switcher options added later were off (PRE_FIELD_VALUES); the switch-miss warning never changes weights
    new_fields = ("switcher_hidden_dims", "switcher_balance", "switch_miss_warning")
    (job.checkpoint / "config.json").write_text(json.dumps({k: v for k, v in saved.items() if k not in new_fields}))
    assert same_config(job) and reusable(job)
    (job.checkpoint / "config.json").write_text(json.dumps({**saved, "switch_miss_warning": 0.5}))
    assert same_config(job)
    (job.checkpoint / "config.json").write_text(json.dumps({**saved, "switcher_balance": 0.5}))
    assert not same_config(job)
    capsys.readouterr()


@pytest.mark.slow
def test_tiny_image_preset_trains_camera_policies_and_perturbs_the_camera(tmp_path, capsys):
    out, work = tmp_path / "out", tmp_path / "work"
    main(["--benchmark=multitask", "--preset=tiny_image", f"--output_dir={out}", f"--work_dir={work}"])
    result = json.loads((out / "results.json").read_text())
    assert result["settings"]["model"]["vision_backbone"] == "small_cnn"
    ckpt = work / "reach-v3+button-press-topdown-v3_2x1_cam16_agent_pos" / "train_runs" / "MDN_s0" / "pretrained_model"
    features = json.loads((ckpt / "config.json").read_text())["input_features"]
    assert features["observation.image"]["shape"] == [3, 16, 16] and features["observation.state"]["shape"] == [4]
    md = (out / "RESULTS.md").read_text()
    assert "16² camera + 4-d agent_pos" in md and "Gaussian on observation.image" in md
    # issue 17 §3's camera targets against BC: with one training seed per head they cannot be met
    for target in ("LatentFB success at σ=0 ≥ BC − 5 points", "LatentFB AUC ≥ BC's"):
        line = next(line for line in md.splitlines() if line.startswith(f"- {target}"))
        assert "(1 training seed(s): this goal needs ≥ 3 per head)" in line and "→ met" not in line, line
    capsys.readouterr()


@pytest.mark.slow
def test_a_tuning_preset_trains_its_rows_on_the_tuning_episodes_and_states_the_decision(tmp_path, capsys):
    out, work = tmp_path / "out", tmp_path / "work"
    main(["--benchmark=multitask", "--preset=tiny_recon", f"--output_dir={out}", f"--work_dir={work}"])
    result = json.loads((out / "results.json").read_text())
    assert result["decides"] and set(result["success"]) == {"LatentFB-camera-recon", "LatentFB-state-recon"}
    data = work / "reach-v3+button-press-topdown-v3_2x1_cam16_agent_pos"
    config = json.loads(
        (data / "train_runs" / "LatentFB-state-recon_s1" / "pretrained_model" / "config.json").read_text()
    )
    assert config["recon_cameras"] is False
    assert {f.name.split("_s")[0] for f in (data / "eval" / "400000_2x0.0-0.2").iterdir()} == set(result["success"])
    md = (out / "RESULTS.md").read_text()
    prefix = "- LatentFB-state-recon − LatentFB-camera-recon: AUC"
    line = next(line for line in md.splitlines() if line.startswith(prefix))
    assert "no verdict" in line  # the tiny models stop at their 10-step cap
    assert "## Goals" not in md and "## Paired comparisons with LatentFB-camera-recon" in md
    capsys.readouterr()

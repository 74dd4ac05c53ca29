"""latentfb-bench's registry: every benchmark through the one command, imported when asked for; bad names error."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_latentfb.benchmarks import BENCHMARKS, get_benchmark
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.provenance import changes_since
from lerobot_latentfb.scripts.bench import BenchConfig, main, run


def test_registry_presets_and_default_folders():
    assert set(BENCHMARKS) >= {"fetchpush", "skills", "writing", "multitask", "lasa", "latency", "soak"}
    for name in BENCHMARKS:
        benchmark = get_benchmark(name)
        assert benchmark.default_preset in benchmark.presets, name
    assert get_benchmark("fetchpush").output_dir("quick") == Path("benchmarks/fetchpush/quick")
    assert get_benchmark("fetchpush").results_file("study") == "study.json"
    for name in ("skills", "writing"):  # the committed results are the default preset's
        assert get_benchmark(name).output_dir("default") == Path("benchmarks") / name
        assert {"default", "tiny"} <= set(get_benchmark(name).presets)


def test_unknown_benchmark_or_preset_lists_the_known_ones(capsys):
    known = r"\['coverage', 'fetchpush', 'lasa', 'latency', 'multitask', 'peers', 'segmentation', 'skills', 'soak'"
    with pytest.raises(LatentFBError, match=r"benchmark: expected one of " + known):
        run(BenchConfig(benchmark="nope"))
    with pytest.raises(LatentFBError, match=r"preset: expected one of \['default', 'tiny'\] for --benchmark=skills"):
        run(BenchConfig(benchmark="skills", preset="quick"))
    with pytest.raises(SystemExit, match="error: preset: .*'study_tiny'.*Fix: pass --preset=quick"):
        main(["--preset=nope"])


def test_the_command_imports_only_the_benchmark_it_runs():
    # The registry is lazy: parsing the command and fetching one benchmark leaves the others (and their
    # dependencies: MetaWorld, Diffusion, the report writers of other benchmarks) unimported.
    code = ("import sys; from lerobot_latentfb.scripts import bench; from lerobot_latentfb.benchmarks import "
            "get_benchmark; get_benchmark('soak'); print(sorted(m for m in sys.modules if m.startswith("
            "'lerobot_latentfb.benchmarks.')))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    loaded = {m.rsplit(".", 1)[1] for m in eval(out.stdout)}
    assert "soak" in loaded and not loaded & {"fetchpush", "multitask", "writing", "skills", "latency", "study"}


@pytest.mark.parametrize("name", ["skills", "writing"])
def test_tiny_preset_through_the_command_and_report_only(name, tmp_path, capsys):
    out, work = tmp_path / "out", tmp_path / "work"
    args = [f"--benchmark={name}", "--preset=tiny", f"--output_dir={out}", f"--work_dir={work}"]
    main(args)
    result = json.loads((out / "results.json").read_text())
    assert result["benchmark"] == name and result["preset"] == "tiny"
    assert {"command", "commit", "machine", "wall_seconds"} <= set(result)  # the shared provenance
    md = (out / "RESULTS.md").read_text()
    assert md.count("- command: `") == 1 and "- commit: " in md and "wall time: " in md and "- machine: " in md
    if name == "skills":
        assert set(result["results"]) == {"MDN(20)", "LatentFB(20)"}
    else:
        assert set(result["results"]) == set(result["preset_config"]["letters"]) and (out / "results.png").is_file()
        arms = {"MDN", "LatentFB", "LatentFB-P (1 frame)", "LatentFB-PI (1 frame)"}
        assert all(set(r["policies"]) == arms for r in result["results"].values())
        assert "## The latent PI controller vs the P law" in md and "- goal, plant noise σ=1: PI's" in md
    # Re-render from results.json: the same tables, a line saying so, nothing run.
    main([*args, "--report_only=true"])
    again = (out / "RESULTS.md").read_text()
    assert "re-rendered from results.json" in again
    assert [line for line in again.splitlines() if line.startswith("|")] == [
        line for line in md.splitlines() if line.startswith("|")
    ]
    capsys.readouterr()


def test_a_re_render_says_whether_the_code_changed_since_the_numbers():
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    first = subprocess.run(["git", "rev-list", "--max-parents=0", "HEAD"], capture_output=True, text=True)
    assert changes_since(head, ("tests",)).startswith(f"tests/ unchanged since {head}")
    older = changes_since(first.stdout.split()[0][:7], ("lerobot_latentfb",))
    assert re.match(r"lerobot_latentfb/ changed in \d+ commits since \w+, where these numbers were computed", older)
    assert "not in this repository's history" in changes_since("0000000")
    assert "not recorded" in changes_since(None)


def test_the_writing_pi_seeds_pipeline_compares_p_and_pi_at_the_seed_level(tmp_path, capsys):
    # pi_tiny is pi_seeds' pipeline in seconds: the P / PI pair only, two training seeds each, every model to its
    # held-out plateau on letters of another generator seed, a seeds × letters interval of PI − P per score.
    out, work = tmp_path / "out", tmp_path / "work"
    args = ["--benchmark=writing", "--preset=pi_tiny", f"--output_dir={out}", f"--work_dir={work}"]
    main(args)
    result = json.loads((out / "results.json").read_text())
    names = {f"{arm} s{seed}" for arm in ("LatentFB-P (1 frame)", "LatentFB-PI (1 frame)") for seed in (0, 1)}
    assert set(result["policy_of"]) == names == set(result["training"])
    assert all(set(r["policies"]) == names for r in result["results"].values())
    # the seeds are real training seeds: two models of one arm differ
    first = result["results"]["a"]["policies"]
    assert (
        first["LatentFB-PI (1 frame) s0"]["plant"]["frechet_final"]
        != first["LatentFB-PI (1 frame) s1"]["plant"]["frechet_final"]
    )
    assert all(t["steps"] <= 10 for t in result["training"].values())  # pi_tiny's plateau cap
    md = (out / "RESULTS.md").read_text()
    assert "## PI − P at the training-seed level" in md and (out / "results.png").is_file()
    assert (
        md.count("- PI's last-step Fréchet") == 2 and "a model stopped at the step cap" in md
    )  # tiny: the 10-step cap
    assert "## Task completion" not in md  # not the four-policy report
    main([*args, "--report_only=true"])
    assert [line for line in (out / "RESULTS.md").read_text().splitlines() if line.startswith("|")] == [
        line for line in md.splitlines() if line.startswith("|")
    ]
    capsys.readouterr()

"""latentfb-bench --benchmark=latency|soak: tiny presets through the command, re-rendering from the JSON, the
committed soak.json still renders, the missing-diffusers error, and the old scripts naming the command."""

import importlib.util
import json
import shutil
from pathlib import Path

import pytest

from lerobot_latentfb.benchmarks import get_benchmark
from lerobot_latentfb.benchmarks import latency as latency_bench
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.scripts.bench import main

ROOT = Path(__file__).parents[1]


def table(md: str) -> list[str]:
    return [line for line in md.splitlines() if line.startswith("|")]


def test_registry_defaults():
    for name, results in (("latency", "latency.json"), ("soak", "soak.json")):
        benchmark = get_benchmark(name)
        assert {"default", "tiny"} <= set(benchmark.presets) and benchmark.default_preset == "default"
        assert benchmark.output_dir("default") == Path("benchmarks") and benchmark.results_file("default") == results
    assert latency_bench.PRESETS["default"].calls == 2000 and get_benchmark("soak").presets["default"].steps == 10_000


@pytest.mark.skipif(importlib.util.find_spec("diffusers") is None, reason="the bench extra (diffusers)")
def test_latency_tiny_through_the_command_and_report_only(tmp_path, capsys):
    args = ["--benchmark=latency", "--preset=tiny", f"--output_dir={tmp_path}"]
    main(args)
    result = json.loads((tmp_path / "latency.json").read_text())
    assert result["benchmark"] == "latency" and {"command", "commit", "machine", "wall_seconds"} <= set(result)
    policies = {r["policy"] for r in result["rows"]}
    assert {f"latentfb head={h}" for h in latency_bench.HEADS} | {latency_bench.PI_ROW} <= policies
    assert {"Diffusion (LeRobot defaults)", "ACT (LeRobot defaults)", *result["camera_rows"]} <= policies
    assert len(result["camera_rows"]) == 3
    assert set(result["training_steps_per_s"]) == {*latency_bench.HEADS, latency_bench.PI_ROW}
    md = (tmp_path / "latency.md").read_text()
    assert md.count("- command: `") == 1 and "camera select_action p99 ≤ 10 ms, latentfb 96² camera" in md
    assert "- latentfb controller=pi select_action p99 ≤ 0.5 ms: " in md
    main([*args, "--report_only=true"])
    again = (tmp_path / "latency.md").read_text()
    assert "re-rendered from latency.json" in again and table(again) == table(md)
    capsys.readouterr()


def test_latency_without_diffusers_names_the_bench_extra(monkeypatch, tmp_path):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "diffusers" else real(name, *a))
    with pytest.raises(LatentFBError, match=r'diffusers: .*Fix: pip install -e "\.\[bench\]"'):
        latency_bench.run("tiny", tmp_path, tmp_path, "test", "local")
    assert not (tmp_path / "latency.json").exists()


def test_soak_tiny_through_the_command_and_report_only(tmp_path, capsys):
    out, work = tmp_path / "out", tmp_path / "work"
    args = ["--benchmark=soak", "--preset=tiny", f"--output_dir={out}", f"--work_dir={work}"]
    main(args)
    result = json.loads((out / "soak.json").read_text())
    assert result["benchmark"] == "soak" and result["steps"] == 4
    assert set(result["results"]) == {f"{h}/{d}" for h in ("latentfb", "mdn_fb", "mdn", "bc")
                                      for d in ("fetchpush", "adversarial")}  # fmt: skip
    assert all(r["non_finite_parameters"] == [] and r["loss_error"] is None for r in result["results"].values())
    assert list(work.iterdir()) == []  # datasets and checkpoints were temporary
    md = (out / "soak.md").read_text()
    assert "- **non-finite events in total: 0**" in md and md.count("- command: `") == 1
    main([*args, "--report_only=true"])
    again = (out / "soak.md").read_text()
    assert "re-rendered from soak.json" in again and table(again) == table(md)
    capsys.readouterr()


def test_committed_soak_json_still_renders(tmp_path, capsys):
    """benchmarks/soak.json was written by the old script: the module renders it to the committed table."""
    shutil.copy(ROOT / "benchmarks" / "soak.json", tmp_path / "soak.json")
    main(["--benchmark=soak", "--report_only=true", f"--output_dir={tmp_path}"])
    assert table((tmp_path / "soak.md").read_text()) == table((ROOT / "benchmarks" / "soak.md").read_text())
    capsys.readouterr()

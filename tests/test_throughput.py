"""`latentfb-bench --benchmark=throughput`: the evaluation profile and the training rates end to end on their tiny
presets, every bucket's entry points found in the profile (a renamed function would silently read 0), and the
report's reading of the shares."""

import json
from pathlib import Path

import pytest

from lerobot_latentfb.benchmarks.throughput import BUCKETS, POLICY_THRESHOLD, PRESETS, write_report
from lerobot_latentfb.scripts.bench import main


def test_the_tiny_eval_profile_splits_a_real_sweeps_cpu_time_into_buckets(tmp_path, capsys):
    main(["--benchmark=throughput", "--preset=eval_profile_tiny", f"--output_dir={tmp_path}"])
    result = json.loads((tmp_path / "results.json").read_text())
    buckets, total = result["buckets"], result["cpu_seconds"]
    assert list(buckets) == [*BUCKETS, "the rest"]
    # every named bucket's entry points ran (a real sweep steps, resets, acts and perturbs), and they do not overlap
    assert all(buckets[name] > 0 for name in BUCKETS) and buckets["the rest"] >= 0
    assert sum(buckets.values()) == pytest.approx(total)
    assert result["episodes"] == 4 and len(result["success"]) == 2
    md = (tmp_path / "RESULTS.md").read_text()
    assert "| policy (select_action) |" in md and "- commit:" in md
    capsys.readouterr()


def test_the_report_says_whether_batching_checkpoints_pays(tmp_path: Path):
    base = {"preset": "p", "settings": {"model": "m", "scales": [0.0], "n_episodes": 1, "batch_size": 1},
            "episodes": 1, "command": "c", "machine": {"host": "h", "platform": "p", "cpu_count": 2, "gpu": None,
                                                       "python": "3", "torch": "t", "lerobot": "l"}}  # fmt: skip
    for policy, pays in ((0.6, True), (0.1, False)):
        buckets = {"env step": 1 - policy, "policy (select_action)": policy, "the rest": 0.0}
        path = write_report({**base, "cpu_seconds": 1.0, "buckets": buckets}, tmp_path)
        line = next(x for x in path.read_text().splitlines() if x.startswith("The policy's"))
        assert (": batch them" in line) == pays and f"the {100 * POLICY_THRESHOLD:.0f}%" in line
        assert f"The largest bucket is {'policy (select_action)' if pays else 'env step'}" in line


@pytest.mark.slow
def test_the_tiny_training_preset_measures_every_row_in_fresh_processes(tmp_path, capsys):
    """Alone, seed-batched fp32 and bf16, and both cores (the 2-worker pool against two seed-batched processes), on
    real FetchPush DART demos; the report reads each rate against one model alone and against the pool."""
    main(["--benchmark=throughput", "--preset=training_tiny", f"--output_dir={tmp_path}", f"--work_dir={tmp_path}/w"])
    result = json.loads((tmp_path / "results.json").read_text())
    s = PRESETS["training_tiny"]
    kinds = [(r["members"], r["bf16"], r["processes"]) for r in result["rows"]]
    assert kinds == [(0, False, 1), *[(k, False, 1) for k in s["members"]], *[(k, True, 1) for k in (0, *s["bf16"])],
                     (0, False, 2), (s["both_cores"], False, 2), (s["both_cores"], True, 2)]  # fmt: skip
    assert all(r["peak_rss_mb"] > 100 for r in result["rows"])  # a real process with torch and LeRobot loaded
    assert result["episodes"] >= 1
    md = (tmp_path / "RESULTS.md").read_text()
    assert "| 2-worker pool of single models | 2 | 1 | fp32 |" in md and "| seed-batched on both cores | 2 |" in md
    assert "× the model-steps per second of today's 2-worker pool" in md
    capsys.readouterr()

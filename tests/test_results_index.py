"""The results index (benchmarks/README.md, `latentfb-bench --index`): up to date, a row per results file, the status
rule. The 'package changed since' cell depends on the clone's HEAD, so the comparison with the committed file leaves
out each row's last cell (it only checks that it is one of the cell's forms)."""

import re
import shutil
from pathlib import Path

import pytest

from lerobot_latentfb.benchmarks import results_index as ri
from lerobot_latentfb.scripts import bench

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
CHANGED = re.compile(r"(yes \(\d+ commits\)|no|unknown \(.+\)) \|$")


def without_changed(text: str) -> list[str]:
    """The index's lines, each table row without its last cell (asserted to be a 'changed since' cell)."""
    lines = []
    for line in text.splitlines():
        if line.startswith("| [") and line.endswith(" |"):
            head, last = line.rsplit(" | ", 1)
            assert CHANGED.fullmatch(last), f"not a 'package changed since' cell: {last!r} in {line!r}"
            line = head
        lines.append(line)
    return lines


def fixed(_commit: str | None) -> str:
    return "no"


@pytest.fixture(scope="module")
def names() -> dict[str, list[str]]:
    return ri.results_files()


def test_committed_index_is_current(monkeypatch):
    monkeypatch.chdir(ROOT)
    committed = (BENCHMARKS / "README.md").read_text()
    assert without_changed(committed) == without_changed(ri.render(Path("benchmarks"))), \
        "benchmarks/README.md is stale: run `latentfb-bench --index`"  # fmt: skip


def test_every_results_file_has_a_row(tmp_path, names):
    files = ri.find_results(BENCHMARKS, names)
    assert len(files) >= 30 and Path("lasa/results.json") in files and Path("fetchpush/study/study.json") in files
    assert Path("fetchpush/study/study_report.json") not in files  # the study's report data, not a results file
    # the archive's results are found too, at any depth (a superseded folder inside a superseded one)
    assert Path("archive/lasa/superseded_min3000/results.json") in files
    assert Path("archive/multitask/image_seeds/superseded_recon_cameras_true/first_run/results.json") in files
    committed = (BENCHMARKS / "README.md").read_text()
    for rel in files:
        shown = f"({rel.as_posix()})" if rel.parent == Path(".") else f"({rel.parent.as_posix()}/) {rel.name}"
        assert shown in committed, f"{rel} has no row in benchmarks/README.md"
    assert "| [archive/lasa/superseded_min3000/](archive/lasa/superseded_min3000/) results.json | lasa / default | " \
           "superseded by [lasa](lasa/) |" in committed  # fmt: skip
    # every result folder (one holding a report) has a results file, so a row
    reports = {
        p.parent.relative_to(BENCHMARKS) for p in BENCHMARKS.rglob("*.md") if p.name not in ("README.md", "WHY.md")
    }
    assert Path("archive/lasa/superseded_min3000") in reports
    assert not sorted(reports - {rel.parent for rel in files}), "a result folder without a results file (so no row)"
    # superseded_* folders live under archive/ only
    assert not [p for p in BENCHMARKS.rglob(ri.SUPERSEDED + "*") if ri.ARCHIVE not in p.relative_to(BENCHMARKS).parts]
    # a copy of the folders with one more result: the render over it has a row for it, the committed file has not
    root = tmp_path / "benchmarks"
    for rel in files:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(BENCHMARKS / rel, root / rel)
    (root / "lasa/new_run").mkdir()
    shutil.copy(BENCHMARKS / "skills/results.json", root / "lasa/new_run/results.json")
    text = ri.render(root, changed=fixed)
    rows = [line for line in text.splitlines() if line.startswith("| [")]
    assert len(rows) == len(files) + 1
    assert "| [lasa/new_run/](lasa/new_run/) results.json | skills / default | current |" in text
    assert "(lasa/new_run/)" not in committed


def test_status_rule():
    has = {
        Path("lasa"),
        Path("lasa/superseded_x"),
        Path("multitask/a"),
        Path("multitask/a/superseded_y/first"),
    }.__contains__
    assert ri.status_of(Path("lasa/results.json"), {}, has) == "current"
    assert ri.status_of(Path("lasa/superseded_x/results.json"), {}, has) == "superseded by [lasa](lasa/)"
    assert ri.status_of(Path("multitask/a/superseded_y/first/results.json"), {}, has) == \
        "superseded by [multitask/a](multitask/a/)"  # fmt: skip
    assert ri.status_of(Path("x/superseded_z/results.json"), {}, has) == "superseded"  # no results above it
    # archived: superseded by the folder above the superseded_* one, outside archive/
    assert ri.status_of(Path("archive/lasa/superseded_x/results.json"), {}, has) == "superseded by [lasa](lasa/)"
    assert ri.status_of(Path("archive/multitask/a/superseded_y/first/results.json"), {}, has) == \
        "superseded by [multitask/a](multitask/a/)"  # fmt: skip
    assert ri.status_of(Path("archive/x/superseded_z/results.json"), {}, has) == "superseded"  # none above it
    assert ri.status_of(Path("archive/superseded_z/results.json"), {}, has) == "superseded"  # benchmarks/ itself
    assert ri.status_of(Path("archive/lasa/old/results.json"), {}, has) == "superseded"  # archived, any name
    partial_archived = {"seeds_done": [10], "preset_config": {"seeds": [10, 11]}}
    assert ri.status_of(Path("archive/lasa/superseded_x/results.json"), partial_archived, has) == \
        "superseded by [lasa](lasa/)"  # fmt: skip
    partial = {"seeds_done": [10, 11], "preset_config": {"seeds": [10, 11, 12, 13]}}
    assert ri.status_of(Path("fetchpush/ema/results.json"), partial, has) == "screen"
    done = {"seeds_done": [10, 11, 12, 13], "preset_config": {"seeds": [10, 11, 12, 13]}}
    assert ri.status_of(Path("fetchpush/ema/results.json"), done, has) == "current"
    assert ri.status_of(Path("fetchpush/ema/results.json"), {"seeds_done": [0]}, has) == "current"  # no design
    # a status the benchmark wrote wins over the folder's name and the seeds
    assert ri.status_of(Path("fetchpush/ema/results.json"), {**done, "status": "screen"}, has) == "screen"
    assert ri.status_of(Path("lasa/superseded_x/results.json"), {"status": "current"}, has) == "current"


def test_findings_and_benchmarks(names):
    text = (BENCHMARKS / "README.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| [")]
    assert not [r for r in rows if " | ? / " in r], "a results file whose benchmark is not told"
    assert not [r for r in rows if " | — | " in r], "a result without a finding"
    assert ri.finding_of("lasa", {"heads": []}) == "—" and ri.finding_of("nope", {}) == "—"
    assert ri.benchmark_of(Path("soak.json"), {}, names) == "soak"
    assert ri.benchmark_of(Path("x/study.json"), {"preset": "study"}, names) == "fetchpush"
    assert ri.benchmark_of(Path("x/results.json"), {"preset": "headline"}, names) == "fetchpush"
    assert ri.benchmark_of(Path("x/results.json"), {"preset": "default"}, names) == "?"  # several have it


def test_changed_cell():
    assert ri.changed_cell(None) == "unknown (no commit recorded)"
    assert ri.changed_cell("0000000") == "unknown (the commit is not in this clone's history)"


def test_bench_index_writes_the_file(tmp_path, monkeypatch):
    (tmp_path / "benchmarks/skills").mkdir(parents=True)
    shutil.copy(BENCHMARKS / "skills/results.json", tmp_path / "benchmarks/skills/results.json")
    monkeypatch.chdir(tmp_path)
    bench.main(["--index=true"])
    text = (tmp_path / "benchmarks/README.md").read_text()
    assert "| [skills/](skills/) results.json | skills / default | current | skills used per episode" in text
    assert len([line for line in text.splitlines() if line.startswith("| [")]) == 1

"""`benchmarks/README.md`, the results index: one row per committed results file under `benchmarks/`, rendered from
the files alone by `latentfb-bench --index`.

Which files are results: every file under `benchmarks/` (at any depth) whose name is one that a registered benchmark
writes (`Benchmark.results_file(preset)` over every benchmark and preset of `BENCHMARKS`: results.json, study.json,
latency.json, soak.json). Its benchmark is the result's `benchmark` key, else the one benchmark whose results file
for the result's `preset` (its default preset where none is recorded) has this name; none or several: "?".

Each row gives the folder (a relative link), the benchmark and preset, the status, the finding, the command and
commit the provenance recorded (`provenance.provenance`: `command`, `commit`, `uncommitted_changes`), and whether the
package changed since that commit (`provenance.changes_since`, which asks git: "yes (n commits)", "no", or
"unknown" when the commit is not recorded, or not in this clone's history, e.g. a shallow clone or no git). That
last column depends on the clone's HEAD, so it is the last cell of a row and `tests/test_results_index.py` leaves
it out of its comparison with the committed file.

Status, in this order:
1. the result's own `status` key, when its benchmark wrote one (`current`, `superseded`, `screen`);
2. superseded: the result is archived, i.e. under `benchmarks/archive/`, where a superseded run's folder moves with
   its path below benchmarks/ and its `superseded_*` name kept (benchmarks/lasa/superseded_min3000 →
   benchmarks/archive/lasa/superseded_min3000), or its folder or one above it is named `superseded_*` (a folder
   not archived yet). It is superseded by the folder that holds that `superseded_*` folder, outside archive/
   (benchmarks/lasa for benchmarks/archive/lasa/superseded_min3000), where that one holds a results file; without
   one, or without a `superseded_*` folder in its path, it is "superseded" alone;
3. screen: a partial run, i.e. the result records `seeds_done` and the training seeds its run was started with
   (`preset_config["seeds"]`) include some not in it (`options_report.missing_seeds`: the report then says "a
   screen, no option is decided");
4. current otherwise.
The rule reads the results file and the folder's name only; no folder is classified by hand. A report's wording
("a screen of the recipe" in the two-seed section of the options reports) does not make its run a screen: a
benchmark that means a run as a screen writes `status: "screen"`.

The finding: one computed line per kind of result, from the results file alone (every number is computed here):
- FetchPush tables (`tables`: quick, headline, demo_models): the AUC (success over the σ grid) of each model, the
  mean over its training seeds, from the first of the headline / demo / fractions tables (fractions: its full-data
  rows);
- FetchPush options (`outcomes`: the reliability and PI presets): each arm's and the expert's AUC under the first
  noise kind, mean over training seeds, from `paired.compare` as the report computes it;
- the FetchPush study (`chosen`): each head's tuned arm's AUC on the held-out episodes, mean over training seeds;
- LASA: each head's AUC over the observation σ grid from held-out starts, mean over training seeds;
- multitask: each head's success at σ = 0, pooled over seeds, tasks and episodes (the report's Table I mean);
- peers: each policy's AUC under the first noise kind (the stored seed-level comparison's means) and its
  select_action p50 latency;
- segmentation: each arm's posterior ARI against the true skills, the mean over systems and training seeds;
- skills: each model's skills used per episode (mean);
- writing: each policy's success at σ = 0, the mean over letters (and over training seeds, " s<n>" in its name);
- latency: each select_action row's p50 in ms;
- soak: the runs, their steps, and how many ended with non-finite parameters or a loss error;
- coverage: how many scenarios read as expected, the range of those expected nominal, and the too-narrow ones.
"—" where none can be computed: an unknown benchmark, or a results file without the keys its kind reads (an older
schema); the row is still there.
"""

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_latentfb.benchmarks import BENCHMARKS, get_benchmark
from lerobot_latentfb.evaluation.paired import auc_of_curves, compare
from lerobot_latentfb.provenance import changes_since

INDEX = Path("benchmarks/README.md")
SUPERSEDED = "superseded_"
ARCHIVE = "archive"  # benchmarks/archive/: superseded runs, each at its path below benchmarks/
STATUSES = ("current", "superseded", "screen")
COLUMNS = ("result", "benchmark / preset", "status", "finding", "command", "commit", "package changed since")


def results_files() -> dict[str, list[str]]:
    """Results file name → the benchmarks that write a file of that name (over every preset)."""
    names: dict[str, list[str]] = {}
    for name in BENCHMARKS:
        b = get_benchmark(name)
        for preset in b.presets:
            file = b.results_file(preset)
            if name not in names.setdefault(file, []):
                names[file].append(name)
    return names


def find_results(root: Path, names: dict[str, list[str]] | None = None) -> list[Path]:
    """Every results file under `root`, relative to it, a folder's before those of the folders inside it."""
    names = results_files() if names is None else names
    found = (p.relative_to(root) for p in root.rglob("*") if p.is_file() and p.name in names)
    return sorted(found, key=lambda rel: (rel.parent.parts, rel.name))


def benchmark_of(rel: Path, result: dict[str, Any], names: dict[str, list[str]]) -> str:
    """The benchmark that wrote `result` (see the module docstring); "?" when it cannot be told."""
    if isinstance(result.get("benchmark"), str):
        return result["benchmark"]
    matches = []
    for name in names.get(rel.name, []):
        b = get_benchmark(name)
        preset = result.get("preset", b.default_preset)
        if preset in b.presets and b.results_file(preset) == rel.name:
            matches.append(name)
    return matches[0] if len(matches) == 1 else "?"


def status_of(rel: Path, result: dict[str, Any], has_results: Callable[[Path], bool]) -> str:
    """The row's status (rule in the module docstring). `rel` is the results file's path relative to benchmarks/;
    `has_results(folder)` says whether that folder (relative to benchmarks/) holds a results file."""
    if isinstance(result.get("status"), str):
        return result["status"]
    folders = list(reversed(rel.parent.parents))[1:] + [rel.parent]  # top-down, without benchmarks/ itself
    archived = rel.parts[0] == ARCHIVE
    for folder in folders:
        if folder.name.startswith(SUPERSEDED):
            by = folder.parent.relative_to(ARCHIVE) if archived else folder.parent
            if by != Path(".") and has_results(by):
                return f"superseded by [{by.as_posix()}]({by.as_posix()}/)"
            return "superseded"
    if archived:
        return "superseded"
    if missing_seeds(result):
        return "screen"
    return "current"


def missing_seeds(result: dict[str, Any]) -> list[int]:
    """The training seeds the run was started with that it has not done (none without `seeds_done`)."""
    seeds = (result.get("preset_config") or {}).get("seeds")
    if "seeds_done" not in result or seeds is None:
        return []
    return [s for s in seeds if s not in result["seeds_done"]]


def points(x: float) -> str:
    return f"{100 * x:.1f}"


def listing(values: dict[str, float], fmt: Callable[[float], str] = points) -> str:
    if not values:
        raise ValueError("nothing to list")  # an empty finding is no finding: "—"
    return ", ".join(f"{k} {fmt(v)}" for k, v in values.items())


def seeds_note(counts: list[int]) -> str:
    return (
        f"{counts[0]} training seeds each" if len(set(counts)) == 1 else "training seeds " + ", ".join(map(str, counts))
    )


def fetchpush_finding(result: dict[str, Any]) -> str:
    if "tables" in result:
        tables = result["tables"]
        name = next((t for t in ("headline", "demo", "fractions") if t in tables), next(iter(tables)))
        rows = {k: r for k, r in tables[name].items() if name != "fractions" or k.endswith("/1.0")}
        means = {k.removesuffix("/1.0"): r["auc"][0] for k, r in rows.items()}
        counts = [r["n_models"] for r in rows.values()]
        table = f"{name} table" + (", full data" if name == "fractions" else "")
        return f"AUC, points ({table}, mean over {seeds_note(counts)}): {listing(means)}"
    if "outcomes" in result:
        from lerobot_latentfb.reports.options_report import EXPERT, arrays, reference

        kind = next(iter(result["outcomes"]))
        c = compare(arrays(result, kind), result["scales"][kind], reference(result), fixed=[EXPERT])
        means = {arm: row["auc"]["mean"] for arm, row in c["arms"].items()}
        counts = [row["n_training_seeds"] for row in c["arms"].values() if not row["fixed"]]
        return f"AUC under {kind} noise, points (mean over {seeds_note(counts)}): {listing(means)}"
    if "chosen" in result:
        scales, arms = result["noise_scales"], result["arms"]
        means = {}
        for head, chosen in result["chosen"].items():
            x = np.asarray(arms[chosen["label"]]["episode_success"], float)  # (T, S, E)
            means[f"{head} ({chosen['label']})"] = float(np.mean(auc_of_curves(scales, x.mean(-1))))
        return f"held-out AUC of each head's tuned arm, points (mean over training seeds): {listing(means)}"
    raise KeyError("tables, outcomes or chosen")


def lasa_finding(result: dict[str, Any]) -> str:
    from lerobot_latentfb.reports.lasa_report import success_arrays

    held = success_arrays(result, "held_out")
    means = {h: float(np.mean(auc_of_curves(result["obs_scales"], x.mean(-1)))) for h, x in held.items()}
    counts = [len(x) for x in held.values()]
    return f"AUC over observation σ from held-out starts, points (mean over {seeds_note(counts)}): {listing(means)}"


def multitask_finding(result: dict[str, Any]) -> str:
    arms = {label: np.asarray(s, dtype=float) for label, s in result["success"].items()}  # (seeds, tasks, σ, ep)
    means = {label: float(a[:, :, 0].mean()) for label, a in arms.items()}
    return f"success at σ=0, % (pooled over seeds, {len(result['tasks'])} tasks and episodes): {listing(means)}"


def peers_finding(result: dict[str, Any]) -> str:
    r = result["robustness"]
    kind = r["noise_kinds"][0]
    means = {arm: row["auc"]["mean"] for arm, row in r["arm_comparisons"][kind]["arms"].items()}
    ms = {name: p["select_action_ms"]["p50"] for name, p in result["policies"].items()}
    return (f"AUC under {kind} noise, points (mean over training seeds): {listing(means)}; select_action p50, ms: "
            f"{listing(ms, lambda v: f'{v:.2f}')}")  # fmt: skip


def segmentation_finding(result: dict[str, Any]) -> str:
    from lerobot_latentfb.reports.segmentation_report import head_of, posterior_ari

    per_arm: dict[str, list[float]] = {arm: [] for arm in result["arms"]}
    for runs in result["results"].values():
        for run, r in runs.items():
            per_arm.setdefault(head_of(run), []).append(posterior_ari(r))
    means = {arm: float(np.mean(v)) for arm, v in per_arm.items() if v}
    return f"posterior ARI against the true skills (mean over systems and training seeds): " \
           f"{listing(means, lambda v: f'{v:.3f}')}"  # fmt: skip


def skills_finding(result: dict[str, Any]) -> str:
    used = {model: r["skills_used"][0] for model, r in result["results"].items()}
    return f"skills used per episode (mean): {listing(used, lambda v: f'{v:.1f}')}"


def writing_finding(result: dict[str, Any]) -> str:
    per_policy: dict[str, list[float]] = {}
    for letter in result["results"].values():
        for name, p in letter["policies"].items():
            per_policy.setdefault(re.sub(r" s\d+$", "", name), []).append(p["observation"]["success"][0])
    means = {name: float(np.mean(v)) for name, v in per_policy.items()}
    return f"success at σ=0, % (mean over letters {', '.join(result['results'])}): {listing(means)}"


def latency_finding(result: dict[str, Any]) -> str:
    p50 = {r["policy"]: r["p50_ms"] for r in result["rows"] if r["call"] == "select_action"}
    return f"select_action p50, ms: {listing(p50, lambda v: f'{v:.2f}')}"


def soak_finding(result: dict[str, Any]) -> str:
    runs = result["results"]
    steps = sorted({r["steps"] for r in runs.values()})
    bad = sum(bool(r["non_finite_parameters"]) for r in runs.values())
    errors = sum(r["loss_error"] is not None for r in runs.values())
    return (f"{len(runs)} runs of {'/'.join(map(str, steps))} steps: {bad} ended with non-finite parameters, "
            f"{errors} with a loss error")  # fmt: skip


def throughput_finding(result: dict[str, Any]) -> str:
    if "rows" in result:  # the training preset: both cores, each against the 2-worker pool of single models
        both = {("seed-batched bf16" if r["bf16"] else "seed-batched fp32") if r["members"] else "the pool":
                r["model_steps_per_s"] for r in result["rows"] if r["processes"] == 2}  # fmt: skip
        pool = both.pop("the pool")
        ratios = listing({k: v / pool for k, v in both.items()}, lambda x: f"{x:.2f}×")
        return f"model-steps per second on both cores against the 2-worker pool of single models: {ratios}"
    total = result["cpu_seconds"]
    return f"CPU share of a robustness sweep, %: {listing({k: v / total for k, v in result['buckets'].items()})}"


def coverage_finding(result: dict[str, Any]) -> str:
    rows = result["rows"]
    nominal = [r["coverage"] for r in rows if r["expect"] == "nominal"]
    narrow = [r for r in rows if r["reading"] == "too narrow"]
    lowest = f", the lowest {min(r['coverage'] for r in narrow):.3f}" if narrow else ""
    return (f"{sum(r['as_expected'] for r in rows)} of {len(rows)} scenarios as expected; the {len(nominal)} expected "
            f"nominal cover {min(nominal):.3f}–{max(nominal):.3f}; {len(narrow)} too narrow{lowest}")  # fmt: skip


FINDINGS: dict[str, Callable[[dict[str, Any]], str]] = {
    "fetchpush": fetchpush_finding,
    "lasa": lasa_finding,
    "multitask": multitask_finding,
    "peers": peers_finding,
    "segmentation": segmentation_finding,
    "skills": skills_finding,
    "writing": writing_finding,
    "latency": latency_finding,
    "soak": soak_finding,
    "throughput": throughput_finding,
    "coverage": coverage_finding,
}


def finding_of(benchmark: str, result: dict[str, Any]) -> str:
    """The row's one-line finding; "—" for an unknown benchmark or a results file its kind cannot read."""
    if benchmark not in FINDINGS:
        return "—"
    try:
        return FINDINGS[benchmark](result)
    except (KeyError, TypeError, ValueError, IndexError, StopIteration):
        return "—"


def changed_cell(result_commit: str | None) -> str:
    """'yes (n commits)', 'no', or 'unknown (…)', from `provenance.changes_since`'s line."""
    line = changes_since(result_commit)
    if m := re.search(r" changed in (\d+) commit", line):
        return f"yes ({m.group(1)} commits)"
    if " unchanged since " in line:
        return "no"
    if "not recorded" in line:
        return "unknown (no commit recorded)"
    return "unknown (the commit is not in this clone's history)"


def cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def row(root: Path, rel: Path, names: dict[str, list[str]], has_results: Callable[[Path], bool],
        changed: Callable[[str | None], str]) -> str:  # fmt: skip
    """One table row of the results file `root/rel`."""
    result = json.loads((root / rel).read_text())
    if not isinstance(result, dict):
        result = {}
    benchmark = benchmark_of(rel, result, names)
    folder = rel.parent.as_posix()
    link = f"[{rel.as_posix()}]({rel.as_posix()})" if folder == "." else f"[{folder}/]({folder}/) {rel.name}"
    commit = result.get("commit") or "not recorded"
    if result.get("uncommitted_changes"):
        commit += " (with uncommitted changes)"
    cells = [link, f"{benchmark} / {result.get('preset', '—')}", status_of(rel, result, has_results),
             finding_of(benchmark, result), f"`{result['command']}`" if "command" in result else "not recorded",
             commit, changed(result.get("commit"))]  # fmt: skip
    return "| " + " | ".join(cell(c) for c in cells) + " |"


def render(root: Path = Path("benchmarks"), changed: Callable[[str | None], str] = changed_cell) -> str:
    """The index of every results file under `root` (benchmarks/), as benchmarks/README.md holds it."""
    names = results_files()
    files = find_results(root, names)
    folders = {f.parent for f in files}
    lines = [
        "# Benchmark results: an index",
        "",
        "Generated by `latentfb-bench --index` from the results files alone (`lerobot_latentfb/benchmarks/"
        "results_index.py` says how each column is read); do not edit by hand. One row per results file under "
        "benchmarks/. Status: **current**; **superseded** (archived under `archive/` as `superseded_*`: the folder "
        "above it, at the same path outside archive/, replaced it); or **screen** (a partial run: training seeds of "
        "its design not done). The finding is "
        "computed from the results file; the folder's report (RESULTS.md, STUDY.md, or the .md beside the JSON) "
        "has the intervals and the reading. 'Package changed since' asks git whether `lerobot_latentfb/` changed "
        "after the result's commit in this clone.",
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "|---" * len(COLUMNS) + "|",
        *(row(root, rel, names, lambda folder: folder in folders, changed) for rel in files),
    ]
    return "\n".join(lines) + "\n"


def write(root: Path = Path("benchmarks")) -> Path:
    """Write root/README.md (the index); returns its path."""
    path = root / "README.md"
    path.write_text(render(root))
    return path

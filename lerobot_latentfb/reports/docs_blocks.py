"""The rendered blocks of README.md and docs/*.md: markdown computed from committed files, never typed by hand.

A block sits between two marker lines,

    <!-- BEGIN <name> (rendered by `python -m lerobot_latentfb.reports.docs_blocks` from <source>) -->
    ...
    <!-- END <name> -->

and `python -m lerobot_latentfb.reports.docs_blocks` rewrites every block of every page in place from its source
(`--check`: exit 1 and name the stale pages instead). tests/test_docs.py re-renders each block and fails on any
difference, so a block goes stale only until the test runs. Pure: each renderer reads the repository's committed
files and nothing else (no training, no rollouts).
"""

import argparse
import ast
import dataclasses
import enum
import io
import json
import re
import sys
import tokenize
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
COMMAND = "python -m lerobot_latentfb.reports.docs_blocks"
HEADLINE = "benchmarks/fetchpush/headline/results.json"
CONFIG = "lerobot_latentfb/configuration_latentfb.py"

# The headline's rows (run-name prefix in results.json) and what each head is for. The reasons are the reading of the
# reports (docs/benchmarks.md), not numbers; the numbers beside them are rendered.
HEADS = {  # fmt: skip
    "mdn": ("MDN(20)", "mdn_C20_f100", "robustness to sensor noise from one training run"),
    "mdn_fb": ("MDN+FB(20)", "mdn_fb_C20_f100", "the same robustness, with a feedback law K_c(g_c − z) per skill"),
    "latentfb": (
        "LatentFB(20)",
        "latentfb_C20_f100",
        "a latent state model with interpretable goals and gains; "
        "train several seeds and keep the best with `latentfb-select`",
    ),
    "bc": ("BC", "bc_C1_f100", "the fastest training; the least robust here"),
}


def marker(name: str, source: str) -> tuple[str, str]:
    """The BEGIN and END lines of block `name`, rendered from `source` (a repository path)."""
    return f"<!-- BEGIN {name} (rendered by `{COMMAND}` from {source}) -->", f"<!-- END {name} -->"


def which_head(root: Path = ROOT) -> tuple[str, str]:
    """The README's "which head to pick" table, from the FetchPush headline's results.json: per head its AUC and
    success at σ = 0 with their seed-level 95% intervals, and how many training seeds collapsed, exactly as the
    headline's RESULTS.md computes them (`paired.compare`)."""
    from lerobot_latentfb.evaluation.paired import compare
    from lerobot_latentfb.reports.intervals import interval

    result = json.loads((root / HEADLINE).read_text())
    runs = result["runs"]
    arms = {}
    for label, prefix, _ in HEADS.values():
        members = [r for name, r in runs.items() if name.startswith(prefix)]
        arms[label] = np.asarray([r["episode_success"] for r in members], float)
    c = compare(arms, result["noise_scales"], reference="MDN(20)")
    lines = ["| `--policy.head` | AUC [95% CI] | success at σ=0 [95% CI] | collapsed seeds [95% CI of the rate] | "
             "AUC of the other seeds | pick it for |", "|---|---|---|---|---|---|"]  # fmt: skip
    for head, (label, _, why) in HEADS.items():
        arm = c["arms"][label]
        s0, auc, col = arm["rows"][0], arm["auc"], arm["collapse"]
        good = "—" if col["good_seed_auc"] is None else f"{100 * col['good_seed_auc']:.1f}"
        lines.append(f"| `{head}` | {interval(auc['mean'], auc['low'], auc['high'])} | "
                     f"{interval(s0['mean'], s0['low'], s0['high'])} | {col['collapsed']} of {col['n_seeds']} "
                     f"[{100 * col['rate_low']:.0f}%, {100 * col['rate_high']:.0f}%] | {good} | {why} |")  # fmt: skip
    scales = ", ".join(f"{s:g}" for s in result["noise_scales"])
    lines += ["", f"FetchPush, {len(result['preset_config']['seeds'])} training seeds per head, every model at its "
              f"held-out plateau, AUC over σ ∈ [{scales}] × the demos' std, in %, commit {result['commit']} "
              f"(`latentfb-bench --preset=headline`). A collapsed seed: success at σ=0 below 90% or AUC below 60 "
              "(`paired.collapse_summary`). A head whose seeds split into collapsed and good ones is read by its "
              "two groups: its mean and that mean's interval lie between them, where no seed lies."]  # fmt: skip
    return HEADLINE, "\n".join(lines)


def coverage(root: Path = ROOT) -> tuple[str, str]:
    """docs/statistics.md's coverage summary, from the coverage benchmark's results: how many scenarios are nominal
    and their range, then every scenario expected or found otherwise, with its coverage."""
    source = "benchmarks/statistics/coverage.json"
    result = json.loads((root / source).read_text())
    rows, (low, high) = result["rows"], result["nominal"]
    nominal = [r["coverage"] for r in rows if r["expect"] == "nominal"]
    cfg = result["preset_config"]
    lines = [f"{len(nominal)} scenarios are expected nominal (coverage in [{low}, {high}]), at 8 and 16 seeds per "
             f"arm: they cover {min(nominal):.3f}–{max(nominal):.3f}. The others, each with its pooled coverage over "
             f"{len(cfg['generator_seeds'])} × {cfg['n_studies']} simulated studies (commit {result['commit']}):", "",
             "| interval | coverage | expected | as expected |", "|---|---|---|---|"]  # fmt: skip
    lines += [f"| {r['name']} | {r['coverage']:.3f} | {r['expect']} | {'yes' if r['as_expected'] else '**no**'} |"
              for r in rows if r["expect"] != "nominal"]  # fmt: skip
    return source, "\n".join(lines)


def _value(x: Any) -> str:
    """A default as a user would type it on the command line (enums by value)."""
    if isinstance(x, enum.Enum):
        return str(x.value)
    if isinstance(x, dict):
        return "{" + ", ".join(f"{k}: {_value(v)}" for k, v in x.items()) + "}"
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_value(v) for v in x) + "]"
    return repr(x) if isinstance(x, str) else str(x)


def _comments(source: str) -> dict[int, str]:
    """Line number → the text of the comment on it."""
    tokens = tokenize.generate_tokens(io.StringIO(source).readline)
    return {t.start[0]: t.string.lstrip("#").strip() for t in tokens if t.type == tokenize.COMMENT}


def _one_line(text: str) -> str:
    return text.replace("|", "\\|")


def _above(source: str, comments: dict[int, str], lineno: int) -> str:
    """The first sentence of the comment block right above line `lineno`, past a short section title."""
    above, line, lines = [], lineno - 1, source.splitlines()
    while line in comments and lines[line - 1].lstrip().startswith("#"):
        above.insert(0, comments[line])
        line -= 1
    sentences = re.split(r"(?<=\.)\s+(?=[A-Z])", " ".join(above))
    if len(sentences) > 1 and len(sentences[0].split()) <= 5:
        sentences = sentences[1:]
    return sentences[0] if above else "—"


def config_fields(root: Path = ROOT) -> tuple[str, str]:
    """docs/config.md's table: every field `LatentFBConfig` declares (not LeRobot's inherited ones), in source order,
    with its type, its default and the one-line comment on its line (else the first line of the comment above it);
    then `HEAD_DEFAULTS`, the values the fields left None take per head."""
    from lerobot_latentfb.configuration_latentfb import HEAD_DEFAULTS, PRESET_OVERRIDES, LatentFBConfig

    source = (root / CONFIG).read_text()
    comments = _comments(source)
    cls = next(n for n in ast.parse(source).body if isinstance(n, ast.ClassDef) and n.name == "LatentFBConfig")
    fields = {f.name: f for f in dataclasses.fields(LatentFBConfig)}
    lines = ["| field | type | default | what |", "|---|---|---|---|"]
    for node in cls.body:
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            continue
        name = node.target.id
        f = fields[name]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        what = comments.get(node.end_lineno if node.end_lineno == node.lineno else node.lineno)
        if what is None:
            what = _above(source, comments, node.lineno)
        shown = "None (per head: `HEAD_DEFAULTS`)" if default is None and name in HEAD_DEFAULTS["latentfb"] else None
        lines.append(f"| `{name}` | `{_one_line(ast.unparse(node.annotation))}` | "
                     f"{shown or '`' + _one_line(_value(default)) + '`'} | {_one_line(what)} |")  # fmt: skip
    keys = list(HEAD_DEFAULTS["latentfb"])
    lines += ["", "`HEAD_DEFAULTS` (`--policy.preset=robust`, the default):", "",
              "| head | " + " | ".join(f"`{k}`" for k in keys) + " |", "|---" * (len(keys) + 1) + "|"]  # fmt: skip
    for head, values in HEAD_DEFAULTS.items():
        lines.append(f"| `{head}` | " + " | ".join(f"`{_value(values[k])}`" for k in keys) + " |")
    for preset, overrides in PRESET_OVERRIDES.items():
        if overrides:
            told = "; ".join(
                f"{h}: " + ", ".join(f"`{k}={_value(v)}`" for k, v in o.items()) for h, o in overrides.items()
            )
            lines += ["", f"`--policy.preset={preset}` overrides: {told}."]
    return CONFIG, "\n".join(lines)


RENDERERS: dict[str, Callable[[Path], tuple[str, str]]] = {"which-head": which_head, "config-fields": config_fields,
                                                            "coverage": coverage}  # fmt: skip
BLOCK = re.compile(r"^<!-- BEGIN (?P<name>[\w-]+) \(rendered by .*?\) -->\n.*?^<!-- END (?P=name) -->$", re.S | re.M)


def pages(root: Path = ROOT) -> list[Path]:
    """Every page that may hold a block."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def render_page(text: str, root: Path = ROOT) -> str:
    """`text` with every block re-rendered from its source; an unknown block name is an error."""

    def one(match: re.Match) -> str:
        name = match["name"]
        if name not in RENDERERS:
            raise KeyError(f"unknown rendered block {name!r}: known {sorted(RENDERERS)}")
        source, body = RENDERERS[name](root)
        begin, end = marker(name, source)
        return f"{begin}\n{body}\n{end}"

    return BLOCK.sub(one, text)


def blocks(text: str) -> list[str]:
    """The names of the blocks in `text`, in order."""
    return [m["name"] for m in BLOCK.finditer(text)]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Re-render the marked blocks of README.md and docs/*.md in place.")
    parser.add_argument("--check", action="store_true", help="do not write; exit 1 if a block is stale")
    args = parser.parse_args(argv)
    stale = []
    for page in pages():
        text = page.read_text()
        new = render_page(text)
        if new != text:
            stale.append(page.relative_to(ROOT))
            if not args.check:
                page.write_text(new)
    told = "stale" if args.check else "re-rendered"
    print(f"{told}: {', '.join(map(str, stale))}" if stale else "every block is current")
    if args.check and stale:
        sys.exit(1)


if __name__ == "__main__":
    main()

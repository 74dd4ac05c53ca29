"""Write a `latentfb-select` result as selection.json, selection.md (every candidate's score by run and step, the
chosen one, how to evaluate it honestly, then the full robustness table) and selection.png (score vs training step,
one line per run, the chosen checkpoint starred)."""

from pathlib import Path
from typing import Any

import matplotlib

from lerobot_latentfb.reports.robustness_report import markdown as robustness_markdown
from lerobot_latentfb.reports.robustness_report import write_json_md_png

matplotlib.use("Agg")  # headless: no display on CI / servers
import matplotlib.pyplot as plt  # noqa: E402


def label(criterion: str) -> str:
    """How the report names a selection criterion (`evaluation.selection.best`)."""
    return "robustness AUC" if criterion == "auc" else criterion


def markdown(result: dict[str, Any]) -> str:
    """The selection table, the chosen checkpoint and the sweep it was chosen on."""
    selection = result["selection"]
    seeds = result["episode_seeds"]
    chosen, scored = selection["chosen"], label(selection["criterion"])
    lines = [
        f"# Closed-loop checkpoint selection on `{result['env']}`",
        "",
        f"Every saved checkpoint of {len(selection['runs'])} training run(s), scored by {scored} on "
        f"episode seeds {seeds[0]}–{seeds[-1]}; the highest is kept (a tie: the first in run order, then step order).",
        "",
        f"| run | step | {scored} (%) |",
        "|---|---|---|",
    ]
    for c in selection["candidates"]:
        score = f"{100 * c['score']:.1f}"
        lines.append(f"| {c['run']} | {c['step']} | {f'**{score}** (chosen)' if c['name'] == chosen else score} |")
    pick = next(c for c in selection["candidates"] if c["name"] == chosen)
    lines += [
        "",
        f"Chosen: run `{pick['run']}`, step {pick['step']} (`{pick['path']}`), copied to `{selection['best_model']}`.",
        "",
        f"Its score here is the best of {len(selection['candidates'])} on these episodes, so it is biased upward. "
        "Report the model on episode seeds it was not chosen on, e.g. "
        f"`lerobot-eval --policy.path={selection['best_model']} --env.type={result['env']} "
        f"--seed={seeds[-1] + 1}` or `latentfb-robustness --policy_paths='[{selection['best_model']}]' "
        f"--env.type={result['env']} --seed={seeds[-1] + 1}` (episode seeds count up from --seed).",
        "",
        "## The sweep",
        "",
        robustness_markdown(result).removeprefix("# "),
    ]
    return "\n".join(lines)


def plot(result: dict[str, Any], path: Path) -> None:
    """Score vs training step, one line per run; the chosen checkpoint starred."""
    selection = result["selection"]
    fig, ax = plt.subplots(figsize=(6, 4))
    for run in selection["runs"]:
        mine = [c for c in selection["candidates"] if c["run"] == run]
        (line,) = ax.plot([c["step"] for c in mine], [100 * c["score"] for c in mine], marker="o", label=run)
        for c in mine:
            if c["name"] == selection["chosen"]:
                ax.plot(c["step"], 100 * c["score"], marker="*", ms=14, color=line.get_color())
    ax.set(xlabel="training step", ylabel=f"{label(selection['criterion'])} (%)", ylim=(0, 100),
           title=f"{result['env']}: closed-loop selection (★ chosen)")  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(result: dict[str, Any], output_dir: str | Path) -> dict[str, Path]:
    """selection.json / .md / .png; returns their paths."""
    return write_json_md_png(result, output_dir, "selection", markdown, plot)

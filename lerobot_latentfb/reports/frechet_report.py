"""Write a latent-Fréchet result (Fig. 6) as frechet.json, frechet.md and frechet.png."""

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless: no display on CI / servers
import matplotlib.pyplot as plt  # noqa: E402

from lerobot_latentfb.evaluation.latent_frechet import SWEEPS  # noqa: E402
from lerobot_latentfb.provenance import header  # noqa: E402
from lerobot_latentfb.reports.robustness_report import write_json_md_png  # noqa: E402

TITLES = {"observation": "observation noise", "plant": "plant noise"}
OWN_SPACE_NOTE = (
    "Each policy's rollouts are compared with its OWN encoding of the demos: latent spaces of different "
    "policies are unrelated, so only the distances (not the latents) are comparable across policies."
)


def markdown(result: dict[str, Any]) -> str:
    """Per sweep, a policy × σ table of the Fréchet distance (mean over steps / final step), success and
    final displacement, with the run's provenance."""
    data = result["dataset"]
    lines = [
        f"# Latent Fréchet distance on `{result['env']}` ({result['env_task']})",
        "",
        *header(result, "frechet.json"),
        "",
        f"Demos: `{data['repo_id']}` ({data['root']}), task {data.get('demo_task') or 'all'}"
        f"{', held at their end' if data['hold_demo_end'] else ''}. Rollouts: episode seeds "
        f"{result['episode_seeds'][0]}–{result['episode_seeds'][-1]} for every policy and scale. "
        "Noise std = σ × training-data std (observation: the noise keys; plant: the executed action).",
        "",
        OWN_SPACE_NOTE,
        "",
        "Cells: squared Fréchet distance between Gaussians of z_t, mean over time steps / at the last step "
        "[mean ÷ tr Σ of the policy's demo latents, a unit-free value]; success %; final displacement = "
        "mean ‖action‖ over the last 10 steps.",
    ]
    for sweep in SWEEPS:
        scales = result["noise_scales"] if sweep == "observation" else result["plant_noise_scales"]
        lines += [
            "",
            f"## {TITLES[sweep]}",
            "",
            "| policy | " + " | ".join(f"σ={s:g}" for s in scales) + " |",
            "|---|" + "---|" * len(scales),
        ]
        for name, p in result["policies"].items():
            s = p[sweep]
            columns = ("frechet_mean", "frechet_final", "frechet_mean_relative", "success", "final_displacement")
            cells = [
                f"{m:.3g} / {f:.3g} [{r:.3g}]; {100 * ok:.0f}%; {d:.3g}"
                for m, f, r, ok, d in zip(*(s[c] for c in columns), strict=True)
            ]
            lines.append(f"| {name} ({p['head']}) | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Checkpoints: "
        + "; ".join(f"{n}: `{p['path']}` ({p['n_demo_episodes']} demos)" for n, p in result["policies"].items()),
        "",
    ]
    return "\n".join(lines)


def plot(result: dict[str, Any], path: Path) -> None:
    """One panel per sweep; per policy one colour, per scale one curve (darker = larger σ)."""
    fig, axes = plt.subplots(1, len(SWEEPS), figsize=(6 * len(SWEEPS), 4), sharey=True, squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, sweep in zip(axes[0], SWEEPS, strict=True):
        for k, (name, p) in enumerate(result["policies"].items()):
            s = p[sweep]
            for j, (scale, curve) in enumerate(zip(s["scales"], s["frechet"], strict=True)):
                alpha = 0.35 + 0.65 * (j + 1) / len(s["scales"])
                # floored for the log axis: an exact 0 (identical rollouts and demos) has no log
                ax.plot(
                    [max(d, 1e-6) for d in curve],
                    color=colours[k % len(colours)],
                    alpha=alpha,
                    label=f"{name} σ={scale:g}",
                )
        ax.set(xlabel="time step", title=f"{result['env']} ({result['env_task']}): {TITLES[sweep]}", yscale="log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("Fréchet distance of z_t to own demo latents")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_frechet_report(result: dict[str, Any], output_dir: str | Path) -> dict[str, Path]:
    """frechet.json / .md / .png; returns their paths."""
    return write_json_md_png(result, output_dir, "frechet", markdown, plot)

"""`latentfb-stability` report: per-skill linear latent dynamics fitted on a dataset's transitions and
the closed loop of each skill's controller (§IV-F), as stability.json and stability.md."""

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation import stability as st
from lerobot_latentfb.evaluation.latents import EpisodeLatents

CRITERION = (
    "z_{t+1} = A_c z_t + B_c u_t fitted by ridge least squares on the transitions with skill c active at t; "
    "closed loop under u = K_c (g_c − z): e_{t+1} = (A_c − B_c K_c) e_t; discrete time: stable iff the "
    "spectral radius of A_c − B_c K_c is < 1"
)


def collect_transitions(
    episodes: Sequence[EpisodeLatents],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(z_t, u_t, z_{t+1}, c_t) for t = 0..T−2 of every episode (never across episode boundaries)."""
    parts = [(e.z[:-1], e.actions[:-1], e.z[1:], e.skills[:-1]) for e in episodes if len(e.z) > 1]
    if not parts:
        raise LatentFBError(
            "dataset", "episodes with at least 2 frames", "only single-frame episodes", "use longer episodes"
        )
    z, u, z_next, skills = (np.concatenate(column) for column in zip(*parts, strict=True))
    return z, u, z_next, skills


def finite_or_none(value: float | None) -> float | None:
    """JSON has no NaN: an undefined value is null."""
    return None if value is None or not np.isfinite(value) else float(value)


def skill_row(result: st.SkillStability) -> dict:
    return {
        "skill": result.skill,
        "n_transitions": result.fit.n_samples,
        "spectral_radius": result.spectral_radius,
        "stable": result.stable,
        "open_loop_spectral_radius": result.open_loop_spectral_radius,
        "eigenvalues": [[float(v.real), float(v.imag)] for v in result.eigenvalues],
        "residual_rms": result.fit.residual_rms,
        "r2": finite_or_none(result.fit.r2),
        "equilibrium_gap": finite_or_none(result.equilibrium_gap),
    }


def stability_summary(
    episodes: Sequence[EpisodeLatents], goals: np.ndarray, gains: np.ndarray, ridge: float = 1e-4
) -> dict:
    """Fit every skill with enough transitions; skills with fewer than S + A + 1 are listed as skipped."""
    z, u, z_next, skills = collect_transitions(episodes)
    results, skipped = st.analyse_skills(z, u, z_next, skills, goals, gains, ridge)
    rows = [skill_row(r) for r in results]
    fitted = sum(r["n_transitions"] for r in rows)
    stable = sum(r["n_transitions"] for r in rows if r["stable"])
    return {
        "criterion": CRITERION,
        "ridge": ridge,
        "n_transitions": len(z),
        "min_transitions_per_skill": st.min_samples(z.shape[1], u.shape[1]),
        "n_skills_fitted": len(rows),
        "n_skills_stable": sum(r["stable"] for r in rows),
        "stable_transition_fraction": stable / fitted,
        "skills": rows,
        "skipped": {str(c): n for c, n in skipped.items()},
    }


def stability_markdown(summary: dict, header: dict[str, str]) -> str:
    lines = ["# Stability analysis (§IV-F)", ""]
    lines += [f"- {key}: `{value}`" for key, value in header.items()]
    lines += [
        f"- criterion: {summary['criterion']}",
        f"- {summary['n_transitions']} transitions; ridge λ = {summary['ridge']:g}; "
        f"{summary['n_skills_stable']} of {summary['n_skills_fitted']} fitted skills stable, covering "
        f"{100 * summary['stable_transition_fraction']:.1f}% of the fitted transitions",
        "",
        "| skill | transitions | ρ(A − BK) | stable | ρ(A) | fit RMS residual | R² | ‖z* − g‖ |"
        " largest |eigenvalues| |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in summary["skills"]:
        moduli = sorted((abs(complex(*v)) for v in r["eigenvalues"]), reverse=True)[:3]
        r2 = "–" if r["r2"] is None else f"{r['r2']:.3f}"
        gap = "–" if r["equilibrium_gap"] is None else f"{r['equilibrium_gap']:.3f}"
        lines.append(
            f"| {r['skill']} | {r['n_transitions']} | {r['spectral_radius']:.3f} | "
            f"{'yes' if r['stable'] else 'no'} | {r['open_loop_spectral_radius']:.3f} | "
            f"{r['residual_rms']:.4f} | {r2} | {gap} | {', '.join(f'{m:.3f}' for m in moduli)} |"
        )
    if summary["skipped"]:
        skipped = ", ".join(f"{c} ({n})" for c, n in summary["skipped"].items())
        lines += [
            "",
            f"Skipped (fewer than {summary['min_transitions_per_skill']} transitions): {skipped}.",
        ]
    return "\n".join(lines) + "\n"


def write_stability_report(
    episodes: Sequence[EpisodeLatents],
    goals: np.ndarray,
    gains: np.ndarray,
    output_dir: Path,
    header: dict[str, str],
    ridge: float = 1e-4,
) -> dict[str, Path]:
    output_dir.mkdir(parents=True, exist_ok=True)
    summary = stability_summary(episodes, goals, gains, ridge)
    paths = {"json": output_dir / "stability.json", "md": output_dir / "stability.md"}
    paths["json"].write_text(json.dumps({"header": header, **summary}, indent=2))
    paths["md"].write_text(stability_markdown(summary, header))
    return paths

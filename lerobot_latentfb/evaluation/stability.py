"""Stability analysis of §IV-F ("Robustness and Stability"): per-skill linear latent dynamics, the closed
loop of each latent feedback controller, and Fréchet distances between latent-state distributions.

Pure functions on numpy arrays. Symbols: N samples, S latent dim, A action dim, C skills.
"""

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from lerobot_latentfb.errors import LatentFBError


@dataclass
class LinearFit:
    """z_{t+1} ≈ A z_t + B u_t, fitted on `n_samples` transitions."""

    A: np.ndarray  # (S, S)
    B: np.ndarray  # (S, A)
    n_samples: int
    residual_rms: float  # sqrt of the mean squared residual over samples and latent dims
    r2: float  # 1 − SS_res / SS_tot of z_{t+1} (nan when z_{t+1} is constant)


@dataclass
class SkillStability:
    """The closed loop of one skill's controller u = K_c (g_c − z) on its fitted latent dynamics."""

    skill: int
    fit: LinearFit
    eigenvalues: np.ndarray  # (S,) complex eigenvalues of A_c − B_c K_c
    spectral_radius: float  # max |eigenvalue|; stable iff < 1
    open_loop_spectral_radius: float  # ρ(A_c): stability of the latent dynamics without the controller
    stable: bool
    equilibrium_gap: float | None  # ‖z*_c − g_c‖ for the closed loop's fixed point z*_c (None if singular)


def min_samples(latent_dim: int, action_dim: int) -> int:
    """Transitions needed to fit one skill: S + A unknowns per output row, plus one."""
    return latent_dim + action_dim + 1


def check_transitions(z: np.ndarray, u: np.ndarray, z_next: np.ndarray) -> None:
    """z (N, S), u (N, A), z_next (N, S) with one N; else a LatentFBError."""
    z, u, z_next = np.asarray(z), np.asarray(u), np.asarray(z_next)
    if z.ndim != 2 or u.ndim != 2 or z_next.shape != z.shape or len(u) != len(z):
        raise LatentFBError(
            "z, u, z_next",
            "arrays (N, S), (N, A), (N, S) with the same N",
            f"shapes {z.shape}, {u.shape}, {z_next.shape}",
            "pass one row per transition (z_t, u_t, z_{t+1})",
        )


def fit_linear_dynamics(
    z: np.ndarray, u: np.ndarray, z_next: np.ndarray, ridge: float = 1e-4, skill: int | None = None
) -> LinearFit:
    """Ridge least squares for z_{t+1} = A z_t + B u_t (the per-skill latent dynamics of §IV-F).

    With X = [z u] (N, S+A) and Y = z_next (N, S): [A B]ᵀ = (XᵀX + λ I)⁻¹ XᵀY, minimising
    Σ_t ‖z_{t+1} − A z_t − B u_t‖² + λ (‖A‖²_F + ‖B‖²_F). The paper writes z_t = A z_{t−1} + B u_t; here
    u_t is the action recorded with z_t, which takes the state to z_{t+1} (LeRobot's frame convention).
    Fewer than S + A + 1 samples raise a LatentFBError naming `skill` and the count.
    """
    check_transitions(z, u, z_next)
    n, s = z.shape
    a = u.shape[1]
    if n < min_samples(s, a):
        raise LatentFBError(
            f"skill {skill}" if skill is not None else "z",
            f"at least S + A + 1 = {min_samples(s, a)} transitions to fit A (S×S) and B (S×A)",
            f"{n} transitions",
            "use more episodes, or read the skill as unused",
        )
    x = np.concatenate([z, u], axis=1).astype(np.float64)
    y = np.asarray(z_next, dtype=np.float64)
    theta = np.linalg.solve(x.T @ x + ridge * np.eye(s + a), x.T @ y)  # (S+A, S)
    residual = y - x @ theta
    ss_tot = ((y - y.mean(0)) ** 2).sum()
    r2 = 1.0 - (residual**2).sum() / ss_tot if ss_tot > 0 else float("nan")
    return LinearFit(
        A=theta[:s].T,
        B=theta[s:].T,
        n_samples=n,
        residual_rms=float(np.sqrt((residual**2).mean())),
        r2=float(r2),
    )


def closed_loop_matrix(A: np.ndarray, B: np.ndarray, K: np.ndarray) -> np.ndarray:
    """M = A − B K: the closed loop of z_{t+1} = A z_t + B u_t under the latent law u_t = K (g − z_t).

    Substituting the law gives z_{t+1} = (A − B K) z_t + B K g. Its fixed point z* solves
    (I − A + B K) z* = B K g, and the error e_t = z_t − z* evolves as e_{t+1} = (A − B K) e_t. In discrete
    time the loop is (asymptotically) stable iff the spectral radius ρ(A − B K) < 1. (§IV-F writes
    A + BK with "negative real parts", the continuous-time test for a gain of the opposite sign
    convention u = K z; for this discrete-time model and the paper's law u = K(g − z) the criterion is
    ρ(A − BK) < 1.) Shapes: A (S, S), B (S, A), K (A, S) → (S, S).
    """
    return A - B @ K


def spectral_radius(M: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def skill_stability(fit: LinearFit, goal: np.ndarray, gain: np.ndarray, skill: int) -> SkillStability:
    """Closed-loop eigenvalues, spectral radius and fixed point of skill `skill` (goal (S,), gain (A, S))."""
    M = closed_loop_matrix(fit.A, fit.B, gain)
    eigenvalues = np.linalg.eigvals(M)
    rho = float(np.max(np.abs(eigenvalues)))
    try:
        fixed_point = np.linalg.solve(np.eye(len(M)) - M, fit.B @ gain @ goal)
        gap = float(np.linalg.norm(fixed_point - goal))
    except np.linalg.LinAlgError:  # an eigenvalue exactly 1: no unique fixed point
        gap = None
    return SkillStability(
        skill=skill,
        fit=fit,
        eigenvalues=eigenvalues,
        spectral_radius=rho,
        open_loop_spectral_radius=spectral_radius(fit.A),
        stable=rho < 1.0,
        equilibrium_gap=gap,
    )


def analyse_skills(
    z: np.ndarray,
    u: np.ndarray,
    z_next: np.ndarray,
    skills: np.ndarray,
    goals: np.ndarray,
    gains: np.ndarray,
    ridge: float = 1e-4,
) -> tuple[list[SkillStability], dict[int, int]]:
    """Fit and analyse every skill c on the transitions with c_t = c (the skill active at z_t).

    goals (C, S), gains (C, A, S). Returns the analyses of the skills with at least S + A + 1
    transitions and {skill: count} of the others (skipped, count ≥ 0). Raises a LatentFBError when no
    skill has enough transitions.
    """
    check_transitions(z, u, z_next)
    skills = np.asarray(skills)
    n_skills, s = goals.shape
    shapes_ok = skills.shape == (len(z),) and gains.shape == (n_skills, u.shape[1], s) and z.shape[1] == s
    if not shapes_ok or not np.issubdtype(skills.dtype, np.integer) or not np.all((skills >= 0) & (skills < n_skills)):
        raise LatentFBError(
            "skills, goals, gains",
            f"skills ({len(z)},) in [0, C), goals (C, {z.shape[1]}), gains (C, {u.shape[1]}, {z.shape[1]})",
            f"shapes {skills.shape}, {goals.shape}, {gains.shape}",
            "pass the skill active at each z_t and the policy's goals_and_gains()",
        )
    counts = np.bincount(skills, minlength=n_skills)
    needed = min_samples(s, u.shape[1])
    results = []
    for c in np.flatnonzero(counts >= needed):
        mask = skills == c
        fit = fit_linear_dynamics(z[mask], u[mask], z_next[mask], ridge, skill=int(c))
        results.append(skill_stability(fit, goals[c], gains[c], int(c)))
    skipped = {int(c): int(counts[c]) for c in np.flatnonzero(counts < needed)}
    if not results:
        best = int(counts.argmax())
        raise LatentFBError(
            f"skill {best}",
            f"at least S + A + 1 = {needed} transitions for some skill",
            f"{counts[best]} transitions for the most used skill",
            "use more (or longer) episodes",
        )
    return results, skipped


# --- Fréchet distance between latent-state distributions (§IV-F, Fig. 6) ---------------------------


def gaussian_fit(samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample mean (S,) and unbiased covariance (S, S) of samples (N, S), N ≥ 2."""
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim != 2 or len(x) < 2:
        raise LatentFBError(
            "samples", "an array (N, S) with N ≥ 2", f"shape {x.shape}", "pass at least two latent states"
        )
    return x.mean(0), np.cov(x, rowvar=False).reshape(x.shape[1], x.shape[1])


def frechet_distance(mu1: np.ndarray, cov1: np.ndarray, mu2: np.ndarray, cov2: np.ndarray) -> float:
    """Squared Fréchet (2-Wasserstein) distance between N(μ1, Σ1) and N(μ2, Σ2), as in FID:

        d² = ‖μ1 − μ2‖² + tr(Σ1 + Σ2 − 2 (Σ1 Σ2)^{1/2}).

    In 1-D this is (μ1 − μ2)² + (σ1 − σ2)². The matrix square root is scipy.linalg.sqrtm; for singular
    covariances (fewer samples than dims: sqrtm warns or fails) a 1e-6 ridge is added, as pytorch-fid does.
    """
    diff = np.asarray(mu1, dtype=np.float64) - np.asarray(mu2, dtype=np.float64)
    cov1, cov2 = np.atleast_2d(cov1).astype(np.float64), np.atleast_2d(cov2).astype(np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("error", scipy.linalg.LinAlgWarning)
        try:
            covmean = scipy.linalg.sqrtm(cov1 @ cov2)
            singular = not np.isfinite(covmean).all()
        except scipy.linalg.LinAlgWarning:
            singular = True
    if singular:
        offset = 1e-6 * np.eye(len(cov1))
        covmean = scipy.linalg.sqrtm((cov1 + offset) @ (cov2 + offset))
    d2 = diff @ diff + np.trace(cov1) + np.trace(cov2) - 2 * np.trace(covmean.real)
    return max(float(d2), 0.0)  # d² ≥ 0; only round-off makes it negative


def frechet_distance_samples(x: np.ndarray, y: np.ndarray) -> float:
    """Fréchet distance between Gaussians fitted to two sample sets (N1, S) and (N2, S)."""
    return frechet_distance(*gaussian_fit(x), *gaussian_fit(y))


def frechet_per_step(rollouts: Sequence[np.ndarray], demos: Sequence[np.ndarray], min_episodes: int = 2) -> np.ndarray:
    """Fréchet distance at each time step t between the latents {z_t} of rollout episodes and of demo
    episodes (the curves of Fig. 6). Each episode is (T_i, S); at step t only episodes longer than t
    count, and the curve stops at the first t where either side has fewer than `min_episodes` (≥ 2)."""
    if min_episodes < 2:
        raise LatentFBError("min_episodes", "an integer ≥ 2", repr(min_episodes), "pass 2 or more")
    distances = []
    for t in range(max(len(e) for e in [*rollouts, *demos])):
        rollout_t = [e[t] for e in rollouts if len(e) > t]
        demo_t = [e[t] for e in demos if len(e) > t]
        if min(len(rollout_t), len(demo_t)) < min_episodes:
            break
        distances.append(frechet_distance_samples(np.stack(rollout_t), np.stack(demo_t)))
    return np.asarray(distances)

"""Latent dynamics fits, closed-loop stability and Fréchet distances against known systems."""

import numpy as np
import pytest

from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation import stability as st

A_TRUE = np.diag([1.0, 0.9, 1.1])  # one marginal, one stable, one unstable mode


def transitions(A, B, n, rng, noise=0.0):
    z = rng.standard_normal((n, A.shape[0]))
    u = rng.standard_normal((n, B.shape[1]))
    return z, u, z @ A.T + u @ B.T + noise * rng.standard_normal((n, A.shape[0]))


def test_fit_recovers_a_linear_system_and_its_eigenvalues():
    rng = np.random.default_rng(0)
    A = np.array([[0.9, 0.2, 0.0], [-0.2, 0.9, 0.0], [0.0, 0.0, 0.5]])  # eigenvalues 0.9 ± 0.2i, 0.5
    B = rng.standard_normal((3, 2))
    fit = st.fit_linear_dynamics(*transitions(A, B, 500, rng, noise=1e-3), ridge=1e-8)
    np.testing.assert_allclose(fit.A, A, atol=1e-3)
    np.testing.assert_allclose(fit.B, B, atol=1e-3)
    eig = np.sort_complex(np.linalg.eigvals(fit.A))
    np.testing.assert_allclose(eig, np.sort_complex(np.array([0.5, 0.9 - 0.2j, 0.9 + 0.2j])), atol=2e-3)
    assert fit.residual_rms == pytest.approx(1e-3, rel=0.1)
    assert fit.r2 > 0.999 and fit.n_samples == 500


def test_closed_loop_of_the_latent_feedback_law():
    # u = K (g − z) with B = I, K = ½ I: A − BK = diag(0.5, 0.4, 0.6), stable, ρ = 0.6.
    fit = st.LinearFit(A=A_TRUE, B=np.eye(3), n_samples=10, residual_rms=0.0, r2=1.0)
    goal = np.array([1.0, 2.0, -1.0])
    result = st.skill_stability(fit, goal, 0.5 * np.eye(3), skill=3)
    np.testing.assert_allclose(np.sort(result.eigenvalues.real), [0.4, 0.5, 0.6])
    assert result.spectral_radius == pytest.approx(0.6) and result.stable
    assert result.open_loop_spectral_radius == pytest.approx(1.1)
    # Fixed point (I − A + K) z* = K g: z*_i = 0.5 g_i / (1.5 − a_i) → (g0, g1 / 1.2, g2 / 0.8).
    z_star = np.array([1.0, 2.0 / 1.2, -1.0 / 0.8])
    assert result.equilibrium_gap == pytest.approx(np.linalg.norm(z_star - goal))
    # No feedback: the open loop, unstable through the 1.1 mode.
    assert not st.skill_stability(fit, goal, np.zeros((3, 3)), skill=3).stable


def test_analyse_skills_fits_each_skill_and_skips_sparse_ones():
    rng = np.random.default_rng(1)
    B = np.eye(3)[:, :2]  # S = 3, A = 2 → 6 transitions needed per skill
    z0, u0, n0 = transitions(A_TRUE, B, 50, rng)
    z1, u1, n1 = transitions(0.5 * np.eye(3), B, 40, rng)
    z2, u2, n2 = transitions(np.eye(3), B, 5, rng)  # too few for skill 2
    z, u, z_next = (np.concatenate(parts) for parts in ((z0, z1, z2), (u0, u1, u2), (n0, n1, n2)))
    skills = np.repeat([0, 1, 2], [50, 40, 5])
    goals, gains = np.zeros((4, 3)), np.zeros((4, 2, 3))
    results, skipped = st.analyse_skills(z, u, z_next, skills, goals, gains, ridge=1e-8)
    assert [r.skill for r in results] == [0, 1] and skipped == {2: 5, 3: 0}
    np.testing.assert_allclose(results[0].fit.A, A_TRUE, atol=1e-6)
    assert results[0].spectral_radius == pytest.approx(1.1) and not results[0].stable
    assert results[1].spectral_radius == pytest.approx(0.5) and results[1].stable


def test_too_few_samples_names_the_skill_and_count():
    rng = np.random.default_rng(2)
    with pytest.raises(LatentFBError, match=r"skill 7.*found 5 transitions"):
        st.fit_linear_dynamics(*transitions(A_TRUE, np.eye(3)[:, :2], 5, rng), skill=7)
    z, u, z_next = transitions(A_TRUE, np.eye(3)[:, :2], 5, rng)
    with pytest.raises(LatentFBError, match=r"skill 0"):
        st.analyse_skills(z, u, z_next, np.zeros(5, dtype=int), np.zeros((2, 3)), np.zeros((2, 2, 3)))


def test_bad_shapes():
    rng = np.random.default_rng(3)
    z, u, z_next = transitions(A_TRUE, np.eye(3), 20, rng)
    with pytest.raises(LatentFBError, match="z, u, z_next"):
        st.fit_linear_dynamics(z, u[:-1], z_next)
    with pytest.raises(LatentFBError, match="skills, goals, gains"):
        st.analyse_skills(z, u, z_next, np.full(20, 5), np.zeros((2, 3)), np.zeros((2, 3, 3)))


def test_frechet_closed_form_1d_and_diagonal():
    # 1-D: (μ1 − μ2)² + (σ1 − σ2)² = (1 − 4)² + (2 − 3)² = 10
    assert st.frechet_distance(np.array([1.0]), np.array([[4.0]]), np.array([4.0]), np.array([[9.0]])) == (
        pytest.approx(10.0)
    )
    # Diagonal: Σ_i (μ1i − μ2i)² + (σ1i − σ2i)² = (0 + 1) + ((1 − 2)² + (3 − 1)²) = 6
    mu1, mu2 = np.array([0.0, 1.0]), np.array([0.0, 0.0])
    cov1, cov2 = np.diag([1.0, 9.0]), np.diag([4.0, 1.0])
    assert st.frechet_distance(mu1, cov1, mu2, cov2) == pytest.approx(6.0)


def test_frechet_matches_the_symmetric_form_for_full_covariances():
    rng = np.random.default_rng(4)
    m1, m2 = rng.standard_normal((2, 4, 4))
    cov1, cov2 = m1 @ m1.T + 0.1 * np.eye(4), m2 @ m2.T + 0.1 * np.eye(4)

    def psd_sqrt(m):
        w, v = np.linalg.eigh(m)
        return v @ np.diag(np.sqrt(np.clip(w, 0, None))) @ v.T

    root1 = psd_sqrt(cov1)
    expected = np.trace(cov1 + cov2 - 2 * psd_sqrt(root1 @ cov2 @ root1))
    assert st.frechet_distance(np.zeros(4), cov1, np.zeros(4), cov2) == pytest.approx(expected)


def test_frechet_is_about_zero_for_the_same_distribution():
    rng = np.random.default_rng(5)
    chol = np.array([[1.0, 0.0, 0.0], [0.5, 1.0, 0.0], [0.2, -0.3, 0.5]])
    x, y = (rng.standard_normal((20000, 3)) @ chol.T + 1.0 for _ in range(2))
    assert st.frechet_distance_samples(x, x) == pytest.approx(0.0, abs=1e-9)
    assert st.frechet_distance_samples(x, y) < 2e-3


def test_frechet_per_step_of_shifted_rollouts():
    rng = np.random.default_rng(6)
    demos = [rng.standard_normal((6, 2)) for _ in range(5)]
    shift = np.array([0.3, -0.4])  # same covariance at each step, mean moved by ‖shift‖² = 0.25
    rollouts = [d + shift for d in demos[:4]] + [demos[4][:3] + shift]
    curve = st.frechet_per_step(rollouts, demos)
    assert curve.shape == (6,)
    np.testing.assert_allclose(curve[:3], 0.25, atol=1e-12)
    # Steps 3..5 compare 4 rollouts with 5 demos: not a pure shift any more, but computed.
    assert np.isfinite(curve).all()
    # With a single long rollout the curve stops where fewer than 2 rollouts remain.
    assert st.frechet_per_step([demos[0][:2], demos[1]], demos).shape == (2,)


def test_gaussian_fit_needs_two_samples():
    with pytest.raises(LatentFBError, match="samples"):
        st.gaussian_fit(np.zeros((1, 3)))

"""The paper's equations, one small pure function each (tensors in, tensors out, log space).

Symbols: C skills, S latent dim, A action dim, D observation dim; leading dims (N samples, B batch)
broadcast. Standard deviations are always softplus(raw) + floor.
"""

import math

import torch
import torch.nn.functional as F
from torch import Tensor

LOG_2PI = math.log(2 * math.pi)


def positive_std(raw: Tensor, floor: float) -> Tensor:
    """σ = softplus(raw) + floor (used for σ(o), σ_z, Σ_dec, σ_u)."""
    return F.softplus(raw) + floor


def diag_gaussian_log_prob(x: Tensor, mean: Tensor, std: Tensor) -> Tensor:
    """log N(x | mean, diag(std²)), summed over the last dim (p(o|z), p(u|δ,z) of §III-B.3)."""
    return (-0.5 * ((x - mean) / std) ** 2 - std.log() - 0.5 * LOG_2PI).sum(-1)


def feedback_law(z: Tensor, goals: Tensor, gains: Tensor) -> Tensor:
    """Eq. 2 per skill: u_c = K_c (g_c − z).

    z (..., S), goals G (C, S), gains K (C, A, S) → (..., C, A).
    """
    error = goals - z.unsqueeze(-2)  # (..., C, S)
    return torch.einsum("cas,...cs->...ca", gains, error)


def windowed_integral(window: Tensor, valid: Tensor, goals: Tensor, limit: float) -> Tensor:
    """The latent PI controller's integral of each skill (the authors' follow-up; not in the paper):

        I_c = clamp(Σ_τ m_τ (g_c − z_τ), −limit, limit)      (each latent dimension: anti-windup)

    discrete, over the last W latents z_τ (..., W, S), current one last, with m_τ ∈ {0, 1} (`valid`, (..., W)): 0
    for a step before the episode's start or before a reset. Finite (W) memory, so that training windows of W
    frames and execution see the same sum. Computed as n·g_c − Σ_τ m_τ z_τ with n = Σ_τ m_τ, one sum for all
    C skills. goals G (C, S) → (..., C, S).
    """
    n = valid.sum(-1)[..., None, None]  # (..., 1, 1)
    total = valid.unsqueeze(-2) @ window  # (..., 1, W) · (..., W, S) = Σ_τ m_τ z_τ (..., 1, S), one op per control step
    return (n * goals - total).clamp(-limit, limit)


def pi_feedback_law(z: Tensor, integral: Tensor, goals: Tensor, gains: Tensor, gains_integral: Tensor) -> Tensor:
    """Each skill as a latent PI controller: u_c = K_c (g_c − z) + K^I_c I_c (eq. 2 plus the integral path).

    z (..., S), integral I (..., C, S) (`windowed_integral`), goals (C, S), gains K and K^I (C, A, S) → (..., C, A).
    """
    return feedback_law(z, goals, gains) + torch.einsum("cas,...cs->...ca", gains_integral, integral)


def linear_to_feedback_law(weight: Tensor, bias: Tensor) -> tuple[Tensor, Tensor]:
    """Eq. 2: read a linear layer u = W z + b as u = K (g − z) with K = −W, g = −W⁺ b.

    weight (..., A, S), bias (..., A) → gain K (..., A, S), goal g (..., S). Exact when W has full row
    rank (A ≤ S), because then W W⁺ = I and K(g − z) = W W⁺ b + W z = W z + b.
    """
    goal = -(torch.linalg.pinv(weight) @ bias.unsqueeze(-1)).squeeze(-1)
    return -weight, goal


def skill_log_posterior(skill_log_prior: Tensor, action_log_lik: Tensor) -> Tensor:
    """The analytic posterior of §III-B.3 ("Variational Inference"), by Bayes' rule in log space:

    log q(δ=c|z,u) = log p(u|δ=c,z) + log p(δ=c|z) − log Σ_c' p(u|δ=c',z) p(δ=c'|z).
    Both inputs (..., C) → (..., C).
    """
    joint = action_log_lik + skill_log_prior
    return joint - torch.logsumexp(joint, dim=-1, keepdim=True)


def kl_diag_gaussians_per_dim(mean_q: Tensor, std_q: Tensor, mean_p: Tensor, std_p: Tensor) -> Tensor:
    """KL(N(mean_q, std_q²) ‖ N(mean_p, std_p²)) of each dimension of diagonal Gaussians (..., S) → (..., S)."""
    var_ratio = (std_q / std_p) ** 2
    return 0.5 * (var_ratio + ((mean_q - mean_p) / std_p) ** 2 - 1 - var_ratio.log())


def kl_diag_gaussians(mean_q: Tensor, std_q: Tensor, mean_p: Tensor, std_p: Tensor) -> Tensor:
    """KL(N(mean_q, std_q²) ‖ N(mean_p, std_p²)) for diagonal Gaussians, summed over the last dim.

    The KL(q(z|o) ‖ p(z)) term of eq. 14.
    """
    return kl_diag_gaussians_per_dim(mean_q, std_q, mean_p, std_p).sum(-1)


def free_bits_kl(kl_per_dim: Tensor, free_bits: float) -> Tensor:
    """Free bits (Kingma et al. 2016, "Improved Variational Inference with Inverse Autoregressive Flow", appendix C.8;
    not in the paper, issue 17): the KL term a training batch minimises is

        Σ_d max(λ, mean_b KL_bd)

    so a latent dimension whose batch-mean KL is below λ nats feels no pull towards the prior. Returned per sample
    (B, S) → (B,): KL_bd where dimension d's batch mean is ≥ λ, else λ, so that the batch mean (the loss LeRobot
    minimises) is exactly the sum above, and the gradient of a dimension under λ is zero."""
    active = kl_per_dim.mean(0, keepdim=True) >= free_bits  # (1, S)
    return torch.where(active, kl_per_dim, torch.full_like(kl_per_dim, free_bits)).sum(-1)


def skill_balance_weights(posterior: Tensor, beta: float) -> Tensor:
    """Per-datapoint weights of KL(q(δ|z,u) ‖ p(δ|z)) that lift rare skills (not in the paper; issue "No collapsed
    seed", a switcher for rare decisions): with n_c = mean_b q(δ=c|z_b,u_b) the batch's soft usage of skill c,

        w_b ∝ Σ_c q(δ=c|z_b,u_b) · n_c^(−β),   normalised to mean_b w_b = 1,

    so β = 0 gives 1 everywhere (eq. 14) and β = 1 weighs each skill's frames by its inverse usage (class-balanced
    cross-entropy). posterior (B, C), detached by the caller → (B,)."""
    usage = posterior.mean(0).clamp_min(torch.finfo(posterior.dtype).tiny)
    weights = (posterior * usage.pow(-beta)).sum(-1)
    return weights / weights.mean()


def goal_descent_penalty(z_previous: Tensor, z: Tensor, goals: Tensor, responsibility: Tensor,
                         valid: Tensor) -> Tensor:  # fmt: skip
    """A Lyapunov-style condition on a demo transition (not in the paper; issue "No collapsed seed", goal-reaching
    skills): under eq. 2 the law K_c(g_c − z) vanishes only at z = g_c, so a skill stops where its latent reaches its
    goal. With V_c(z) = ‖g_c − z‖², the frame's active skills should not move the latent away from their goals:

        penalty_b = valid_b · Σ_c r_{b,c} · max(0, V_c(z_b) − V_c(z_previous_b)),

    z_previous (B, S) and z (B, S) the latents of frames t − 1 and t, goals (C, S), r (B, C) the skills' shares at
    frame t (the posterior, detached by the caller), valid (B,) 1 where frame t − 1 is in the episode → (B,)."""
    v_now = (goals.unsqueeze(0) - z.unsqueeze(-2)).pow(2).sum(-1)  # (B, C)
    v_before = (goals.unsqueeze(0) - z_previous.unsqueeze(-2)).pow(2).sum(-1)
    return valid * (responsibility * torch.relu(v_now - v_before)).sum(-1)


def kl_warmup_factor(step: int, steps: int) -> float:
    """KL warm-up (Bowman et al. 2016, "Generating Sentences from a Continuous Space"; not in the paper, issue 17): the
    KL(z) weight at training step t ≥ 1 is β_t = min(1, t / N) times its own, so early steps fit the actions and the
    reconstruction before the prior pulls q(z|o) in. N = 0: 1 (off)."""
    return 1.0 if steps <= 0 else min(1.0, step / steps)


def kmeans_plusplus(points: Tensor, k: int) -> Tensor:
    """k-means++ seeding (Arthur & Vassilvitskii 2007) with torch's global generator: the first centre a uniform
    draw of the points (P, S), each next one a draw ∝ its squared distance to the nearest chosen centre → (k, S)."""
    centres = [points[torch.randint(len(points), ())]]
    for _ in range(k - 1):
        nearest = torch.cdist(points, torch.stack(centres)).min(-1).values ** 2
        weights = nearest if nearest.sum() > 0 else torch.ones_like(nearest)  # all points on the centres: uniform
        centres.append(points[torch.multinomial(weights, 1)[0]])
    return torch.stack(centres)


def lloyd(points: Tensor, centres: Tensor, iterations: int) -> Tensor:
    """Lloyd's k-means iterations: each point (P, S) to its nearest centre (k, S), each centre to the mean of its
    points; a centre that gets none stays where it is. → (k, S)."""
    for _ in range(iterations):
        assign = torch.cdist(points, centres).argmin(-1)  # (P,)
        one_hot = F.one_hot(assign, len(centres)).to(points.dtype)  # (P, k)
        counts = one_hot.sum(0)  # (k,)
        sums = one_hot.T @ points  # (k, S)
        centres = torch.where(counts[:, None] > 0, sums / counts.clamp(min=1)[:, None], centres)
    return centres


def kl_categorical(log_q: Tensor, log_p: Tensor) -> Tensor:
    """KL(q ‖ p) = Σ_c q_c (log q_c − log p_c) for log-probabilities (..., C) → (...).

    The KL(q(δ|z,u) ‖ p(δ|z)) term of eq. 14 (not detached: both sides get gradients).
    """
    return (log_q.exp() * (log_q - log_p)).sum(-1)


def elbo_terms(obs_log_lik: Tensor, action_log_lik: Tensor, skill_log_prior: Tensor, kl_z: Tensor) -> dict[str, Tensor]:
    """The four terms of the ELBO, eq. 14, per datapoint, with exact sums over δ.

    obs_log_lik log p(o|z) (N, B), action_log_lik log p(u|δ=c,z) (N, B, C) and skill_log_prior
    log p(δ=c|z) (N, B, C) are evaluated at N reparameterised samples z ~ q(z|o), over which the
    expectations E_q(z) are averaged; kl_z = KL(q(z|o) ‖ p(z)) (B,) is analytic.
    Returns (B,) tensors: recon, action (E[Σ_c q(δ=c|z,u) log p(u|δ=c,z)]), kl_z, kl_delta.
    ELBO = recon + action − kl_z − kl_delta.
    """
    log_post = skill_log_posterior(skill_log_prior, action_log_lik)
    action = (log_post.exp() * action_log_lik).sum(-1)
    kl_delta = kl_categorical(log_post, skill_log_prior)
    return {
        "recon": obs_log_lik.mean(0),
        "action": action.mean(0),
        "kl_z": kl_z,
        "kl_delta": kl_delta.mean(0),
    }


def mixture_log_likelihood(log_weights: Tensor, component_log_lik: Tensor) -> Tensor:
    """Eq. 1 (MDN): log p(u|z) = log Σ_i π_i(z) N(u | μ_i(z), Σ_i(z)); inputs (..., C) → (...).

    With the exact posterior q(δ|z,u) of §III-B.3, the switching part of eq. 14 equals this value:
    E_q[log p(u|δ,z)] − KL(q(δ|z,u) ‖ p(δ|z)) = log p(u|z) (tested in tests/test_equations.py).
    """
    return torch.logsumexp(log_weights + component_log_lik, dim=-1)


def ema_decay(step: int, decay: float) -> float:
    """The decay of the weights' moving average at optimizer step `step` ≥ 1 (not in the paper; issue 17):

        d_t = min(d, (1 + t) / (10 + t))

    TensorFlow's `ExponentialMovingAverage(num_updates=t)` warm-up: the first averages follow the weights instead of
    holding the random initialisation for ~1 / (1 − d) steps."""
    return min(decay, (1.0 + step) / (10.0 + step))


def ema_update(average: Tensor, value: Tensor, decay: float) -> Tensor:
    """One step of the weights' exponential moving average: θ̄_t = d_t θ̄_{t−1} + (1 − d_t) θ_t."""
    return decay * average + (1.0 - decay) * value

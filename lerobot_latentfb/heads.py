"""Action heads on the backbone features h: the skill heads (latentfb, mdn_fb, mdn) and BC.

The three skill heads share one class because they differ in exactly the two ablation switches:
  - FB: component means are feedback laws K_c(g_c − z) (`mdn_fb`, `latentfb`) or free μ_c(z) (`mdn`);
  - SW: the probabilistic switching model of §III-B.3 — stochastic z ~ q(z|o), prior p(z), decoder
    p(o|z), trained on −ELBO (eq. 14) (`latentfb`) — or a deterministic z = μ(o) trained on the MDN
    likelihood, eq. 1 (`mdn_fb`, `mdn`).
"""

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch import distributions as D

from lerobot_latentfb import equations as eq
from lerobot_latentfb.backbones import mlp
from lerobot_latentfb.configuration_latentfb import LatentFBConfig
from lerobot_latentfb.errors import LatentFBError

SOFTPLUS_INV_ONE = math.log(math.e - 1)  # raw value whose softplus is 1: unit prior std at init
PRUNE_DECAY = 0.99  # the running mean of the skills' posterior mass spans ~100 training batches
KMEANS_ITERATIONS = 25  # Lloyd's iterations of goal_init=kmeans: a fixed count, so the placement is one seeded draw


@dataclass
class SkillInference:
    """What the policy thinks is going on for a batch of observations (and optionally actions)."""

    z: Tensor  # (B, S) latent state used (encoder mean unless sampling was asked for)
    skill_prior: Tensor  # (B, C) p(δ|z), the switcher
    skill_posterior: Tensor | None  # (B, C) q(δ|z,u), None when no actions were given
    skill: Tensor  # (B,) argmax of the posterior when actions are given, else of the prior


class SkillHead(nn.Module):
    """p(u|z) = Σ_c p(δ=c|z) N(u | mean_c(z), σ_u(z, c)) on a latent z encoded from h."""

    def __init__(self, config: LatentFBConfig, feature_dim: int, obs_dim: int):
        super().__init__()
        c, s, a = config.n_skills, config.latent_dim, config.action_dim
        self.n_skills, self.latent_dim, self.action_dim = c, s, a
        self.variational = config.head == "latentfb"
        self.feedback = config.head in ("latentfb", "mdn_fb")
        self.tanh_means = config.mdn_tanh_means and not self.feedback
        self.floor = config.std_floor
        self.action_floor = config.action_std_floor
        self.n_samples = config.n_latent_samples
        self.weights = {
            "recon": config.recon_weight,
            "action": config.action_weight,
            "kl_z": config.kl_z_weight,
            "kl_delta": config.kl_delta_weight,
        }

        # q(z|o): mean μ(o) and (variational only) the raw std from the trunk features; two layers, so that
        # execution computes the mean alone.
        self.encoder = nn.Linear(feature_dim, s)
        if self.variational:
            self.encoder_raw_std = nn.Linear(feature_dim, s)
        # f_switcher: one linear layer on z (paper's FetchPush setup), or an MLP (switcher_hidden_dims)
        self.switcher = mlp(s, config.switcher_hidden_dims, c) if config.switcher_hidden_dims else nn.Linear(s, c)
        self.action_std = nn.Linear(s, c * a)  # σ_u(z, c)
        if self.feedback:
            self.goals = nn.Parameter(torch.randn(c, s))  # G ∈ R^{C×S}, on the prior's scale
            self.gains = nn.Parameter(torch.randn(c, a, s) / math.sqrt(s))  # K ∈ R^{C×A×S}
        else:
            self.means = nn.Linear(s, c * a)  # eq. 1: free means μ_c(z)
        self.pi = config.controller == "pi"  # (feedback heads only: the config checks it)
        if self.pi:
            # created after every P parameter, so the P parameters draw the same initial values as without it
            self.gains_integral = nn.Parameter(torch.zeros(c, a, s))  # K^I ∈ R^{C×A×S}: 0 at init, the P law
            self.integral_limit, self.window_length = config.integral_limit, config.integral_window
            self.reset_on_switch = config.integral_switch == "reset"
        self.prune = config.skill_prune_mass > 0
        if self.prune:  # buffers only when pruning, so every other checkpoint keeps its state dict
            self.prune_mass, self.prune_after = config.skill_prune_mass, config.skill_prune_after
            self.register_buffer("skill_mass", torch.full((c,), 1.0 / c))  # running mean of q(δ=c|z,u) in training
            self.register_buffer("skill_alive", torch.ones(c, dtype=torch.bool))  # False: pruned for good
            self.register_buffer("prune_step", torch.zeros((), dtype=torch.long))  # training batches seen
        # Buffers only when on, so every other checkpoint keeps its state dict (the format fixtures).
        self.kl_free_bits, self.kl_warmup_steps = config.kl_free_bits, config.kl_warmup_steps
        self.switcher_balance = config.switcher_balance
        self.goal_descent_weight = config.goal_descent_weight  # (feedback heads, the P law: the config checks it)
        if self.kl_warmup_steps:
            self.register_buffer("kl_step", torch.zeros((), dtype=torch.long))  # training batches seen
        self.kmeans_goals = config.goal_init == "kmeans"  # (feedback heads only: the config checks it)
        if self.kmeans_goals:
            self.register_buffer("goals_pending", torch.ones((), dtype=torch.bool))  # False once G is placed
        if self.variational:
            self.prior_mean = nn.Parameter(torch.zeros(s))  # μ_z
            self.prior_raw_std = nn.Parameter(torch.full((s,), SOFTPLUS_INV_ONE))  # σ_z = softplus + floor
            self.decoder = mlp(s, tuple(reversed(config.hidden_dims)), obs_dim)  # f_dec
            self.decoder_raw_std = nn.Parameter(torch.zeros(obs_dim))  # Σ_dec, constant diagonal

    # --- the model's distributions -------------------------------------------------------------------
    def encode(self, h: Tensor) -> tuple[Tensor, Tensor | None]:
        """q(z|o) = N(mean, std²); std is None for the deterministic (non-SW) heads."""
        mean = self.encoder(h)
        if not self.variational:
            return mean, None
        return mean, eq.positive_std(self.encoder_raw_std(h), self.floor)

    def switch_logits(self, z: Tensor) -> Tensor:
        """f_switcher(z) (..., C); a pruned skill's logit is a large finite negative (its p(δ|z) underflows to 0 and
        0 · log 0 terms stay 0, where −inf would give NaN)."""
        logits = self.switcher(z)
        if self.prune:
            logits = logits.masked_fill(~self.skill_alive, torch.finfo(logits.dtype).min / 4)
        return logits

    @torch.no_grad()
    def track_mass(self, posterior: Tensor) -> None:
        """One training batch's posterior q(δ|z,u) (..., C) into the running mass; after the warm-up, prune each
        skill whose mass is below τ (never the heaviest one, so a skill always remains)."""
        mass = posterior.reshape(-1, self.n_skills).mean(0)
        self.skill_mass.mul_(PRUNE_DECAY).add_((1 - PRUNE_DECAY) * mass)
        self.prune_step += 1
        if self.prune_step > self.prune_after:
            alive = self.skill_alive & (self.skill_mass >= self.prune_mass)
            alive[self.skill_mass.argmax()] = True
            self.skill_alive.copy_(alive)

    def components(self, z: Tensor, integral: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """Log skill prior log p(δ|z) (..., C), component means and stds (..., C, A); with the PI controller's
        `integral` (..., C, S) the feedback means are the PI law."""
        log_prior = F.log_softmax(self.switch_logits(z), dim=-1)
        shape = (*z.shape[:-1], self.n_skills, self.action_dim)
        if self.feedback and integral is not None:
            means = eq.pi_feedback_law(z, integral, self.goals, self.gains, self.gains_integral)
        elif self.feedback:
            means = eq.feedback_law(z, self.goals, self.gains)
        else:
            means = self.means(z).view(shape)
            if self.tanh_means:
                means = torch.tanh(means)
        stds = eq.positive_std(self.action_std(z).view(shape), self.action_floor)
        return log_prior, means, stds

    def action_distribution(self, z: Tensor) -> D.MixtureSameFamily:
        """p(u|z) as a torch distribution (for users; the losses use the pure functions)."""
        log_prior, means, stds = self.components(z)
        return D.MixtureSameFamily(D.Categorical(logits=log_prior), D.Independent(D.Normal(means, stds), 1))

    def goals_and_gains(self) -> tuple[Tensor, Tensor]:
        """Each skill's latent goal g_c (C, S) and gain K_c (C, A, S).

        For `mdn`, read off the linear mean layer with eq. 2 (exact only without tanh and for A ≤ S).
        """
        if self.feedback:
            return self.goals, self.gains
        weight = self.means.weight.view(self.n_skills, self.action_dim, self.latent_dim)
        bias = self.means.bias.view(self.n_skills, self.action_dim)
        gains, goals = eq.linear_to_feedback_law(weight, bias)
        return goals, gains

    def integral(self, window: Tensor, valid: Tensor) -> Tensor:
        """Every skill's PI integral (..., C, S) over a window of latents (..., W, S) (`eq.windowed_integral`)."""
        return eq.windowed_integral(window, valid, self.goals, self.integral_limit)

    # --- training -----------------------------------------------------------------------------------
    def noise_shape(self, leading: tuple[int, ...]) -> tuple[int, ...] | None:
        """The shape of the standard normal ε the loss draws for z = μ + σ ε, for features h of shape (*leading, F):
        (N, B, S), or (N, B, W, S) for the PI controller's window; None for the deterministic heads (no draws)."""
        return (self.n_samples, *leading, self.latent_dim) if self.variational else None

    def loss(
        self,
        h: Tensor,
        obs: Tensor,
        action: Tensor,
        valid: Tensor | None = None,
        noise: Tensor | None = None,
        previous: tuple[Tensor, Tensor] | None = None,
    ) -> tuple[Tensor, dict]:
        """Per-sample loss (B,) and per-sample terms: −ELBO (eq. 14) for SW, else −eq. 1.

        `previous`: the features (B, F) of each sample's preceding frame and (B,) 1 where it is in the episode; with
        goal_descent_weight λ_V > 0 the loss adds λ_V · `equations.goal_descent_penalty` on the encoder means of the
        two frames, the skills weighted by the current frame's posterior (detached), logged as `goal_descent`.

        `noise`: the ε of `noise_shape`, drawn by the caller (a seed-batched run draws each member's from its own
        generator, outside the vectorised step); None draws it here from the global generator, the same numbers.

        controller=pi: `h` is (B, W, F), the features of W consecutive frames (current last), and `valid` (B, W)
        marks those inside the episode. Eq. 14 changes in its action term only: u_t's mean is the PI law, whose
        integral reads z_τ ~ q(z|o_τ) of every frame of the window (reparameterised, mean field over the window);
        log p(o_t|z_t), KL(q(z_t|o_t) ‖ p(z)) and the switching terms stay those of the current frame t.
        """
        window = None
        if self.pi:
            window, h = h, h[:, -1]
        mean, std = self.encode(h)
        if self.kmeans_goals and self.goals_pending and self.training and torch.is_grad_enabled():
            self.place_goals(mean.detach().reshape(-1, self.latent_dim))
        if not self.variational:
            integral = None if window is None else self.integral(self.encoder(window), valid)
            log_prior, means, stds = self.components(mean, integral)
            comp_ll = eq.diag_gaussian_log_prob(action.unsqueeze(-2), means, stds)
            log_lik = eq.mixture_log_likelihood(log_prior, comp_ll)
            self.track_training_mass(log_prior, comp_ll)
            terms = {"action_log_lik": log_lik}
            return -log_lik + self.goal_descent(previous, mean, log_prior, comp_ll, terms), terms

        integral = None
        if noise is None:
            noise = torch.randn(self.noise_shape((h if window is None else window).shape[:-1]), device=mean.device)
        if window is None:
            z = mean + std * noise  # (N, B, S)
        else:
            window_mean, window_std = self.encode(window)  # (B, W, S)
            z_window = window_mean + window_std * noise  # (N, B, W, S)
            z, integral = z_window[..., -1, :], self.integral(z_window, valid)
        obs_ll = eq.diag_gaussian_log_prob(obs, self.decoder(z), eq.positive_std(self.decoder_raw_std, self.floor))
        log_prior, means, stds = self.components(z, integral)
        comp_ll = eq.diag_gaussian_log_prob(action.unsqueeze(-2), means, stds)  # (N, B, C)
        prior_std = eq.positive_std(self.prior_raw_std, self.floor)
        kl_z_dims = eq.kl_diag_gaussians_per_dim(mean, std, self.prior_mean, prior_std)  # (B, S)
        terms = eq.elbo_terms(obs_ll, comp_ll, log_prior, kl_z_dims.sum(-1))
        self.track_training_mass(log_prior, comp_ll)
        sign = {"recon": 1.0, "action": 1.0, "kl_z": -1.0, "kl_delta": -1.0}
        optimised = {**terms, "kl_z": self.optimised_kl_z(kl_z_dims, terms["kl_z"])}
        if self.switcher_balance:  # the switcher's KL(δ) term, rare skills lifted (config: why); the log keeps eq. 14's
            posterior = eq.skill_log_posterior(log_prior, comp_ll).exp().mean(0).detach()  # (B, C)
            optimised["kl_delta"] = eq.skill_balance_weights(posterior, self.switcher_balance) * terms["kl_delta"]
        objective = sum(sign[k] * self.weights[k] * optimised[k] for k in sign)  # the ELBO when all weights are 1
        terms["elbo"] = sum(sign[k] * terms[k] for k in sign)  # always the unweighted ELBO, for the log
        terms["action_log_lik"] = eq.mixture_log_likelihood(log_prior, comp_ll).mean(0)
        return -objective + self.goal_descent(previous, mean, log_prior, comp_ll, terms), terms

    def goal_descent(self, previous: tuple[Tensor, Tensor] | None, mean: Tensor, log_prior: Tensor, comp_ll: Tensor,
                     terms: dict[str, Tensor]) -> Tensor | float:  # fmt: skip
        """λ_V times the goal-descent penalty (B,) of `loss`, logged into `terms`; 0 when it is off."""
        if previous is None or not self.goal_descent_weight:
            return 0.0
        features, valid = previous
        responsibility = eq.skill_log_posterior(log_prior, comp_ll).exp().detach()
        if responsibility.ndim == 3:  # (N, B, C): the posterior of each z sample, averaged
            responsibility = responsibility.mean(0)
        penalty = eq.goal_descent_penalty(self.encoder(features), mean, self.goals, responsibility, valid)
        terms["goal_descent"] = penalty
        return self.goal_descent_weight * penalty

    def optimised_kl_z(self, kl_z_dims: Tensor, kl_z: Tensor) -> Tensor:
        """The KL(z) term the optimizer sees (B,): eq. 14's, under free bits (`eq.free_bits_kl`) and the warm-up's
        β_t (`eq.kl_warmup_factor`; a training step counts, an evaluation does not) when they are on."""
        if self.kl_free_bits:
            kl_z = eq.free_bits_kl(kl_z_dims, self.kl_free_bits)
        if self.kl_warmup_steps:
            if self.training and torch.is_grad_enabled():
                self.kl_step += 1
            kl_z = eq.kl_warmup_factor(int(self.kl_step), self.kl_warmup_steps) * kl_z
        return kl_z

    @torch.no_grad()
    def place_goals(self, means: Tensor) -> None:
        """goal_init=kmeans, at the first training batch: G = k-means centres of its encoder means μ(o) (P, S)
        (`eq.kmeans_plusplus`, then `eq.lloyd`); under torch.distributed, rank 0's centres on every rank."""
        if len(means) < self.n_skills:
            raise LatentFBError("policy.goal_init", f"a first training batch of ≥ C = {self.n_skills} frames for "
                                "k-means", f"{len(means)} frames", "raise --batch_size, or pass "
                                "--policy.goal_init=random")  # fmt: skip
        self.goals.copy_(eq.lloyd(means, eq.kmeans_plusplus(means, self.n_skills), KMEANS_ITERATIONS))
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            torch.distributed.broadcast(self.goals.data, src=0)
        self.goals_pending.fill_(False)

    def track_training_mass(self, log_prior: Tensor, comp_ll: Tensor) -> None:
        """With pruning on, a training step's q(δ|z,u) updates the skills' running mass (evaluations do not)."""
        if self.prune and self.training and torch.is_grad_enabled():
            self.track_mass(eq.skill_log_posterior(log_prior.detach(), comp_ll.detach()).exp())

    # --- execution (Algorithm 1) --------------------------------------------------------------------
    def latent(self, h: Tensor, sample: bool) -> Tensor:
        """z for execution: the encoder mean, or a sample z ~ q(z|o) when asked (variational only)."""
        if sample and self.variational:
            mean, std = self.encode(h)
            # mean + std · ε, written in place on the fresh ε: the same floats, two fewer tensors per control step
            return torch.randn_like(mean).mul_(std).add_(mean)
        return self.encoder(h)

    def act(
        self,
        h: Tensor,
        sample_latent: bool,
        skill_selection: str,
        sample_action: bool,
        previous_skill: Tensor | None = None,
        persistence: float = 0.0,
        past: tuple[Tensor, Tensor] | None = None,
    ) -> tuple[Tensor, Tensor, Tensor, tuple[Tensor, Tensor] | None]:
        """Algorithm 1: z from the encoder, c from the switcher, u = mean_c(z). Returns u, z, c and, for the PI
        controller, the window (latents (B, W, S), valid (B, W)) its integral read, current step last.

        With `persistence` > 0 (nats) and a `previous_skill`, the previous skill is kept unless the
        switcher's choice is more than `persistence` more log-likely (hysteresis; not in the paper).
        Only the chosen skill's mean is computed (the hot path of a control loop). `past`: the PI integral's
        previous W − 1 latents and their validity (None at an episode's start).
        """
        z = self.latent(h, sample_latent)
        logits = self.switch_logits(z)
        skill = D.Categorical(logits=logits).sample() if skill_selection == "sample" else logits.argmax(-1)
        if persistence > 0 and previous_skill is not None:
            # log p(δ=c|z) − log p(δ=c'|z) is the logit difference (the softmax normaliser cancels).
            margin = logits.gather(-1, skill[:, None]) - logits.gather(-1, previous_skill[:, None])
            skill = torch.where(margin.squeeze(-1) > persistence, skill, previous_skill)
        window = None
        if self.feedback:  # K_c (g_c − z) for c = skill, eq. 2
            goal = self.goals[skill]  # (B, S): indexed once, a per-step op fewer for the PI path below
            action = torch.bmm(self.gains[skill], (goal - z).unsqueeze(-1))  # (B, A, 1)
            if self.pi:  # + K^I_c I_c, the integral over the window ending now (one fused multiply-add)
                window = self.window_now(z, past, skill, previous_skill)
                integral = eq.windowed_integral(*window, goal.unsqueeze(1), self.integral_limit)  # (B, 1, S)
                action = torch.baddbmm(action, self.gains_integral[skill], integral.transpose(1, 2))
            action = action.squeeze(-1)
        else:
            means = self.means(z).view(-1, self.n_skills, self.action_dim)
            action = means[torch.arange(len(skill)), skill]
            if self.tanh_means:
                action = torch.tanh(action)
        if sample_action:
            stds = eq.positive_std(self.action_std(z).view(-1, self.n_skills, self.action_dim), self.action_floor)
            action = torch.randn_like(action).mul_(stds[torch.arange(len(skill)), skill]).add_(action)  # as z above
        return action, z, skill, window

    def window_now(
        self, z: Tensor, past: tuple[Tensor, Tensor] | None, skill: Tensor, previous_skill: Tensor | None
    ) -> tuple[Tensor, Tensor]:
        """The PI integral's window ending at this step: the past W − 1 latents (zeros, invalid, at an episode's
        start) then z; with integral_switch=reset a row whose skill changed forgets its past."""
        if past is None:
            n = self.window_length - 1
            past = (z.new_zeros(len(z), n, self.latent_dim), z.new_zeros(len(z), n))
        latents, valid = past
        if self.reset_on_switch and previous_skill is not None:
            valid = valid * (skill == previous_skill).unsqueeze(-1)
        return torch.cat([latents, z.unsqueeze(1)], 1), torch.cat([valid, valid.new_ones(len(z), 1)], 1)

    def infer(
        self, h: Tensor, action: Tensor | None, sample_latent: bool, valid: Tensor | None = None
    ) -> SkillInference:
        """z, p(δ|z) and, with actions, q(δ|z,u) of the current frames; controller=pi: `h` (B, W, F) is a window
        of frames (current last) with its `valid` (B, W), whose latents give each skill's integral."""
        integral = None
        if self.pi:
            z_window = self.latent(h, sample_latent)
            z, integral = z_window[:, -1], self.integral(z_window, valid)
        else:
            z = self.latent(h, sample_latent)
        log_prior, means, stds = self.components(z, integral)
        posterior = None
        skill = log_prior.argmax(-1)
        if action is not None:
            comp_ll = eq.diag_gaussian_log_prob(action.unsqueeze(-2), means, stds)
            posterior = eq.skill_log_posterior(log_prior, comp_ll).exp()
            skill = posterior.argmax(-1)
        return SkillInference(z=z, skill_prior=log_prior.exp(), skill_posterior=posterior, skill=skill)


class BCHead(nn.Module):
    """Behaviour cloning: one linear layer from the trunk features to the action, MSE loss."""

    def __init__(self, config: LatentFBConfig, feature_dim: int):
        super().__init__()
        self.out = nn.Linear(feature_dim, config.action_dim)

    def loss(self, h: Tensor, obs: Tensor, action: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        mse = ((self.out(h) - action) ** 2).mean(-1)
        return mse, {"mse": mse}

    def act(self, h: Tensor, *_: object) -> tuple[Tensor, None, None, None]:
        return self.out(h), None, None, None

"""Where a policy's held-out action error comes from: the switcher, the component means, or the latent's noise.

On held-out demos, a skill head's executed action (Algorithm 1: z, then c = argmax p(δ|z), then u = mean_c(z)) is
compared with the demo action in the policy's normalised units (the MSE the plateau trainer's `val_action_mse`
measures), and with what other choices on the same network would give:
  - `executed`: the shipped execution (the config's sample_latent, one seeded draw of z when it samples);
  - `mean_latent`: Algorithm 1 on z = μ(o) (the same as `executed` for the heads without a stochastic encoder);
  - `nearest_skill`: z = μ(o) and the component whose mean is nearest the demo action: the error with a perfect
    switcher, so `mean_latent − nearest_skill` is what the switcher's choices cost;
  - `mixture_mean`: z = μ(o) and the mean of p(u|z), Σ_c p(δ=c|z) mean_c(z) (what an MSE fit would predict);
  - `switch_agreement`: the fraction of frames where the executed skill argmax p(δ|z) is the posterior's
    argmax q(δ|z,u) (the skill the demo action implies).
BC has one deterministic action: only `executed`. This is offline (demo states, no closed loop); the rollouts
measure what the errors cost in success.
"""

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION

from lerobot_latentfb import equations as eq
from lerobot_latentfb.errors import LatentFBError
from lerobot_latentfb.evaluation.latents import preprocessed_batches, read_frames
from lerobot_latentfb.evaluation.loading import LoadedPolicy

SKILL_SOURCES = ("executed", "mean_latent", "nearest_skill", "mixture_mean", "switch_agreement")


@torch.no_grad()
def action_error_sources(loaded: LoadedPolicy, dataset: LeRobotDataset, seed: int = 0) -> dict[str, float]:
    """The module docstring's errors (MSE per action dimension, normalised units) over every frame of `dataset`."""
    config, model = loaded.policy.config, loaded.policy.acting
    if config.controller == "pi":
        raise LatentFBError("policy.controller", "the P law (controller=p): the sources read each frame alone",
                            "pi (its means need the integral over each frame's window)",
                            "analyse a controller=p checkpoint, or compare PI models by their rollouts")  # fmt: skip
    sums: dict[str, float] = {}
    n_frames = 0
    with torch.random.fork_rng():
        torch.manual_seed(seed)  # the one draw of z ~ q(z|o) for a sampling policy: a rerun gives the same numbers
        for batch in preprocessed_batches(loaded, read_frames(config, dataset)):
            target = batch[ACTION]
            h = model.features(batch)[1]
            executed = model.act(batch, model.backbone.observation_vector(batch))[0]  # as select_action calls it
            errors = {"executed": squared_error(executed, target)}
            if config.has_skills:
                errors.update(skill_errors(model.head, h, target))
            for key, value in errors.items():
                sums[key] = sums.get(key, 0.0) + float(value.sum())
            n_frames += len(target)
    return {key: sums[key] / n_frames for key in sums}


def squared_error(action: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per frame (B,): the squared error averaged over the action's dimensions."""
    return ((action - target) ** 2).mean(-1)


def skill_errors(head: torch.nn.Module, h: torch.Tensor, target: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per frame (B,): the mean-latent, nearest-skill and mixture-mean errors and the switcher's agreement (0/1)."""
    z = head.encoder(h)  # μ(o)
    log_prior, means, stds = head.components(z)  # (B, C), (B, C, A), (B, C, A)
    rows = torch.arange(len(z))
    chosen = log_prior.argmax(-1)
    per_skill = ((means - target.unsqueeze(-2)) ** 2).mean(-1)  # (B, C)
    posterior = eq.skill_log_posterior(log_prior, eq.diag_gaussian_log_prob(target.unsqueeze(-2), means, stds))
    return {
        "mean_latent": per_skill[rows, chosen],
        "nearest_skill": per_skill.min(-1).values,
        "mixture_mean": squared_error((log_prior.exp().unsqueeze(-1) * means).sum(-2), target),
        "switch_agreement": (posterior.argmax(-1) == chosen).to(z.dtype),
    }

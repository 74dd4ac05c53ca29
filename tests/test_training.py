"""Short in-process training on a known switching system: the ELBO must rise."""

import numpy as np
import torch
from conftest import small_config

from lerobot_latentfb.datasets import switching_system
from lerobot_latentfb.modeling_latentfb import LatentFBPolicy


def normalised_switching_data(n_episodes: int) -> dict[str, torch.Tensor]:
    episodes = list(switching_system.episodes(n_episodes, seed=0))
    states = np.concatenate([e[0] for e in episodes])
    actions = np.concatenate([e[1] for e in episodes])
    norm = lambda x: torch.tensor((x - x.mean(0)) / x.std(0), dtype=torch.float32)  # noqa: E731
    return {"observation.state": norm(states), "action": norm(actions)}


def test_elbo_rises_on_a_known_switching_system():
    data = normalised_switching_data(30)
    torch.manual_seed(0)
    cfg = small_config("latentfb", 2, 2, n_skills=4, hidden_dims=(64, 64), n_latent_samples=4)
    policy = LatentFBPolicy(cfg)

    def full_data_terms() -> dict[str, float]:
        torch.manual_seed(123)  # the same z samples before and after
        with torch.no_grad():
            return policy.forward(data)[1]

    before = full_data_terms()
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    n = len(data["action"])
    for _ in range(150):
        idx = torch.randint(0, n, (128,))
        loss, _ = policy.forward({k: v[idx] for k, v in data.items()})
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after = full_data_terms()
    assert after["elbo"] > before["elbo"] + 1.0, (before, after)
    assert after["action_log_lik"] > before["action_log_lik"] + 0.5, (before, after)
    assert after["recon"] > before["recon"], (before, after)

"""Backbones: observation → features. State inputs now; images, task and history join here later."""

import torch
from torch import Tensor, nn


def mlp(in_dim: int, hidden_dims: tuple[int, ...] | list[int], out_dim: int | None = None) -> nn.Sequential:
    """Linear-ReLU stack; a final linear layer to `out_dim` when given (no activation after it)."""
    layers: list[nn.Module] = []
    for width in hidden_dims:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    if out_dim is not None:
        layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class StateBackbone(nn.Module):
    """Concatenates the normalised low-dim inputs into o (B, D) and runs an MLP trunk: o → h.

    `observation_vector` is also what the latentfb decoder reconstructs: the normalised
    `observation.state` ⊕ `observation.environment_state` vector, in that order.
    """

    def __init__(self, state_keys: list[str], obs_dim: int, hidden_dims: tuple[int, ...]):
        super().__init__()
        self.state_keys = list(state_keys)
        self.trunk = mlp(obs_dim, hidden_dims)
        self.feature_dim = hidden_dims[-1]

    def observation_vector(self, batch: dict[str, Tensor]) -> Tensor:
        if len(self.state_keys) == 1:
            return batch[self.state_keys[0]]
        return torch.cat([batch[k] for k in self.state_keys], dim=-1)

    def forward(self, obs: Tensor) -> Tensor:
        return self.trunk(obs)

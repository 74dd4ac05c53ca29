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
    """Concatenates the normalised low-dim inputs into o and runs an MLP trunk: o → h.

    With `n_obs_steps` > 1 the input is a history (B, T, D): the trunk encodes every frame and an LSTM
    over the frames gives h (the paper's writing-task encoder: MLP + LSTM). `current_observation` — the
    normalised `observation.state` ⊕ `observation.environment_state` of the last frame — is what the
    latentfb decoder reconstructs.
    """

    def __init__(self, state_keys: list[str], obs_dim: int, hidden_dims: tuple[int, ...], n_obs_steps: int = 1):
        super().__init__()
        self.state_keys = list(state_keys)
        self.trunk = mlp(obs_dim, hidden_dims)
        self.feature_dim = hidden_dims[-1]
        self.history = nn.LSTM(self.feature_dim, self.feature_dim, batch_first=True) if n_obs_steps > 1 else None

    def observation_vector(self, batch: dict[str, Tensor]) -> Tensor:
        """(B, D), or (B, T, D) for a history."""
        if len(self.state_keys) == 1:
            return batch[self.state_keys[0]]
        return torch.cat([batch[k] for k in self.state_keys], dim=-1)

    @staticmethod
    def current_observation(obs: Tensor) -> Tensor:
        return obs[:, -1] if obs.ndim == 3 else obs

    def forward(self, obs: Tensor) -> Tensor:
        h = self.trunk(obs)
        if self.history is not None:
            h = self.history(h)[0][:, -1]  # the LSTM output at the current frame
        return h

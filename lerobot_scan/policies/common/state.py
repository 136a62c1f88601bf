"""The state track's encoder: an MLP of a low-dimensional vector (``observation.environment_state`` or
``observation.state``) in the place of a visual head, so every method trains and runs on the environment's
object state instead of images (docs/design.md, "State track")."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

MIN_SCALE = 1e-3  # dimensions constant in the training data (e.g. a bowl's height) are not blown up


class StateEncoder(nn.Module):
    """(N, in_dim) raw vectors -> (N, embed_dim): normalise with the training data's mean and std (kept as
    buffers, so a checkpoint carries them), then Linear + LeakyReLU(0.2) layers.

    The normalisation lives here rather than in LeRobot's processor because demonstrations, which the policy
    reads itself from the demo dataset, must be normalised exactly like the playout states.
    """

    def __init__(self, in_dim: int, embed_dim: int, hidden_dims: tuple[int, ...]):
        super().__init__()
        self.register_buffer("loc", torch.zeros(in_dim))
        self.register_buffer("scale", torch.ones(in_dim))
        layers: list[nn.Module] = []
        dim = in_dim
        for hidden in (*hidden_dims, embed_dim):
            layers += [nn.Linear(dim, hidden), nn.LeakyReLU(0.2)]
            dim = hidden
        self.mlp = nn.Sequential(*layers)

    def set_statistics(self, stats: dict[str, Any] | None) -> None:
        """Take ``mean``/``std`` of a LeRobot dataset feature (``meta.stats[key]``); None keeps identity."""
        if stats is None:
            return
        mean = torch.as_tensor(np.asarray(stats["mean"]), dtype=torch.float32).reshape(self.loc.shape)
        std = torch.as_tensor(np.asarray(stats["std"]), dtype=torch.float32).reshape(self.scale.shape)
        self.loc.copy_(mean)
        self.scale.copy_(std.clamp(min=MIN_SCALE))

    def forward(self, x: Tensor) -> Tensor:
        return self.mlp((x.float() - self.loc) / self.scale)

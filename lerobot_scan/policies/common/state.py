"""The state track's encoder: an MLP of a low-dimensional vector (``observation.environment_state`` or
``observation.state``) in the place of a visual head, so every method trains and runs on the environment's
object state instead of images (docs/design.md, "State track")."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

MIN_SCALE = 1e-3  # dimensions constant in the training data (e.g. a bowl's height) are not blown up


def loc_scale(stats: dict[str, Any]) -> tuple[Tensor, Tensor]:
    """Flat float32 mean and std (clamped to ``MIN_SCALE``) of a LeRobot feature's ``meta.stats`` entry."""
    mean = torch.as_tensor(np.asarray(stats["mean"]), dtype=torch.float32).flatten()
    std = torch.as_tensor(np.asarray(stats["std"]), dtype=torch.float32).flatten()
    return mean, std.clamp(min=MIN_SCALE)


class StateEncoder(nn.Module):
    """(N, in_dim) raw vectors -> (N, embed_dim): normalise with the training data's mean and std (kept as
    buffers, so a checkpoint carries them), then Linear + LeakyReLU(0.2) layers.

    The normalisation lives here rather than in LeRobot's processor because demonstrations, which the policy
    reads itself from the demo dataset, must be normalised exactly like the playout states.

    ``noise`` > 0 adds N(0, noise^2) (in normalised units) to the dimensions flagged by :meth:`set_noisy_dims`
    in training only, for every frame (playout states and demos alike): the bowls' appearance descriptors,
    so that a policy trained on 11 base bowls does not key on their exact values and still localises the
    cube among novel ones (docs/design.md, "State track"). ``drop=True`` zeroes those dimensions instead, in
    training and evaluation: the encoder then sees positions only.
    """

    def __init__(
        self,
        in_dim: int,
        embed_dim: int,
        hidden_dims: tuple[int, ...],
        noise: float = 0.0,
        drop: bool = False,
    ):
        super().__init__()
        self.noise = noise
        self.drop = drop
        self.register_buffer("loc", torch.zeros(in_dim))
        self.register_buffer("scale", torch.ones(in_dim))
        self.register_buffer("noise_mask", torch.zeros(in_dim))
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
        loc, scale = loc_scale(stats)
        self.loc.copy_(loc.reshape(self.loc.shape))
        self.scale.copy_(scale.reshape(self.scale.shape))

    def set_noisy_dims(self, names: list[str] | None, suffixes: tuple[str, ...]) -> list[str]:
        """Flag the dimensions whose name ends with one of ``suffixes``; returns their names."""
        if names is None:
            return []
        if len(names) != self.noise_mask.shape[0]:
            raise ValueError(f"{len(names)} names for a {self.noise_mask.shape[0]}-d state: {names}")
        flagged = [name.endswith(tuple(suffixes)) for name in names]
        self.noise_mask.copy_(torch.tensor(flagged, dtype=torch.float32))
        return [name for name, f in zip(names, flagged, strict=True) if f]

    def forward(self, x: Tensor) -> Tensor:
        x = (x.float() - self.loc) / self.scale
        if self.drop:
            x = x * (1 - self.noise_mask)
        elif self.training and self.noise > 0:
            x = x + self.noise * torch.randn_like(x) * self.noise_mask
        return self.mlp(x)

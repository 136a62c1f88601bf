"""Exponential moving average of a policy's weights, used for evaluation (Polyak averaging).

Closed-loop success of the trained weights swings from checkpoint to checkpoint (PPP state track: 0, 0, 0,
75, 33, 0 % at 1k-6k steps); an average over the last ~1/(1 - decay) steps is the usual remedy (Diffusion
Policy, TD-MPC's target network). The average lives in buffers beside the weights, so a checkpoint holds both:
training resumes from the trained weights, evaluation (``policy.eval()``, which LeRobot's ``from_pretrained``
calls) swaps the average in and ``policy.train()`` swaps the trained weights back.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import Tensor, nn

PREFIX = "ema."  # the average's keys in a policy's state dict (``DemoConditionedPolicy.ema``)


class WeightAverage(nn.Module):
    """EMA of a set of named parameters, with the warm-up ``min(decay, (1 + n) / (10 + n))`` after n updates
    (so early, poor weights fade out fast).

    Args:
        params: the parameters to average, by name (the policy's ``named_parameters()``).
        decay: the EMA decay in (0, 1).
    """

    def __init__(self, params: dict[str, nn.Parameter], decay: float):
        super().__init__()
        if not 0.0 < decay < 1.0:
            raise ValueError(f"EMA `decay` must be in (0, 1). Got {decay}.")
        self.decay = decay
        self._params = params  # a plain dict: the policy owns (and saves) the parameters themselves
        for name, p in params.items():
            self.register_buffer(_buffer(name), p.detach().clone())
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))
        self._trained: list[Tensor] | None = None  # the trained weights while the average is swapped in

    @property
    def swapped_in(self) -> bool:
        return self._trained is not None

    def _averages(self) -> Iterator[tuple[nn.Parameter, Tensor]]:
        for name, p in self._params.items():
            yield p, getattr(self, _buffer(name))

    @torch.no_grad()
    def update(self) -> None:
        """Fold the current weights into the average (after an optimiser step)."""
        if self.swapped_in:
            raise RuntimeError("The EMA weights are swapped in (eval mode): call `train()` before updating.")
        n = self.updates.item()
        decay = min(self.decay, (1 + n) / (10 + n))
        for p, avg in self._averages():
            avg.lerp_(p.detach(), 1.0 - decay)
        self.updates += 1

    @torch.no_grad()
    def swap_in(self) -> None:
        """Load the average into the parameters, keeping the trained weights aside."""
        if not self.swapped_in:
            self._trained = [p.detach().clone() for p, _ in self._averages()]
            for p, avg in self._averages():
                p.copy_(avg)

    @torch.no_grad()
    def swap_out(self) -> None:
        """Put the trained weights back into the parameters."""
        if self.swapped_in:
            for (p, _), trained in zip(self._averages(), self._trained, strict=True):
                p.copy_(trained)
            self._trained = None

    @contextmanager
    def trained_weights(self) -> Iterator[None]:
        """The trained weights in the parameters for the duration (e.g. to save a checkpoint in eval mode)."""
        swapped = self.swapped_in
        self.swap_out()
        try:
            yield
        finally:
            if swapped:
                self.swap_in()


def bake(state: dict[str, Tensor]) -> dict[str, Tensor]:
    """A checkpoint's state dict with the average as the weights and no ``ema.*`` buffers: what a policy
    exported for use (``scan-export``) needs, at half the size; it no longer resumes the training."""
    baked = {k: v for k, v in state.items() if not k.startswith(PREFIX)}
    for name in baked:
        average = state.get(PREFIX + _buffer(name))
        if average is not None:
            baked[name] = average
    return baked


def _buffer(name: str) -> str:
    return name.replace(".", "__")

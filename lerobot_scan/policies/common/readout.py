"""The image track's auxiliary position loss: a linear read-out of the playout embeddings [emb^p; emb^crp]
regresses the objects' positions from ``observation.environment_state``, in training only.

The action loss is a weak teacher of where the cube is (a 64 px policy localised it to ~2 cm, a grasp needs
~1 cm); a direct label on the same embeddings teaches the visual heads to localise (Levine et al. 2016
pretrain their vision layers on object positions). The actor never sees the read-out, and evaluation needs
no environment state (docs/design.md, "Auxiliary position loss").
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor, nn

from .config import DemoConditionedConfig
from .state import loc_scale

POSITION_SUFFIXES = ("_x", "_y", "_z")


def position_dims(names: list[str]) -> tuple[str, ...]:
    """The position dimensions of an environment state (cube, bowls, cup)."""
    return tuple(name for name in names if name.endswith(POSITION_SUFFIXES))


class StateReadout(nn.Module):
    """Linear map of (N, in_dim) embeddings to the normalised positions ``dims`` of the environment state.

    Buffers (kept in checkpoints): ``index`` of the dims in the state vector and their training ``loc`` and
    ``scale``, so the loss is in units of the training data's spread for every coordinate.
    """

    def __init__(self, in_dim: int, n_dims: int):
        super().__init__()
        self.linear = nn.Linear(in_dim, n_dims)
        self.register_buffer("index", torch.arange(n_dims))
        self.register_buffer("loc", torch.zeros(n_dims))
        self.register_buffer("scale", torch.ones(n_dims))

    def set_statistics(self, index: list[int], stats: dict[str, Any] | None) -> None:
        """``index`` of the dims; ``stats``: ``meta.stats[env_state_key]`` (mean/std of every dim)."""
        self.index.copy_(torch.as_tensor(index))
        if stats is not None:
            loc, scale = loc_scale(stats)
            self.loc.copy_(loc[self.index])
            self.scale.copy_(scale[self.index])

    def loss(self, emb: Tensor, env_state: Tensor, mask: Tensor) -> Tensor:
        """Mean squared error over the real states (``mask``) and dims, in normalised units."""
        target = (env_state.float()[:, self.index] - self.loc) / self.scale
        err = (self.linear(emb) - target).pow(2).mean(-1)
        return (err * mask).sum() / mask.sum().clamp(min=1)


def make_state_readout(
    cfg: DemoConditionedConfig, meta: Any, stats: dict[str, Any] | None
) -> StateReadout | None:
    """The read-out of a policy (None when ``aux_state_weight`` is 0). Its dims are resolved from the
    training dataset ``meta`` and saved in the config, so a checkpoint rebuilds it without the dataset."""
    if cfg.aux_state_weight == 0:
        return None
    names: list[str] = []
    if meta is not None:
        names = meta.features.get(cfg.env_state_key, {}).get("names") or []
        if not names:
            raise ValueError(
                f"`aux_state_weight` needs `{cfg.env_state_key}` with per-dimension names in the "
                f"training dataset; {meta.repo_id} has none (collect it with a current gym-scan-collect)."
            )
        cfg.aux_state_dims = tuple(cfg.aux_state_dims or position_dims(names))
        missing = sorted(set(cfg.aux_state_dims) - set(names))
        if missing:
            raise ValueError(f"`aux_state_dims` {missing} are not in `{cfg.env_state_key}` {names}.")
    if not cfg.aux_state_dims:
        raise ValueError("`aux_state_weight` > 0 needs `aux_state_dims` (resolved from the training data).")
    readout = StateReadout(2 * cfg.embed_dim, len(cfg.aux_state_dims))
    if meta is not None:
        index = [names.index(name) for name in cfg.aux_state_dims]
        readout.set_statistics(index, (stats or {}).get(cfg.env_state_key))
    return readout

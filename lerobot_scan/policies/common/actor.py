"""ActorNet of SCAN (paper: "ActorNet" of the Methodology, Figure 2 of the main paper, Table 3 of the
supplementary): an action head conditioned on the task embedding and an inverse dynamics model, both
predicting
Gaussian means for the target position and a 2-way softmax for the open/close command, trained with the NLL
losses L^pos and L^g.

Actions live in LeRobot's MIN_MAX-normalised space, so the Tanh position means cover the action range; the
last action dimension is the gripper command and every other one a position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn


def sinusoidal_positional_encoding(max_len: int, dim: int) -> Tensor:
    """The 1D sinusoidal encoding of Vaswani et al. (2017): (max_len, dim), sin on even, cos on odd dims."""
    position = torch.arange(max_len, dtype=torch.float32)[:, None]
    div = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    pe = torch.zeros(max_len, dim + dim % 2)
    pe[:, 0::2] = torch.sin(position * div)
    pe[:, 1::2] = torch.cos(position * div)
    return pe[:, :dim]


@dataclass
class HeadOutput:
    """What a head predicts for B states.

    Attributes:
        mean: (B, n_pos) Gaussian means of the positions, in [-1, 1] (Tanh).
        log_sigma: (n_pos,) learnable log standard deviations (the paper's vector sigma).
        gripper_logits: (B, 2) logits of the 2-way softmax, index 1 = open.
    """

    mean: Tensor
    log_sigma: Tensor
    gripper_logits: Tensor

    def to_action(self) -> Tensor:
        """(B, n_pos + 1) normalised action: the means, then +1 (open) if p(open) >= 0.5 else -1 (close).

        +1 and -1 are the gripper range's max and min once unnormalised (MIN_MAX).
        """
        is_open = self.gripper_logits[:, 1] >= self.gripper_logits[:, 0]
        gripper = torch.where(is_open, 1.0, -1.0).to(self.mean.dtype)
        return torch.cat([self.mean, gripper[:, None]], dim=-1)


class GaussianGripperHead(nn.Module):
    """Dense LeakyReLU layers, then a Tanh position layer and a softmax open/close layer (supp. Table 3)."""

    def __init__(self, in_dim: int, hidden_dims: tuple[int, ...], n_pos: int, init_log_sigma: float = 0.0):
        super().__init__()
        layers: list[nn.Module] = []
        for dim in hidden_dims:
            layers += [nn.Linear(in_dim, dim), nn.LeakyReLU(0.2)]
            in_dim = dim
        self.mlp = nn.Sequential(*layers)
        self.position = nn.Linear(in_dim, n_pos)
        self.gripper = nn.Linear(in_dim, 2)
        self.log_sigma = nn.Parameter(torch.full((n_pos,), init_log_sigma))

    def forward(self, x: Tensor) -> HeadOutput:
        """x: (B, in_dim)."""
        h = self.mlp(x)
        return HeadOutput(torch.tanh(self.position(h)), self.log_sigma, self.gripper(h))


def position_nll(out: HeadOutput, target: Tensor, mask: Tensor) -> Tensor:
    """L^pos: Gaussian NLL, summed over position dimensions and averaged over the unmasked samples.

    L^pos = 1/K sum_i sum_j [ 1/2 ln(2 pi) + ln sigma_j + (a_j - mu_j)^2 / (2 sigma_j^2) ]
    (the NLL equation of the Methodology; the leading minus sign printed there would make it a likelihood).

    Args:
        out: head output with mean (B, n_pos).
        target: (B, n_pos) normalised target positions.
        mask: (B,) bool, True where the sample counts.
    """
    sigma2 = torch.exp(2 * out.log_sigma)
    nll = 0.5 * math.log(2 * math.pi) + out.log_sigma + (target - out.mean) ** 2 / (2 * sigma2)
    return _masked_mean(nll.sum(dim=-1), mask)


def gripper_nll(out: HeadOutput, is_open: Tensor, mask: Tensor) -> Tensor:
    """L^g = -1/K sum_i [ g ln p + (1 - g) ln(1 - p) ] with p = softmax(logits)[open] and g in {0, 1}.

    Args:
        out: head output with gripper_logits (B, 2).
        is_open: (B,) bool labels.
        mask: (B,) bool, True where the sample counts.
    """
    nll = F.cross_entropy(out.gripper_logits, is_open.long(), reduction="none")
    return _masked_mean(nll, mask)


def _masked_mean(x: Tensor, mask: Tensor) -> Tensor:
    mask = mask.to(x.dtype)
    return (x * mask).sum() / mask.sum().clamp(min=1.0)


class ActorNet(nn.Module):
    """Action head and inverse dynamics model (main paper Figure 2).

    in_act = PE_1D([emb^p; emb^crp; V^p; emb^task]) (the encoding is added, indexed by the playout step t),
    in_inv = [[emb^p_t, emb^crp_t], [emb^p_{t+1}, emb^crp_{t+1}]].

    Args:
        embed_dim: size of emb^p and emb^crp.
        state_dim: size of the EE vector V^p.
        task_dim: size of emb^task (0 for BC: no task embedding).
        action_dim: positions plus one gripper command.
        hidden_dims: dense layer sizes of both heads.
        max_len: maximum length of the positional encoding (100 in the paper); later steps use the last row.
        positional_encoding: False leaves PE_1D out (an ablation: the step index can act as a clock).
        init_log_sigma: initial log standard deviation of both heads' positions (normalised units).
        inverse_model: False builds no inverse model (the ablation of supplementary Table 5).
    """

    def __init__(
        self,
        embed_dim: int,
        state_dim: int,
        task_dim: int,
        action_dim: int,
        hidden_dims: tuple[int, ...],
        max_len: int,
        positional_encoding: bool = True,
        init_log_sigma: float = 0.0,
        inverse_model: bool = True,
    ):
        super().__init__()
        self.positional_encoding = positional_encoding
        in_act = 2 * embed_dim + state_dim + task_dim
        self.action_head = GaussianGripperHead(in_act, hidden_dims, action_dim - 1, init_log_sigma)
        self.inverse_model = (
            GaussianGripperHead(4 * embed_dim, hidden_dims, action_dim - 1, init_log_sigma)
            if inverse_model
            else None
        )
        self.register_buffer("pe", sinusoidal_positional_encoding(max_len, in_act), persistent=False)

    def act(
        self, emb_p: Tensor, emb_crp: Tensor, state: Tensor, emb_task: Tensor | None, step: Tensor
    ) -> HeadOutput:
        """emb_p, emb_crp: (B, D); state: (B, S); emb_task: (B, D_task) or None; step: (B,) long."""
        parts = [emb_p, emb_crp, state] + ([emb_task] if emb_task is not None else [])
        x = torch.cat(parts, dim=-1)
        if self.positional_encoding:
            x = x + self.pe[step.clamp(0, self.pe.shape[0] - 1)]
        return self.action_head(x)

    def inverse(self, emb_p: Tensor, emb_crp: Tensor, emb_p_next: Tensor, emb_crp_next: Tensor) -> HeadOutput:
        """All (B, D): the frames at t and t+1."""
        if self.inverse_model is None:
            raise RuntimeError("this ActorNet was built without an inverse model (inverse_model=False)")
        return self.inverse_model(torch.cat([emb_p, emb_crp, emb_p_next, emb_crp_next], dim=-1))


def actor_losses(
    out_act: HeadOutput,
    out_inv: HeadOutput | None,
    action: Tensor,
    act_mask: Tensor,
    inv_mask: Tensor,
    lambda_pos: float,
    lambda_g: float,
    act_gripper_weight: Tensor | None = None,
) -> tuple[Tensor, dict[str, float]]:
    """L_total = lambda^pos (L^pos_act + L^pos_inv) + lambda^g (L^g_act + L^g_inv) (Methodology); without
    an inverse model (``out_inv`` None, the ablation) the two inverse terms are left out.

    Args:
        action: (B, action_dim) normalised target actions; the last dimension is the gripper, "open"
            when it is above the middle (0) of the normalised range.
        act_mask: (B,) bool, samples whose action is real (not padding).
        inv_mask: (B,) bool, samples that also have a real frame t+1.
        act_gripper_weight: (B,) float weights of L^g_act (a weighted mean; 0 = excluded), instead of
            ``act_mask``.
    Returns: the total loss and the four terms as floats.
    """
    pos, is_open = action[:, :-1], action[:, -1] > 0
    terms = {
        "l_pos_act": position_nll(out_act, pos, act_mask),
        "l_g_act": gripper_nll(
            out_act, is_open, act_mask if act_gripper_weight is None else act_gripper_weight
        ),
    }
    if out_inv is not None:
        terms |= {
            "l_pos_inv": position_nll(out_inv, pos, inv_mask),
            "l_g_inv": gripper_nll(out_inv, is_open, inv_mask),
        }
    positions = sum(v for k, v in terms.items() if k.startswith("l_pos"))
    grippers = sum(v for k, v in terms.items() if k.startswith("l_g"))
    return lambda_pos * positions + lambda_g * grippers, {k: v.item() for k, v in terms.items()}

"""meta-BC baseline: behavioural cloning meta-trained with MAML (same expert) or DAML (different expert).

The SCAN paper (AAAI 2022, "Compared Baselines" (2)): "a conventional BC is trained via MAML (Finn, Abbeel
and Levine 2017, arxiv.org/abs/1703.03400) in same expert setting and trained via DAML (Yu et al. 2018,
arxiv.org/abs/1802.01557) in different expert setting". Unlike the demonstration-conditioned methods it must
fine-tune on the K demonstrations of a novel environment before acting (Table 1, "Fine-tune" ticked).

- MAML (one-shot imitation as in Finn, Yu et al. 2017, "One-Shot Visual Imitation Learning via
  Meta-Learning", arxiv.org/abs/1709.04905): the inner loop takes gradient steps on the BC loss of the K
  demonstrations (frames, states and expert actions); the outer loss is the BC loss of playouts of the same
  environment under the adapted parameters.
- DAML: demonstrations are video-only, so the inner loop minimises a *learned* adaptation loss
  ``L_psi`` computed on the policy's activations of the demo frames (Yu et al. 2018, Sec. IV-B, a temporal
  convolution network whose output's squared norm is the loss); ``psi`` is meta-learned through the outer
  BC loss, which requires differentiating through the inner gradient.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from lerobot.configs import NormalizationMode
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor, nn
from torch.func import functional_call

from ..common.actor import HeadOutput, actor_losses, gripper_nll, position_nll
from ..common.demos import DemoBank, stack_demos, subsample_indices
from ..common.policy import DemoConditionedPolicy
from .configuration_metabc import MetaBCConfig


def adapt_parameters(
    loss_fn: Callable[[dict[str, Tensor]], Tensor],
    params: dict[str, Tensor],
    num_steps: int,
    step_size: float,
    first_order: bool,
) -> dict[str, Tensor]:
    """The MAML inner loop: ``theta' = theta - alpha * grad L(theta)``, ``num_steps`` times.

    (Finn et al. 2017, Algorithm 1 line 6 / Algorithm 3 line 7.) ``loss_fn`` evaluates the adaptation loss
    with the given parameters, typically through :func:`torch.func.functional_call`.

    Args:
        loss_fn: parameters -> scalar adaptation loss.
        params: name -> tensor of the parameters to adapt (the meta-parameters on the first step).
        num_steps: inner gradient steps (>= 1).
        step_size: inner learning rate alpha.
        first_order: if True the inner gradients are treated as constants (FOMAML, Finn et al. 2017 Sec. 5.2);
            otherwise the graph is kept so the outer loss differentiates through the adaptation.

    Returns:
        The adapted parameters, same names. Parameters the loss does not depend on are returned unchanged.
    """
    names = list(params)
    create_graph = not first_order and torch.is_grad_enabled()
    for _ in range(num_steps):
        loss = loss_fn(params)
        grads = torch.autograd.grad(
            loss, [params[n] for n in names], create_graph=create_graph, allow_unused=True
        )
        params = {
            n: params[n] if g is None else params[n] - step_size * (g if create_graph else g.detach())
            for n, g in zip(names, grads, strict=True)
        }
    return params


class DAMLAdaptationLoss(nn.Module):
    """Learned temporal adaptation objective ``L_psi`` of DAML (Yu et al. 2018, Sec. IV-B, Fig. 3).

    A stack of 1D temporal convolutions over the sequence of the policy's activations on the demo frames; the
    loss is the mean over valid frames of the squared norm of its output. It is only ever minimised in the
    inner loop, so it acts as a learned, label-free "what a good policy does on this video" signal.

    Args:
        in_dim: width A of the per-frame activations.
        hidden_dim: channels of the temporal convolutions.
        kernel_size: odd temporal kernel (same-length output).
        num_layers: number of convolutions (>= 1); the last one maps to ``hidden_dim`` too.
    """

    def __init__(self, in_dim: int, hidden_dim: int, kernel_size: int, num_layers: int):
        super().__init__()
        if kernel_size % 2 == 0:
            raise ValueError(f"`kernel_size` must be odd. Got {kernel_size}")
        layers: list[nn.Module] = []
        for i in range(num_layers):
            in_ch = in_dim if i == 0 else hidden_dim
            layers.append(nn.Conv1d(in_ch, hidden_dim, kernel_size, padding="same"))
            if i < num_layers - 1:
                layers.append(nn.LeakyReLU())
        self.net = nn.Sequential(*layers)

    def forward(self, activations: Tensor, valid: Tensor) -> Tensor:
        """(N, L, A) activations, (N, L) valid mask -> scalar loss."""
        x = activations.masked_fill(~valid.unsqueeze(-1), 0.0).transpose(1, 2)  # (N, A, L)
        sq = self.net(x).pow(2).sum(dim=1)  # (N, L)
        w = valid.to(sq.dtype)
        return (sq * w).sum() / w.sum().clamp(min=1.0)


@dataclass
class DemoTransitions:
    """The K demonstrations of one task, flattened to their M kept frames (demo after demo).

    Attributes:
        frames: (M, 3 [+ 1], H, W) uint8 RGB [+ depth] frames.
        step: (M,) long, index of each frame in its episode (the playout step of the positional encoding).
        lengths: (K,) long, kept frames per demo.
        crop: (M, 3, H, W) uint8 end-effector crops (MAML only).
        state: (M, S) normalised states (MAML only).
        action: (M, A) normalised expert actions (MAML only).
    """

    frames: Tensor
    step: Tensor
    lengths: Tensor
    crop: Tensor | None = None
    state: Tensor | None = None
    action: Tensor | None = None


class _ActorAct(nn.Module):
    """``ActorNet.act`` as a ``forward``, so :func:`torch.func.functional_call` can swap its parameters."""

    def __init__(self, actor: nn.Module):
        super().__init__()
        self.actor = actor

    def forward(self, *args: Tensor | None) -> HeadOutput:
        return self.actor.act(*args)


class MetaBCPolicy(DemoConditionedPolicy):
    """meta-BC: the BC policy of the shared layer (no demo module) with a MAML/DAML inner loop.

    Meta-training (``forward``): the batch is split by task; for each task K demos are drawn (never the
    episodes of the task's samples when demos come from the training dataset), the ActorNet action head is
    adapted on them with :func:`adapt_parameters`, and the task's samples give the outer loss (the shared
    ``L_total``, with the adapted action head and the shared inverse model). Evaluation
    (``predict_action_chunk``): the action head is adapted once per task on the K evaluation demos
    (Algorithm 2's demos, the same draw as the demo-conditioned methods) and the adapted parameters are
    cached until the weights change.

    Deviation from full MAML/DAML, for the CPU budget: the inner loop adapts only the action head (as in
    ANIL, Raghu et al. 2020, arxiv.org/abs/1909.09157); the visual heads and the inverse model are
    meta-learned but not adapted. Second-order meta-gradients then cost one small MLP, playout embeddings are
    shared by all tasks of a batch, and DAML's learned loss stays trainable.
    """

    config_class = MetaBCConfig
    name = "metabc"

    def __init__(self, config: MetaBCConfig, **kwargs):
        super().__init__(config, **kwargs)
        self._adapted_cache: dict[str, dict[str, Tensor]] = {}
        self._crop_bank: DemoBank | None = None
        action_dim = config.action_feature.shape[0]
        if config.algorithm == "daml":
            self.adaptation_loss = DAMLAdaptationLoss(
                config.embed_dim + action_dim + 1,  # [emb^d; position means; 2 gripper logits]
                config.daml_hidden_dim,
                config.daml_kernel_size,
                config.daml_num_layers,
            )
        else:
            # MAML reads raw demo states/actions: keep the training normalisation (x - loc) / scale with the
            # weights, since evaluation builds the policy without dataset statistics.
            state_dim = config.input_features[OBS_STATE].shape[0]
            stats = kwargs.get("dataset_stats") or {}
            for key, dim in ((OBS_STATE, state_dim), (ACTION, action_dim)):
                loc, scale = _affine_normalisation(config, key, dim, stats.get(key))
                self.register_buffer(f"{_buffer(key)}_loc", loc)
                self.register_buffer(f"{_buffer(key)}_scale", scale)

    def make_demo_module(self) -> None:
        return None

    # LeRobot interface.

    def forward(self, batch: dict[str, Any]) -> tuple[Tensor, dict[str, float]]:
        """Meta-training loss of a batch of windows: the action head is adapted once per task of the batch
        and the task's states give the outer loss (see the class docstring).

        Args:
            batch: as for :meth:`DemoConditionedPolicy.forward`.
        """
        self._adapted_cache.clear()  # weights change: adapted parameters cached for evaluation are stale
        self._rng = self._next_demo_rng()
        cfg = self.config
        s = self._playout_states(batch)
        real = s.act_mask.sum().clamp(min=1).item()
        loss = s.emb_p.new_zeros(())
        metrics: dict[str, float] = {}
        for task in dict.fromkeys(s.tasks):
            rows = [i for i, t in enumerate(s.tasks) if t == task]
            exclude = sorted({s.episodes[i] for i in rows} - {None})
            demos = self.demo_transitions(self.demo_bank.sample(task, cfg.n_demos, self._rng, exclude))
            params, pre_loss = self.adapt(demos, cfg.inner_steps, cfg.first_order)
            idx = torch.tensor(rows, device=s.emb_p.device)
            out_act = functional_call(
                _ActorAct(self.actor), params, (s.emb_p[idx], s.emb_crp[idx], s.state[idx], None, s.step[idx])
            )
            task_loss, terms = actor_losses(
                out_act, _rows(s.out_inv, idx), s.action[idx], s.act_mask[idx], s.inv_mask[idx],
                cfg.lambda_pos, cfg.lambda_g, s.gripper_weight[idx],
            )  # fmt: skip
            # Weighted by real states, so the loss is the mean over the batch's real states.
            weight = s.act_mask[idx].sum().item() / real
            loss = loss + weight * task_loss
            for name, value in {**terms, "inner_loss_pre_adapt": pre_loss.item()}.items():
                metrics[name] = metrics.get(name, 0.0) + weight * value
        metrics["tasks"] = float(len(set(s.tasks)))  # inner loops this step (1: task batches)
        return self._with_aux_loss(loss, metrics, s, batch), metrics

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Any], **kwargs) -> Tensor:
        """(B, 1, A) normalised action for a single-timestep batch, each task with its adapted action head."""
        self._eval_mode()
        self.check_inputs(batch)
        emb_p, emb_crp = self._encode_playout(batch, flat=lambda x: x)
        b = emb_p.shape[0]
        if self._step is None or self._step.shape[0] != b:
            self._step = torch.zeros(b, dtype=torch.long, device=emb_p.device)
        tasks = list(batch["task"])
        action = emb_p.new_zeros(b, self.config.action_feature.shape[0])
        for task in dict.fromkeys(tasks):
            idx = torch.tensor([i for i, t in enumerate(tasks) if t == task], device=emb_p.device)
            out = functional_call(
                _ActorAct(self.actor),
                self.adapted_parameters(task),
                (emb_p[idx], emb_crp[idx], batch[OBS_STATE][idx], None, self._step[idx]),
            )
            action[idx] = out.to_action()
        return action[:, None]

    # Adaptation.

    def meta_parameters(self) -> dict[str, Tensor]:
        """The parameters the inner loop adapts (the action head), named as in ``_ActorAct``."""
        return {f"actor.action_head.{n}": p for n, p in self.actor.action_head.named_parameters()}

    def adapt(
        self, demos: DemoTransitions, num_steps: int, first_order: bool
    ) -> tuple[dict[str, Tensor], Tensor]:
        """Inner loop on one task's demos: -> adapted parameters and the adaptation loss before adapting."""
        emb_d, emb_crp = self.embed_demos(demos)
        losses: list[Tensor] = []

        def loss_fn(params: dict[str, Tensor]) -> Tensor:
            losses.append(self.adaptation_objective(demos, emb_d, emb_crp, params))
            return losses[-1]

        lr = self.config.inner_lr
        params = adapt_parameters(loss_fn, self.meta_parameters(), num_steps, lr, first_order)
        return params, losses[0].detach()

    def adaptation_objective(
        self, demos: DemoTransitions, emb_d: Tensor, emb_crp: Tensor | None, params: dict[str, Tensor]
    ) -> Tensor:
        """The inner-loop loss with action-head parameters ``params``.

        MAML: the action head's part of the shared loss, ``lambda^pos L^pos_act + lambda^g L^g_act``, on the
        demos' (frame, crop, state) -> expert action pairs. DAML: the learned loss ``L_psi`` on the policy's
        activations of the video frames, ``[emb^d; mu; gripper logits]``; the crop and state, which a video of
        another expert does not have, are zero (the state's normalised mean).

        Args:
            demos: one task's demos; emb_d: (M, D) their frame embeddings; emb_crp: (M, D) crop embeddings
                (MAML) or None (DAML); params: the action head parameters (see :meth:`meta_parameters`).
        """
        actor = _ActorAct(self.actor)
        if self.config.algorithm == "maml":
            out = functional_call(actor, params, (emb_d, emb_crp, demos.state, None, demos.step))
            every = torch.ones(emb_d.shape[0], dtype=torch.bool, device=emb_d.device)
            pos, is_open = demos.action[:, :-1], demos.action[:, -1] > 0
            l_pos, l_g = position_nll(out, pos, every), gripper_nll(out, is_open, every)
            return self.config.lambda_pos * l_pos + self.config.lambda_g * l_g
        state_dim = self.config.input_features[OBS_STATE].shape[0]
        zeros_state = emb_d.new_zeros(emb_d.shape[0], state_dim)
        out = functional_call(actor, params, (emb_d, torch.zeros_like(emb_d), zeros_state, None, demos.step))
        activations = torch.cat([emb_d, out.mean, out.gripper_logits], dim=-1)  # (M, A)
        padded, lengths = stack_demos(activations.split(demos.lengths.tolist()))  # (K, L, A)
        valid = torch.arange(padded.shape[1])[None] < lengths[:, None]  # (K, L)
        return self.adaptation_loss(padded, valid.to(emb_d.device))

    def adapted_parameters(self, task: str) -> dict[str, Tensor]:
        """Action-head parameters adapted with ``test_inner_steps`` steps on the K evaluation demos of
        ``task`` (Algorithm 2's fixed draw, or the demos given with ``set_demonstrations`` for DAML); computed
        once per task and cached until the weights change."""
        if task not in self._adapted_cache:
            # lerobot-eval runs the policy under inference_mode; adaptation needs gradients.
            with torch.inference_mode(False), torch.enable_grad():
                if task in self._user_demos:
                    if self.config.algorithm == "maml":
                        raise ValueError(
                            "MAML adapts on demos with states and actions; `set_demonstrations` gives video "
                            "only. Use algorithm='daml' or a demo dataset (`demo_root`)."
                        )
                    frames = [f.clone() for f in self._user_demos[task]]
                    demos = DemoTransitions(
                        torch.cat(frames),
                        torch.cat([torch.arange(f.shape[0]) for f in frames]),
                        torch.tensor([f.shape[0] for f in frames]),
                    )
                else:
                    eps = self.demo_bank.eval_demos(task, self.config.n_demos, self.config.demo_seed)
                    demos = self.demo_transitions(eps)
                params, _ = self.adapt(demos, self.config.test_inner_steps, first_order=True)
            self._adapted_cache[task] = {n: p.detach() for n, p in params.items()}
        return self._adapted_cache[task]

    def demo_transitions(self, episodes: list[int]) -> DemoTransitions:
        """Read the demos ``episodes`` from the demo dataset: frames and steps, plus crops, normalised states
        and actions for MAML. Frames are the demo bank's (subsampled, cached); the rest is read at the same
        rows."""
        bank = self.demo_bank
        frames = [bank.frames(ep).clone() for ep in episodes]
        rows = [_kept_rows(bank, ep) for ep in episodes]
        demos = DemoTransitions(
            torch.cat(frames),
            torch.cat([torch.from_numpy(r - r[0]) for r in rows]),
            torch.tensor([f.shape[0] for f in frames]),
        )
        if self.config.algorithm == "maml":
            table = bank.dataset.hf_dataset.select_columns([OBS_STATE, ACTION])[np.concatenate(rows).tolist()]
            device = self.state_loc.device
            demos.state = (torch.stack(table[OBS_STATE]).to(device) - self.state_loc) / self.state_scale
            demos.action = (torch.stack(table[ACTION]).to(device) - self.action_loc) / self.action_scale
            if self._state_track:
                demos.crop = demos.state
                return demos
            if self._crop_bank is None:
                cfg = self.config
                repo_id = cfg.demo_repo_id or "local/demos"
                self._crop_bank = DemoBank(
                    repo_id, cfg.demo_root, cfg.crop_key, None, cfg.max_demo_frames, cfg.demo_video_backend
                )
            demos.crop = torch.cat([self._crop_bank.frames(ep).clone() for ep in episodes])
        return demos

    def embed_demos(self, demos: DemoTransitions) -> tuple[Tensor, Tensor | None]:
        """emb^d (M, D) of the demo frames and, for MAML, emb^crp (M, D) of their crops (else None)."""
        emb_d = self.embed_demo_frames(demos.frames)
        if demos.crop is None:
            return emb_d, None
        if self._state_track:  # the EE-view slot holds the demo's normalised EE state
            return emb_d, self.visual_crop(demos.crop)
        return emb_d, self.visual_crop(demos.crop.to(emb_d.device).float() / 255)


def _rows(out: HeadOutput | None, idx: Tensor) -> HeadOutput | None:
    return None if out is None else HeadOutput(out.mean[idx], out.log_sigma, out.gripper_logits[idx])


def _kept_rows(bank: DemoBank, episode: int) -> np.ndarray:
    """Absolute dataset rows of the frames the demo bank keeps for ``episode``."""
    ep = bank.dataset.meta.episodes[episode]
    start, end = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
    return start + subsample_indices(end - start, bank.max_frames, bank.stride)


def _buffer(key: str) -> str:
    return "state" if key == OBS_STATE else "action"


def _affine_normalisation(
    config: MetaBCConfig, key: str, dim: int, stats: dict[str, Any] | None
) -> tuple[Tensor, Tensor]:
    """(loc, scale) with LeRobot's normalisation ``(x - loc) / scale`` of ``key`` (NormalizerProcessorStep:
    MEAN_STD ``(x - mean) / (std + eps)``, MIN_MAX ``2 (x - min) / (max - min) - 1``); identity without
    stats (a checkpoint being loaded overwrites them)."""
    loc, scale = torch.zeros(dim), torch.ones(dim)
    if stats is None:
        return loc, scale
    feature_type = config.output_features[key].type if key == ACTION else config.input_features[key].type
    mode = config.normalization_mapping.get(feature_type.value, NormalizationMode.IDENTITY)
    stat = {k: torch.as_tensor(np.asarray(v), dtype=torch.float32).reshape(dim) for k, v in stats.items()
            if k in ("mean", "std", "min", "max")}  # fmt: skip
    eps = 1e-8
    if mode is NormalizationMode.MEAN_STD:
        return stat["mean"], stat["std"] + eps
    if mode is NormalizationMode.MIN_MAX:
        half = torch.where(stat["max"] == stat["min"], torch.tensor(eps), stat["max"] - stat["min"]) / 2
        return stat["min"] + half, half
    if mode is not NormalizationMode.IDENTITY:
        raise NotImplementedError(f"meta-BC (MAML) supports MEAN_STD/MIN_MAX/IDENTITY for {key}. Got {mode}.")
    return loc, scale

"""Demo-conditioned policy base shared by SCAN and the baselines (paper: Algorithms 1 and 2, Figure 1).

A subclass only provides the demo module (:class:`DemoModule`: how K demonstrations become a task embedding);
the visual heads, ActorNet, losses, demo loading, batching, caching and checkpoint checks live here. BC
returns no demo module and gets no task embedding.
"""

from __future__ import annotations

import abc
import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from lerobot.utils.device_utils import resolve_safetensors_device
from safetensors.torch import load_file
from torch import Tensor, nn

from lerobot_scan import checksums, task_batches

from . import card
from .actor import ActorNet, HeadOutput, actor_losses
from .config import DemoConditionedConfig
from .demos import DemoBank, assign_demos, stack_demos, subsample_indices
from .ema import PREFIX as EMA_PREFIX
from .ema import WeightAverage
from .readout import make_state_readout
from .state import StateEncoder
from .visual import VisualHead, random_channel_gain, random_shift

DEMO_DRAWS_FILE = "demo_draws.json"  # beside model.safetensors in a checkpoint (scan-export drops it)


class DemoModule(nn.Module, abc.ABC):
    """Turns the frame embeddings of demonstrations into a task embedding for each playout state.

    Attributes:
        task_dim: size of the task embedding it returns.
    """

    task_dim: int

    @abc.abstractmethod
    def encode_demos(self, demo_emb: Tensor, lengths: Tensor) -> Any:
        """Encode N demos once (shared by every playout state that uses them).

        Args:
            demo_emb: (N, L, D) frame embeddings, zero past each demo's length.
            lengths: (N,) long, real frames per demo.
        Returns: anything :meth:`task_embedding` accepts; padded frames must not influence it.
        """

    @abc.abstractmethod
    def task_embedding(
        self, emb_p: Tensor, encoded: Any, demo_index: Tensor, demo_mask: Tensor
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Task embedding of B playout states.

        Args:
            emb_p: (B, D) playout frame embeddings at t.
            encoded: the output of :meth:`encode_demos` for N demos.
            demo_index: (B, K) long, which of the N demos each state is conditioned on.
            demo_mask: (B, K) bool, False for unused slots (fewer than K demos available).
        Returns: emb_task (B, task_dim) and extras for visualisation (e.g. attention maps).
        """


@dataclass
class PlayoutStates:
    """The N = B * W playout states of a batch of B training windows, flattened window-major.

    Attributes:
        emb_p, emb_crp: (N, D) embeddings of the frames at each state's step.
        state: (N, S) normalised EE vector; action: (N, A) normalised target action.
        step: (N,) long, each state's own episode step (the positional encoding's t).
        act_mask: (N,) bool, real (not padded) states; inv_mask: (N,) bool, real (t, t+1) pairs.
        gripper_weight: (N,) float weight of each state's gripper loss: 0 on padding,
            ``gripper_change_weight`` where the gripper command differs from the window's previous state's.
        out_inv: the inverse model's prediction for each state's (t, t+1) pair (None without one).
        tasks, episodes: (N) task and own episode of each state (None when demos come from another dataset).
    """

    emb_p: Tensor
    emb_crp: Tensor
    state: Tensor
    action: Tensor
    step: Tensor
    act_mask: Tensor
    inv_mask: Tensor
    gripper_weight: Tensor
    out_inv: HeadOutput | None
    tasks: list[str]
    episodes: list[int | None]


class DemoConditionedPolicy(PreTrainedPolicy):
    """Visual heads + demo module + ActorNet (main paper Figures 2 and 3).

    Training (Algorithm 1): a sample is a window of W consecutive playout states (``train_window``); for each
    task in the batch K demos are drawn from the demo dataset (never the window's own episode when the demo
    dataset is the training dataset) and encoded once for all states of that task. Evaluation (Algorithm 2):
    the K demos of a task are drawn once, seeded by (task, `demo_seed`), and their encoding is cached across
    steps and episodes; user-given demos (:meth:`set_demonstrations`) take precedence.
    """

    config_class = DemoConditionedConfig
    name = "demo_conditioned"

    def __init__(self, config: DemoConditionedConfig, **kwargs):
        """
        Args:
            config: policy configuration.
            kwargs: ``dataset_meta`` (training only): metadata of the training dataset, the default demo
                dataset.
        """
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.ema: WeightAverage | None = None  # built on first use, once subclasses added their modules
        dataset_meta = kwargs.get("dataset_meta")
        self._exclude_own_episode = False
        if dataset_meta is not None:
            self._adopt_training_dataset(dataset_meta)

        state_dim = config.input_features[OBS_STATE].shape[0]
        action_dim = config.action_feature.shape[0]
        self._state_track = config.obs_type == "state"
        # The two heads keep the paper's roles (scene view shared with the demos; end-effector view) and
        # names in both tracks; in the state track they are MLPs of the environment state and of the EE state.
        self.visual_rgbd: VisualHead | StateEncoder
        self.visual_crop: VisualHead | StateEncoder
        if self._state_track:
            env_dim = config.input_features[config.env_state_key].shape[0]
            self.visual_rgbd = StateEncoder(
                env_dim,
                config.embed_dim,
                config.state_hidden_dims,
                config.appearance_noise,
                config.appearance == "drop",
            )
            self.visual_crop = StateEncoder(state_dim, config.embed_dim, config.state_hidden_dims)
            self.visual_rgbd.set_statistics((kwargs.get("dataset_stats") or {}).get(config.env_state_key))
            if dataset_meta is not None:  # (at evaluation the flags come with the weights)
                names = dataset_meta.features.get(config.env_state_key, {}).get("names")
                self.visual_rgbd.set_noisy_dims(names, config.appearance_suffixes)
        else:
            head = dict(trunk=config.trunk, embed_dim=config.embed_dim, dropout=config.dropout,
                        image_size=config.image_size, pooling=config.pooling,
                        self_attention=config.visual_self_attention)  # fmt: skip
            self.visual_rgbd = VisualHead(use_depth=config.depth_key is not None, **head)
            self.visual_crop = VisualHead(use_depth=False, **head)
        self.state_readout = make_state_readout(config, dataset_meta, kwargs.get("dataset_stats"))
        self.demo_module = self.make_demo_module()
        task_dim = self.demo_module.task_dim if self.demo_module is not None else 0
        self._uses_demos = task_dim > 0
        if dataset_meta is not None and config.windows_per_task > 0:
            # lerobot-train builds its sampler after the policy: batches of one task each (Algorithm 1), for
            # every type, those without a demo module (BC, meta-BC) included
            task_batches.request(config.windows_per_task, [t[0] for t in dataset_meta.episodes["tasks"]])
        self.actor = ActorNet(
            config.embed_dim,
            state_dim,
            task_dim,
            action_dim,
            config.actor_hidden_dims,
            config.max_episode_len,
            config.positional_encoding,
            config.init_log_sigma,
            config.inverse_model,
        )

        self._demo_bank: DemoBank | None = None
        # Training draws demos from a stream keyed on (demo_seed, rank, training step): ranks (accelerate and
        # torchrun set RANK) differ, and the step count, saved with the weights, makes a resumed run draw
        # what the uninterrupted one would have.
        self._rank = int(os.environ.get("RANK", "0"))
        self._training_steps = 0
        self._rng: np.random.Generator | None = None  # set by every training forward
        self._user_demos: dict[str, list[Tensor]] = {}
        self._encoded_cache: dict[str, Any] = {}
        self.last_extras: dict[str, dict[str, Tensor]] = {}
        self.reset()

    @abc.abstractmethod
    def make_demo_module(self) -> DemoModule | None:
        """Build the module that turns demos into task embeddings; None or a module with ``task_dim == 0``
        means no task embedding and no demos are read (BC)."""

    # LeRobot interface.

    def generate_model_card(self, dataset_repo_id, model_type, license, tags, cfg=None, dataset_meta=None):
        """LeRobot's card (written by ``push_to_hub``) plus how to condition the policy on K demos, its
        training data and its meta-test (not measured at training time; ``scan-export --results`` adds it)."""
        tags = [*(tags or []), "few-shot-imitation", "gym-scan"]
        model_card = super().generate_model_card(
            dataset_repo_id, model_type, license, tags, cfg=cfg, dataset_meta=dataset_meta
        )
        episodes = dataset_meta.total_episodes if dataset_meta is not None else None
        task = card.collection_task(Path(dataset_meta.root)) if dataset_meta is not None else None
        model_card.text += "\n" + card.sections(vars(self.config), task, dataset_repo_id, episodes, None)
        return model_card

    def get_optim_params(self) -> Iterator[nn.Parameter] | list[dict[str, Any]]:
        if self.config.vision_lr is None:
            return self.parameters()
        vision = ("visual_rgbd.", "visual_crop.", "state_readout.")
        named = list(self.named_parameters())
        return [
            {"params": [p for n, p in named if not n.startswith(vision)]},
            {"params": [p for n, p in named if n.startswith(vision)], "lr": self.config.vision_lr},
        ]

    def update(self) -> None:
        """Called by ``lerobot-train`` after each optimiser step: folds the weights into their EMA."""
        if self._weight_average() is not None:
            self.ema.update()

    def train(self, mode: bool = True) -> DemoConditionedPolicy:
        """Eval mode runs the EMA of the weights (if ``ema_decay`` > 0), training mode the trained ones."""
        super().train(mode)
        if self.ema is not None:
            (self.ema.swap_out if mode else self.ema.swap_in)()
        return self

    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        """A checkpoint holds the trained weights (resumed) and their EMA (evaluated), whatever the mode,
        and the number of training steps that drew demos (:data:`DEMO_DRAWS_FILE`)."""
        (Path(save_directory) / DEMO_DRAWS_FILE).write_text(json.dumps({"steps": self._training_steps}))
        if self.ema is None or state_dict is not None:
            return super()._save_pretrained(save_directory, state_dict)
        with self.ema.trained_weights():
            super()._save_pretrained(save_directory)

    def reset(self):
        """Called at every environment reset: restarts the playout step counter (the demos are kept)."""
        self._step: Tensor | None = None

    def forward(self, batch: dict[str, Any]) -> tuple[Tensor, dict[str, float]]:
        """Loss of a batch of B training windows: the mean over their real states (and real (t, t+1) pairs).

        Args:
            batch: images (B, W + 1, C, H, W) in [0, 1], ``observation.state`` (B, W + 1, S), ``action``
                (B, W, A) normalised, ``*_is_pad`` masks, ``task`` (list of B str), ``episode_index`` (B,)
                and ``timestamp`` (B,) of each window's first frame.
        """
        self._encoded_cache.clear()  # weights change: encodings cached for evaluation are stale
        self._rng = self._next_demo_rng()
        s = self._playout_states(batch)
        emb_task = None
        if self._uses_demos:
            emb_task, _ = self._task_embedding_for_training(s.emb_p, s.tasks, s.episodes)
        out_act = self.actor.act(s.emb_p, s.emb_crp, s.state, emb_task, s.step)
        cfg = self.config
        loss, terms = actor_losses(
            out_act,
            s.out_inv,
            s.action,
            s.act_mask,
            s.inv_mask,
            cfg.lambda_pos,
            cfg.lambda_g,
            s.gripper_weight,
        )
        if self._uses_demos:  # demo draws (and encodings) this step: 1 with `windows_per_task` batches
            terms["tasks"] = float(len(set(batch["task"])))
        return self._with_aux_loss(loss, terms, s, batch), terms

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Any], **kwargs) -> Tensor:
        """(B, 1, A) normalised action for a single-timestep batch (images (B, C, H, W), state (B, S))."""
        self._eval_mode()
        self.check_inputs(batch)
        return self._act(batch).to_action()[:, None]

    def _eval_mode(self) -> None:
        """Eval mode (the EMA swapped in) if not in it yet: an env step's action would otherwise walk every
        module to set a mode that is already set."""
        if self.training:
            self.eval()

    @torch.no_grad()
    def select_action(self, batch: dict[str, Any], **kwargs) -> Tensor:
        """(B, A) normalised action; advances the playout step counter. Attention maps and contexts of the
        step are in :attr:`last_extras` (per task: ``rows`` of the batch plus the demo module's extras)."""
        action = self.predict_action_chunk(batch)[:, 0]
        self._step += 1
        return action

    def check_inputs(self, batch: dict[str, Any]) -> None:
        """Refuse a single-timestep batch whose inputs are missing, misshaped or non-finite (NaN would
        otherwise come out as a NaN action); images may be of any size (the heads resize them)."""
        for key, feature in self.config.input_features.items():
            if key not in batch:
                raise ValueError(
                    f"The batch lacks {key!r}; the policy reads {sorted(self.config.input_features)}"
                )
            x, shape = batch[key], tuple(feature.shape)
            if x.ndim != len(shape) + 1 or (len(shape) == 1 and x.shape[1:] != shape):
                raise ValueError(f"{key} must be (B, {', '.join(map(str, shape))}); got {tuple(x.shape)}.")
            # A finite sum means every element is finite (one reduction; isfinite() is four passes over
            # the images, ~9 % of an image policy's step); only a non-finite sum needs the element check.
            if x.is_floating_point() and not torch.isfinite(x.sum()) and not torch.isfinite(x).all():
                raise ValueError(f"{key} holds non-finite values (NaN or inf).")

    # Demonstrations.

    @property
    def uses_demos(self) -> bool:
        """Whether the policy reads demos (False for BC, whose demo module is absent)."""
        return self._uses_demos

    @property
    def demo_bank(self) -> DemoBank:
        """The demo dataset, opened on first use."""
        if self._demo_bank is None:
            if self.config.demo_repo_id is None and self.config.demo_root is None:
                raise ValueError(
                    "No demo dataset: set `demo_root`/`demo_repo_id` (e.g. --policy.demo_root=...) or give "
                    "demonstrations with `set_demonstrations(task, demos)`."
                )
            self._demo_bank = DemoBank(
                self.config.demo_repo_id or "local/demos",
                self.config.demo_root,
                self.config.scene_key,
                None if self._state_track else self.config.depth_key,
                self.config.max_demo_frames,
                self.config.demo_video_backend,
                self.config.demo_stride,
            )
        return self._demo_bank

    def set_demonstrations(self, task: str, demos: Sequence[dict[str, Tensor]]) -> None:
        """Condition on your own demonstrations of ``task`` (e.g. recorded on your robot) instead of the demo
        dataset; the ``task`` strings of later batches select them.

        Args:
            demos: one dict per demo with ``rgb_key`` (L, 3, H, W) and, if the policy uses depth,
                ``depth_key`` (L, 1 or 3, H, W) frames, uint8 or float in [0, 1]; in the state track
                ``env_state_key`` (L, E) float vectors. The first K are used.
        """
        frames = []
        cfg = self.config
        for demo in demos[: cfg.n_demos]:
            if self._state_track:
                keys = [cfg.env_state_key]
            else:
                keys = [cfg.rgb_key] + ([cfg.depth_key] if cfg.depth_key else [])
            missing = [key for key in keys if key not in demo]
            if missing:
                raise ValueError(f"Demonstration lacks {missing}; it has {sorted(demo)}.")
            if self._state_track:
                clip = torch.as_tensor(demo[keys[0]], dtype=torch.float32)
                expected = cfg.input_features[cfg.env_state_key].shape[0]
                if clip.ndim != 2 or clip.shape[1] != expected:
                    raise ValueError(
                        f"`{keys[0]}` of a demonstration must be (L, {expected}); got {tuple(clip.shape)}."
                    )
            else:
                parts = [_to_uint8(demo[keys[0]])] + [_to_uint8(demo[key])[:, :1] for key in keys[1:]]
                clip = torch.cat(parts, dim=1)
            frames.append(
                clip[
                    torch.from_numpy(
                        subsample_indices(clip.shape[0], self.config.max_demo_frames, self.config.demo_stride)
                    )
                ]
            )
        if not frames:
            raise ValueError(f"No demonstration given for task {task!r}.")
        self._user_demos[task] = frames
        self._encoded_cache.pop(task, None)

    # Internals.

    def _adopt_training_dataset(self, meta: Any) -> None:
        """Default the demo dataset and fps to the training dataset's (saved in config.json for eval)."""
        if self.config.demo_repo_id is None and self.config.demo_root is None:
            self.config.demo_repo_id, self.config.demo_root = meta.repo_id, str(meta.root)
        if self.config.demo_root is not None:
            self._exclude_own_episode = Path(self.config.demo_root).resolve() == Path(meta.root).resolve()
        if self.config.fps is None:
            self.config.fps = int(meta.fps)
        elif self.config.fps != meta.fps:
            raise ValueError(f"`fps` is {self.config.fps} but the training dataset runs at {meta.fps}.")

    def _with_aux_loss(
        self, loss: Tensor, terms: dict[str, float], s: PlayoutStates, batch: dict[str, Any]
    ) -> Tensor:
        """Add the weighted auxiliary position loss (if any) to a training loss and its logged terms."""
        if self.state_readout is None:
            return loss
        w = self.config.train_window
        aux = self.state_readout.loss(
            torch.cat([s.emb_p, s.emb_crp], dim=-1),
            batch[self.config.env_state_key][:, :w].flatten(0, 1),
            s.act_mask.float(),
        )
        terms["l_aux_state"] = aux.item()
        return loss + self.config.aux_state_weight * aux

    def _step_from_timestamp(self, timestamp: Tensor) -> Tensor:
        if self.config.fps is None:
            raise ValueError("`fps` is unknown: set --policy.fps to the dataset's frame rate.")
        return (timestamp * self.config.fps).round().long()

    def _encode_playout(self, batch: dict[str, Any], flat, augment: bool = False) -> tuple[Tensor, Tensor]:
        """emb^p and emb^crp of the playout frames, each (N, D) with N the frames ``flat`` lays out;
        ``augment`` applies the training-time random shift (RGB and depth of a frame move together) and the
        crop camera's colour jitter."""
        cfg = self.config
        if self._state_track:
            return self.visual_rgbd(flat(batch[cfg.env_state_key])), self.visual_crop(flat(batch[OBS_STATE]))
        rgb, crop = flat(batch[cfg.rgb_key]), flat(batch[cfg.crop_key])
        depth = flat(batch[cfg.depth_key])[:, :1] if cfg.depth_key is not None else None
        if augment and cfg.random_shift > 0:
            rgbd = random_shift(rgb if depth is None else torch.cat([rgb, depth], dim=1), cfg.random_shift)
            rgb, depth = rgbd[:, :3], (None if depth is None else rgbd[:, 3:])
            crop = random_shift(crop, cfg.random_shift)
        if augment and cfg.crop_colour_jitter > 0:
            crop = random_channel_gain(crop, cfg.crop_colour_jitter)
        return self.visual_rgbd(rgb, depth), self.visual_crop(crop)

    def _playout_states(self, batch: dict[str, Any]) -> PlayoutStates:
        """Encode the W + 1 frames of each window once and lay out its W states (see :class:`PlayoutStates`).

        Windows start at any frame (LeRobot's sampler); one that runs past its episode's end is padded by
        LeRobot, and its padded states (and the pair of the last real state, which has no real t + 1) are
        masked out, so the losses average exactly the real states and pairs of the batch."""
        w = self.config.train_window
        b = batch[OBS_STATE].shape[0]
        emb_p, emb_crp = self._encode_playout(batch, flat=lambda x: x.flatten(0, 1), augment=self.training)
        emb_p, emb_crp = emb_p.view(b, w + 1, -1), emb_crp.view(b, w + 1, -1)
        out_inv = None
        if self.config.inverse_model:
            out_inv = self.actor.inverse(
                emb_p[:, :w].flatten(0, 1), emb_crp[:, :w].flatten(0, 1),
                emb_p[:, 1:].flatten(0, 1), emb_crp[:, 1:].flatten(0, 1),
            )  # fmt: skip
        act_mask = ~batch[f"{ACTION}_is_pad"][:, :w]
        inv_mask = act_mask & ~batch[f"{self.config.scene_key}_is_pad"][:, 1 : w + 1]
        is_open = batch[ACTION][:, :w, -1] > 0
        changed = torch.zeros_like(act_mask)
        changed[:, 1:] = (is_open[:, 1:] != is_open[:, :-1]) & act_mask[:, 1:]
        gripper_weight = act_mask.float() + (self.config.gripper_change_weight - 1.0) * changed.float()
        first = self._step_from_timestamp(batch["timestamp"])
        step = first[:, None] + torch.arange(w, device=first.device)
        episodes = batch["episode_index"].tolist() if self._exclude_own_episode else [None] * b
        return PlayoutStates(
            emb_p=emb_p[:, :w].flatten(0, 1),
            emb_crp=emb_crp[:, :w].flatten(0, 1),
            state=batch[OBS_STATE][:, :w].flatten(0, 1),
            action=batch[ACTION][:, :w].flatten(0, 1),
            step=step.flatten(),
            act_mask=act_mask.flatten(),
            inv_mask=inv_mask.flatten(),
            gripper_weight=gripper_weight.flatten(),
            out_inv=out_inv,
            tasks=[task for task in batch["task"] for _ in range(w)],
            episodes=[ep for ep in episodes for _ in range(w)],
        )

    def embed_demo_frames(self, frames: Tensor) -> Tensor:
        """emb^d (M, D) of M demo frames: uint8 (M, 3 [+ 1], H, W) images, or (M, E) environment states."""
        device = next(self.parameters()).device
        if self._state_track:
            return self.visual_rgbd(frames.to(device))
        x = frames.to(device).float() / 255
        return self.visual_rgbd(x[:, :3], x[:, 3:4] if self.config.depth_key is not None else None)

    def _encode_demos(self, demos: Sequence[Tensor]) -> Any:
        """Embed the real frames of ``demos`` ((L_i, ...) each) and run the demo module on the padded
        embeddings."""
        # Only real frames go through the head; the (small) embeddings are padded afterwards.
        with torch.set_grad_enabled(torch.is_grad_enabled() and self.config.demo_grad):
            emb = self.embed_demo_frames(torch.cat(list(demos)))  # (M, D)
        demo_emb, lengths = stack_demos(emb.split([d.shape[0] for d in demos]))  # (N, L, D), (N,)
        return self.demo_module.encode_demos(demo_emb, lengths.to(emb.device))

    def _task_embedding_for_training(
        self, emb_p: Tensor, tasks: list[str], episodes: list[int | None]
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """One draw of demos per task of the batch, encoded together in one pass. The draw leaves out the
        batch's own episodes of the task; if fewer than K others remain it takes K + 1 of all episodes, so
        that each sample still keeps K besides its own."""
        k = self.config.n_demos
        draws = {}
        for task in dict.fromkeys(tasks):
            own = {ep for t, ep in zip(tasks, episodes, strict=True) if t == task and ep is not None}
            exclude = own if len(self.demo_bank.episodes_of(task)) - len(own) >= k else set()
            draws[task] = self.demo_bank.sample(task, k + len(own - exclude), self._rng, exclude=exclude)
        unique, demo_index, demo_mask = assign_demos(draws, tasks, episodes, k)
        demo_index, demo_mask = demo_index.to(emb_p.device), demo_mask.to(emb_p.device)
        encoded = self._encode_demos([self.demo_bank.frames(ep) for ep in unique])
        return self.demo_module.task_embedding(emb_p, encoded, demo_index, demo_mask)

    def _eval_encoding(self, task: str) -> tuple[Any, int]:
        """Cached encoding of the K evaluation demos of ``task`` and their number."""
        if task not in self._encoded_cache:
            if task in self._user_demos:
                demos = self._user_demos[task]
            else:
                eps = self.demo_bank.eval_demos(task, self.config.n_demos, self.config.demo_seed)
                demos = [self.demo_bank.frames(ep) for ep in eps]
            self._encoded_cache[task] = (self._encode_demos(demos), len(demos))
        return self._encoded_cache[task]

    def _act(self, batch: dict[str, Any]) -> HeadOutput:
        emb_p, emb_crp = self._encode_playout(batch, flat=lambda x: x)
        b = emb_p.shape[0]
        if self._step is None or self._step.shape[0] != b:
            self._step = torch.zeros(b, dtype=torch.long, device=emb_p.device)
        emb_task = None
        self.last_extras = {}
        if self._uses_demos:
            tasks = list(batch["task"])
            emb_task = emb_p.new_zeros(b, self.demo_module.task_dim)
            for task in dict.fromkeys(tasks):
                rows = torch.tensor([i for i, t in enumerate(tasks) if t == task], device=emb_p.device)
                encoded, n = self._eval_encoding(task)
                demo_index = torch.arange(n, device=emb_p.device).expand(len(rows), n)
                demo_mask = torch.ones_like(demo_index, dtype=torch.bool)
                emb, extras = self.demo_module.task_embedding(emb_p[rows], encoded, demo_index, demo_mask)
                emb_task[rows] = emb
                self.last_extras[task] = {"rows": rows, **extras}
        return self.actor.act(emb_p, emb_crp, batch[OBS_STATE], emb_task, self._step)

    def _next_demo_rng(self) -> np.random.Generator:
        """The demo-draw stream of the next training step (called once per training forward)."""
        rng = np.random.default_rng([self.config.demo_seed, self._rank, self._training_steps])
        self._training_steps += 1
        return rng

    def _weight_average(self) -> WeightAverage | None:
        """The EMA of the weights, built on first use (None when ``ema_decay`` is 0)."""
        if self.ema is None and self.config.ema_decay > 0:
            self.ema = WeightAverage(dict(self.named_parameters()), self.config.ema_decay)
        return self.ema

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        """Load weights strictly: LeRobot's default (strict=False) only warns, which would silently run a
        randomly initialised module when the checkpoint does not match the config. An exported folder's
        weights are checked against its SHA-256 sums first."""
        checksums.verify(Path(model_file).parent, [Path(model_file).name])
        state = load_file(model_file, device=resolve_safetensors_device(map_location))
        if model._weight_average() is None:  # ema_decay=0 on an EMA checkpoint: its trained weights
            state = {k: v for k, v in state.items() if not k.startswith(EMA_PREFIX)}
        own = model.state_dict()
        missing, unexpected = sorted(own.keys() - state.keys()), sorted(state.keys() - own.keys())
        shapes = [
            f"{k}: checkpoint {tuple(state[k].shape)} vs model {tuple(own[k].shape)}"
            for k in own.keys() & state.keys()
            if state[k].shape != own[k].shape
        ]
        if missing or unexpected or shapes:
            raise ValueError(
                f"Weights in {model_file} do not match the {cls.__name__} built from its config: "
                f"missing {missing[:10]}, unexpected {unexpected[:10]}, shape mismatches {shapes[:10]}."
            )
        model.load_state_dict(state, strict=True)
        draws = Path(model_file).parent / DEMO_DRAWS_FILE
        if draws.is_file():  # a lerobot-train checkpoint: --resume continues its demo stream
            model._training_steps = int(json.loads(draws.read_text())["steps"])
        return model


def _to_uint8(frames: Tensor) -> Tensor:
    return frames if frames.dtype == torch.uint8 else (frames.clamp(0, 1) * 255).round().to(torch.uint8)

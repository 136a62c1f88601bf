"""Configuration shared by SCAN and the baselines built on its visual head and ActorNet."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_scan.policies.common.visual import POOLINGS

# preset -> (trunk, image_size, max_demo_frames)
PRESETS: dict[str, tuple[str, int, int]] = {
    "cpu": ("small", 64, 10),  # 10 demo frames: 1.7x the states/s of 20 (benchmarks/train.py)
    "paper": ("sa_resnet18", 128, 100),
}
OBS_TYPES = ("images", "state")
STATE_DEMO_FRAMES = 25  # state track: demo frames are cheap to encode (an MLP), so keep more of them


@dataclass
class DemoConditionedConfig(PreTrainedConfig):
    """Shared configuration of the demo-conditioned policies (SCAN, TaskEmb, TANet, ...) and of BC.

    Defaults follow the SCAN paper (AAAI 2022) and its supplementary Tables 2-4 where it gives a value,
    otherwise docs/design.md ("Choices the paper leaves open").

    Notes on the inputs and outputs:
        - ``obs_type="images"`` (the paper): ``rgb_key`` and ``crop_key`` images and ``observation.state`` are
          required, ``depth_key`` is optional (None for RGB-only data; channel 0 of the 8-bit depth image is
          used). ``obs_type="state"`` (the state track): ``env_state_key`` and ``observation.state``; an MLP
          of the environment state takes Visual_rgbd's place (playout states and demos), an MLP of
          ``observation.state`` Visual_crop's. Inputs of the other type are dropped from ``input_features``,
          so an image policy never sees the environment state and a state policy needs no cameras.
        - ``action`` is required: positions followed by one gripper command (last dimension). It is MIN_MAX
          normalised so the Tanh position head spans the action range; "open" is the upper half of the gripper
          range, and the policy outputs the range's max (open) or min (close).
        - Demonstrations (frames only) come from the demo dataset, grouped by the frame's ``task`` string.
          ``demo_repo_id``/``demo_root`` None means the training dataset itself, minus the sample's own
          episode; it is written into the config in training so that ``lerobot-eval`` finds it, and can be
          overridden with ``--policy.demo_root`` (e.g. with the novel-split dataset).
        - Training samples are playout windows (Algorithm 1): frames t..t+W (t+W only for the inverse model)
          and actions t..t+W-1 of one episode, whose W states share one draw of K demos. LeRobot pads past
          the episode's end (``*_is_pad``); padded states and pairs are masked out of the losses.

    Args:
        obs_type: "images" (visual heads, the paper) or "state" (MLP encoders of the low-dim state).
        env_state_key: the environment-state feature of the state track.
        state_hidden_dims: hidden layer sizes of the state track's MLP encoders.
        appearance: state track: what the encoder does with the environment-state dimensions named with
            ``appearance_suffixes`` (the bowls' colour, shape and size): "drop" them (the default: zeroed in
            training and evaluation, the policy sees positions only; measured best) or "keep" them. See
            docs/design.md.
        appearance_noise: state track, training only, with appearance="keep": std (normalised units) of
            Gaussian noise on those dimensions, for playout states and demos; 0 = off.
        appearance_suffixes: which environment-state dimensions are appearance, by name suffix.
        preset: "cpu" (small SA conv trunk, 64 px, 10 demo frames) or "paper" (two SA-ResNet18, 128 px,
            100 demo frames). Same code path; only the defaults of `trunk`, `image_size` and
            `max_demo_frames` differ.
        trunk: "small" or "sa_resnet18"; None = the preset's.
        image_size: frames are resized to this square size; None = the preset's.
        embed_dim: size of the visual embeddings emb^p, emb^crp, emb^d (128, supp. Table 2).
        actor_hidden_dims: dense layer sizes of the ActorNet heads.
        max_episode_len: length of the positional encoding table (100, supp. Table 3).
        init_log_sigma: initial learnable log-sigma of the position NLLs (normalised action units); the paper
            gives none. -2 (sigma 0.14, ~5 cm): from 0 (sigma 1, ~35 cm) Adam at lr 2e-4 needs ~10k steps
            before centimetre errors weigh in the loss (docs/design.md).
        positional_encoding: add PE_1D(t) to the action head's input (the paper's choice); False for the
            ablation that keeps the step out of the policy.
        inverse_model: train the inverse dynamics model (L^pos_inv + L^g_inv) beside the action head (the
            paper); False for supplementary Table 5's ablation without it.
        visual_self_attention: the two self-attention modules of every visual trunk (the paper); False for
            Table 5's ablation without them (the image track: the state track has no trunk).
        dropout: dropout after the visual heads' dense layer (0.5, supp. Table 2).
        pooling: how the visual trunks pool their final feature map: "mean" (global average, the paper),
            "keypoints" (spatial softmax, Levine et al. 2016: the expected image position of each channel) or
            "multiscale" (the mean plus keypoints of an early H/4 map, which localise 2-3 px objects).
        aux_state_weight: weight of the image track's auxiliary position loss (0 = off, the paper): a linear
            read-out of [emb^p; emb^crp] regresses the objects' positions of `env_state_key` in training
            only (`readout.py`); the training dataset must record that feature, evaluation needs none.
        aux_state_dims: the regressed dimensions' names; None = every position of the training dataset's
            environment state (resolved at training and saved).
        n_demos: K, the number of demonstrations per task (5 in the paper's main results).
        demo_repo_id: repo id of the demo dataset; None = the training dataset's.
        demo_root: folder of the demo dataset; None = the training dataset's (or the Hub cache of
            `demo_repo_id` if only that is given).
        max_demo_frames: demos are subsampled uniformly to this many frames; None = the preset's (state
            track: 25).
        demo_stride: if set, demos keep every `demo_stride`-th frame (at most `max_demo_frames`) instead of
            the uniform subsampling, so frame i of every demo is the same absolute step (TANet sets it).
        demo_seed: seed of the demo draws (training) and of the fixed per-task K demos at evaluation.
        demo_grad: False: in training, the demo frames go through the visual head without gradient (the
            demo module still trains on their embeddings; the head learns from the playout frames alone),
            which cuts SCAN's demo encoding, most of its extra cost over BC, to a forward pass
            (benchmarks/train.py); True = end to end, as the paper. SCAN, TaskEmb and TANet; meta-BC adapts
            on its demo's frames and refuses False. False cost nothing on PP and 6-19 points of image
            PPP success (results/image_track/scan_ppp_demo_nograd/).
        demo_video_backend: decoder for video demo datasets.
        train_window: W, playout states per training sample (1 = single states). See docs/design.md.
        random_shift: DrQ random shift (Kostrikov et al. 2020) of the playout frames in training, in pixels
            (0 = off): replicate-pad and crop back at a random offset, per frame.
        crop_colour_jitter: j > 0: in training, every playout frame of the crop camera has each colour
            channel scaled by its own gain, uniform in [1 - j, 1 + j] (0 = off), so what the policy reads from
            that camera (the release over a bowl) cannot key on the bowl's colour; the front camera, which
            tells the target bowl from the other by its colour, is left as it is
            (results/image_track/ppp_dark_bowls/).
        windows_per_task: G > 0: ``lerobot-train`` batches G consecutive windows of one task (set it to the
            ``--batch_size``: a batch of one task, as the paper's Algorithm 1), so one draw of K demos serves
            the whole batch (:mod:`lerobot_scan.task_batches`); 0 = LeRobot's order, tasks mixed.
        rgb_key: RGB image feature of playouts and demos.
        depth_key: depth image feature, or None.
        crop_key: end-effector crop image feature (playout only).
        fps: dataset frame rate, used to turn the frame timestamp into the step index t of the positional
            encoding; None = read from the training dataset.
        lambda_pos: weight of the position losses.
        lambda_g: weight of the open/close losses.
        gripper_change_weight: weight of the action head's open/close loss on the states where the gripper
            command changes (within a window); 1 = the paper's plain mean. Against the "copycat" policy that
            repeats the gripper state it observes and so never starts a grasp (docs/design.md).
        lr: Adam learning rate (2e-4 in the paper; 2e-5 for fine-tuning).
        vision_lr: learning rate of the visual heads and the auxiliary read-out (ACT's
            `optimizer_lr_backbone`); None = `lr`. Windows of correlated frames teach them slowly at `lr`.
        weight_decay: Adam weight decay.
        grad_clip_norm: gradient clipping norm.
        ema_decay: decay of an exponential moving average of the weights that evaluation runs (``eval()``
            swaps it in, ``train()`` back; checkpoints hold both), 0 = off (the paper). Against the
            checkpoint-to-checkpoint swings of closed-loop success (docs/design.md).
    """

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            # Normalised inside the policy (StateEncoder), where demos and playout states meet.
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )

    # Architecture.
    obs_type: str = "images"
    env_state_key: str = OBS_ENV_STATE
    state_hidden_dims: tuple[int, ...] = (256,)
    appearance: str = "drop"
    appearance_noise: float = 0.0
    appearance_suffixes: tuple[str, ...] = ("_r", "_g", "_b", "_sides", "_radius", "_wall_height")
    preset: str = "cpu"
    trunk: str | None = None
    image_size: int | None = None
    embed_dim: int = 128
    actor_hidden_dims: tuple[int, ...] = (256, 128)
    max_episode_len: int = 100
    positional_encoding: bool = True
    inverse_model: bool = True
    visual_self_attention: bool = True
    init_log_sigma: float = -2.0
    dropout: float = 0.5
    pooling: str = "mean"
    aux_state_weight: float = 0.0
    aux_state_dims: tuple[str, ...] | None = None

    # Demonstrations.
    n_demos: int = 5
    demo_repo_id: str | None = None
    demo_root: str | None = None
    max_demo_frames: int | None = None
    demo_stride: int | None = None
    demo_seed: int = 0
    demo_grad: bool = True
    demo_video_backend: str = "pyav"

    # Training samples.
    train_window: int = 16
    random_shift: int = 0
    crop_colour_jitter: float = 0.0
    windows_per_task: int = 0

    # Inputs.
    rgb_key: str = "observation.images.front"
    depth_key: str | None = "observation.images.depth"
    crop_key: str = "observation.images.crop"
    fps: int | None = None

    # Training preset.
    lambda_pos: float = 1.0
    lambda_g: float = 1.0
    gripper_change_weight: float = 1.0
    lr: float = 2e-4
    vision_lr: float | None = None
    weight_decay: float = 0.0
    grad_clip_norm: float = 10.0
    ema_decay: float = 0.0

    def __post_init__(self):
        super().__post_init__()
        if self.preset not in PRESETS:
            raise ValueError(f"`preset` must be one of {list(PRESETS)}. Got {self.preset!r}.")
        if self.obs_type not in OBS_TYPES:
            raise ValueError(f"`obs_type` must be one of {list(OBS_TYPES)}. Got {self.obs_type!r}.")
        trunk, image_size, max_demo_frames = PRESETS[self.preset]
        if self.obs_type == "state":
            max_demo_frames = STATE_DEMO_FRAMES
        self.trunk = self.trunk or trunk
        self.image_size = self.image_size or image_size
        self.max_demo_frames = self.max_demo_frames or max_demo_frames
        if self.trunk not in ("small", "sa_resnet18"):
            raise ValueError(f"`trunk` must be 'small' or 'sa_resnet18'. Got {self.trunk!r}.")
        if self.n_demos < 1:
            raise ValueError(f"`n_demos` must be at least 1. Got {self.n_demos}.")
        if self.max_demo_frames < 2:
            raise ValueError(
                f"`max_demo_frames` must be at least 2 (first and last). Got {self.max_demo_frames}."
            )
        if self.demo_stride is not None and self.demo_stride < 1:
            raise ValueError(f"`demo_stride` must be at least 1 (or None). Got {self.demo_stride}.")
        if self.train_window < 1:
            raise ValueError(f"`train_window` must be at least 1. Got {self.train_window}.")
        if self.windows_per_task < 0:
            raise ValueError(f"`windows_per_task` must be >= 0 (0 = off). Got {self.windows_per_task}.")
        if self.gripper_change_weight < 0:
            raise ValueError(f"`gripper_change_weight` must be >= 0. Got {self.gripper_change_weight}.")
        if self.appearance not in ("keep", "drop"):
            raise ValueError(f"`appearance` must be 'keep' or 'drop'. Got {self.appearance!r}.")
        if self.appearance_noise < 0:
            raise ValueError(f"`appearance_noise` must be >= 0. Got {self.appearance_noise}.")
        if self.random_shift < 0:
            raise ValueError(f"`random_shift` must be >= 0 pixels. Got {self.random_shift}.")
        if not 0 <= self.crop_colour_jitter < 1:
            raise ValueError(f"`crop_colour_jitter` must be in [0, 1). Got {self.crop_colour_jitter}.")
        if self.pooling not in POOLINGS:
            raise ValueError(f"`pooling` must be one of {', '.join(POOLINGS)}. Got {self.pooling!r}.")
        if self.aux_state_weight < 0:
            raise ValueError(f"`aux_state_weight` must be >= 0. Got {self.aux_state_weight}.")
        if self.vision_lr is not None and self.vision_lr <= 0:
            raise ValueError(f"`vision_lr` must be > 0 (or None: `lr`). Got {self.vision_lr}.")
        if not self.visual_self_attention and self.obs_type == "state":
            raise ValueError("`visual_self_attention` is for the image track: the state track has no trunk.")
        if self.aux_state_weight > 0 and self.obs_type == "state":
            raise ValueError("`aux_state_weight` is for the image track: the state track sees the positions.")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"`ema_decay` must be in [0, 1) (0 = off). Got {self.ema_decay}.")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"`dropout` must be in [0, 1). Got {self.dropout}.")
        if self.n_obs_steps != 1:
            raise ValueError(f"`n_obs_steps` must be 1 (the playout step t). Got {self.n_obs_steps}.")

    @property
    def observation_delta_indices(self) -> list[int]:
        return list(range(self.train_window + 1))  # t..t+W: the last frame only feeds the inverse model

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.train_window))

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.lr, weight_decay=self.weight_decay, grad_clip_norm=self.grad_clip_norm)

    def get_scheduler_preset(self) -> None:
        return None

    @property
    def scene_key(self) -> str:
        """The feature demos are made of and emb^p is computed from: the RGB image, or the env state."""
        return self.env_state_key if self.obs_type == "state" else self.rgb_key

    def validate_features(self) -> None:
        """Keep the inputs of ``obs_type`` only; raise ValueError naming missing or malformed features."""
        if self.obs_type == "state":
            required = {self.env_state_key: None, OBS_STATE: None}
        else:
            required = {self.rgb_key: FeatureType.VISUAL, self.crop_key: FeatureType.VISUAL, OBS_STATE: None}
            if self.depth_key is not None:
                required[self.depth_key] = FeatureType.VISUAL
        inputs = self.input_features or {}
        if self.obs_type == "state":
            hint = "Collect with `gym-scan-collect --obs-type state` (or set `env_state_key`)."
        else:
            hint = "Set `rgb_key`, `crop_key` or `depth_key` (None for RGB-only data)."
        missing = [key for key in required if key not in inputs]
        if missing:
            raise ValueError(
                f"{type(self).__name__} (obs_type={self.obs_type!r}) needs the input feature(s) {missing}; "
                f"the dataset/env provides {sorted(inputs)}. {hint}"
            )
        wrong = [key for key, kind in required.items() if kind is not None and inputs[key].type is not kind]
        if wrong:
            raise ValueError(f"Feature(s) {wrong} must be images (VISUAL).")
        self.input_features = {key: inputs[key] for key in inputs if key in required}
        if self.action_feature is None:
            raise ValueError(f"{type(self).__name__} needs an `{ACTION}` output feature.")
        if self.action_feature.shape[0] < 2:
            raise ValueError(
                f"`{ACTION}` must hold positions plus a gripper command. "
                f"Got shape {self.action_feature.shape}."
            )

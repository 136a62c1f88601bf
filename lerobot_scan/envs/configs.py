"""LeRobot env config ``scan``: the gym_scan compound tasks, one vector env per environment of a split, and
the env processor that encodes metric depth like the datasets do."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.processor import ObservationProcessorStep, PolicyProcessorPipeline, ProcessorStepRegistry
from lerobot.processor.pipeline import PipelineFeatureType
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE, OBS_STR

DEPTH_IN = f"{OBS_STR}.depth"
DEPTH_OUT = f"{OBS_IMAGES}.depth"


@ProcessorStepRegistry.register(name="scan_depth_encoder")
@dataclass
class ScanDepthEncoderStep(ObservationProcessorStep):
    """``observation.depth`` (B, H, W, 1) float metres -> ``observation.images.depth`` (B, 3, H, W) in [0, 1],
    with :func:`gym_scan.depth.encode_depth`, the 8-bit encoding of the datasets, so train and eval frames
    agree.
    """

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        if DEPTH_IN not in observation:
            return observation
        from gym_scan.depth import encode_depth

        observation = dict(observation)
        depth = observation.pop(DEPTH_IN)
        batch = depth.cpu().numpy()
        grey = np.stack([encode_depth(d) for d in batch.reshape(-1, *batch.shape[-3:])])  # (B, H, W, 3)
        observation[DEPTH_OUT] = torch.from_numpy(grey).permute(0, 3, 1, 2).float().div(255).to(depth.device)
        return observation

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        obs = features.get(PipelineFeatureType.OBSERVATION, {})
        if DEPTH_IN in obs:
            h, w, _ = obs.pop(DEPTH_IN).shape
            obs[DEPTH_OUT] = PolicyFeature(type=FeatureType.VISUAL, shape=(3, h, w))
        return features


@EnvConfig.register_subclass("scan")
@dataclass
class ScanEnvConfig(EnvConfig):
    """The SCAN compound tasks of ``gym_scan`` for ``lerobot-eval`` and train-time evaluation.

    ``create_envs`` returns ``{task: {env_index: VectorEnv}}``, one vector env per environment of the split,
    so ``eval_info.json`` reports success per environment (the paper's mean ± std over environments,
    Algorithm 2). Every vector env has a fixed ``env_index`` and thus one ``task_description``: the policy
    conditions all its episodes on the same K demos.

    Args:
        task: gym id without the ``gym_scan/`` namespace: "ScanPickPlace-v0" or "ScanPickPlacePush-v0".
        split: "novel" (evaluation) or "base".
        robot: "panda" or "ur5e" (the agent).
        image_size: side of the observation images (must match the training data).
        obs_type: "pixels_agent_pos" (cameras + EE state, the paper), "state" (environment state + EE state,
            renders nothing: the state track) or "all".
        render_size: side of the frames of lerobot-eval's rollout videos (it renders 10 episodes per
            environment). At ``image_size`` (the default) a frame is the front camera's observation, reused
            at no cost; any other size renders the scene again at every step of those episodes.
        env_indices: environments of the split to build; None = all of them.
        max_episode_steps: time limit (100 in the paper, supp. Table 4).
        scenes: "pair" (default): trial seeds are keyed on each environment's bowl pair
            (:mod:`gym_scan.scenes`), so every pair of reverse environments meets its own scenes; "shared":
            trial i starts from the same scene in every environment (results before the pair keying).
        cube_rgba: paint the cube this colour (R, G, B, A in [0, 1]) instead of the split's: a diagnostic
            of how much a policy rests on the cube's look (`scan-fewshot-eval --cube-rgba`), not a meta-test.
        end_on_failure: end a trial, unsuccessful, once the cube rests in the distractor bowl or fell off the
            table (``ScanEnv(end_on_failure=True)``); `scan-fewshot-eval` sets it unless ``--full-episodes``.
    """

    task: str = "ScanPickPlace-v0"
    split: str = "novel"
    robot: str = "panda"
    image_size: int = 64
    obs_type: str = "pixels_agent_pos"
    render_size: int = 64
    env_indices: list[int] | None = None
    max_episode_steps: int = 100
    fps: int = 10
    scenes: str = "pair"
    cube_rgba: list[float] | None = None
    end_on_failure: bool = False
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "pixels/front": f"{OBS_IMAGES}.front",
            "pixels/crop": f"{OBS_IMAGES}.crop",
            "depth": DEPTH_OUT,
            "environment_state": OBS_ENV_STATE,
        }
    )

    def __post_init__(self):
        if self.split not in ("base", "novel"):
            raise ValueError(f"`split` must be 'base' or 'novel'. Got {self.split!r}.")
        if self.robot not in ("panda", "ur5e"):
            raise ValueError(f"`robot` must be 'panda' or 'ur5e'. Got {self.robot!r}.")
        from gym_scan.scenes import check_scene_mode

        check_scene_mode(self.scenes)
        from gym_scan import ENV_IDS
        from gym_scan.env import OBS_TYPES
        from gym_scan.state import environment_state_names
        from gym_scan.tasks import get_task

        if self.obs_type not in OBS_TYPES:
            raise ValueError(f"`obs_type` must be one of {list(OBS_TYPES)}. Got {self.obs_type!r}.")
        s = self.image_size
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(4,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(4,)),
        }
        if self.obs_type != "state":
            self.features |= {
                "pixels/front": PolicyFeature(type=FeatureType.VISUAL, shape=(s, s, 3)),
                "pixels/crop": PolicyFeature(type=FeatureType.VISUAL, shape=(s, s, 3)),
                "depth": PolicyFeature(type=FeatureType.VISUAL, shape=(s, s, 3)),
            }
        if self.obs_type != "pixels_agent_pos":
            if self.task not in ENV_IDS:
                raise ValueError(f"`task` must be one of {list(ENV_IDS)}. Got {self.task!r}.")
            dim = len(environment_state_names(get_task(ENV_IDS[self.task]).with_cup))
            self.features["environment_state"] = PolicyFeature(type=FeatureType.ENV, shape=(dim,))

    @property
    def gym_kwargs(self) -> dict:
        return {
            "split": self.split,
            "robot": self.robot,
            "image_size": self.image_size,
            "obs_type": self.obs_type,
            "render_mode": "rgb_array",
            "render_size": self.render_size,
            "max_episode_steps": self.max_episode_steps,
            "end_on_failure": self.end_on_failure,
        } | ({"cube_rgba": self.cube_rgba} if self.cube_rgba is not None else {})

    def create_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """{task: {env_index: VectorEnv of n_envs copies of that environment}}."""
        from lerobot.envs.utils import FreezeAfterEpisodeEnd

        import gym_scan  # noqa: F401  (registers the ids)
        from gym_scan.bowls import ENVIRONMENTS
        from gym_scan.scenes import PairSceneSeeds

        n_available = len(ENVIRONMENTS[self.split])
        indices = list(range(n_available)) if self.env_indices is None else list(self.env_indices)
        bad = [i for i in indices if not 0 <= i < n_available]
        if bad:
            raise ValueError(f"`env_indices` {bad} out of range: the {self.split} split has {n_available}.")
        env_cls = gym.vector.AsyncVectorEnv if (use_async_envs and n_envs > 1) else gym.vector.SyncVectorEnv
        extra = {"context": "forkserver"} if env_cls is gym.vector.AsyncVectorEnv else {}

        def make_vec(index: int) -> gym.vector.VectorEnv:
            def make_one() -> gym.Env:
                # "module:id" makes gymnasium import gym_scan first, also inside async worker processes.
                env_id = f"{self.package_name}:{self.gym_id}"
                env = gym.make(env_id, disable_env_checker=True, env_index=index, **self.gym_kwargs)
                env = PairSceneSeeds(env) if self.scenes == "pair" else env
                # rollout() steps a batch until its slowest trial ends: LeRobot's wrapper replays an ended
                # trial's last step instead of simulating and rendering a discarded autoreset episode.
                return FreezeAfterEpisodeEnd(env)

            return env_cls([make_one] * n_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, **extra)

        return {self.task: {index: make_vec(index) for index in indices}}

    def get_env_processors(self):
        return PolicyProcessorPipeline(steps=[ScanDepthEncoderStep()]), PolicyProcessorPipeline(steps=[])

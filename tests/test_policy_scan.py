"""SCAN on a small multi-task LeRobotDataset made here (random images, not by gym_scan): training steps,
overfitting, demo handling, select_action, checkpoints and the errors a user can hit."""

import copy
import math

import numpy as np
import pytest
import torch
from lerobot.utils.constants import ACTION, OBS_STATE
from safetensors.torch import load_file, save_file

from lerobot_scan.envs import ScanDepthEncoderStep, ScanEnvConfig
from lerobot_scan.policies.common.demos import DemoBank
from lerobot_scan.policies.metabc.configuration_metabc import MetaBCConfig
from lerobot_scan.policies.scan.configuration_scan import ScanConfig
from lerobot_scan.policies.scan.modeling_scan import ScanPolicy
from lerobot_scan.synthetic import CROP_KEY, DEPTH_KEY, RGB_KEY, make_synthetic_dataset
from lerobot_scan.training import make_training_setup

REPO = "local/scan_synthetic"


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "synthetic"
    make_synthetic_dataset(root, n_tasks=3, episodes_per_task=3, episode_length=10, image_size=16)
    return root


def small_config(**overrides) -> ScanConfig:
    kwargs = dict(device="cpu", push_to_hub=False, image_size=16, max_demo_frames=6, n_demos=2, dropout=0.0,
                  train_window=4)  # fmt: skip
    return ScanConfig(**{**kwargs, **overrides})


@pytest.fixture(scope="module")
def setup(dataset_root):
    return make_training_setup(small_config(), REPO, dataset_root, batch_size=6)


def single_step_obs(batch: dict, rows: int = 2) -> dict:
    obs = {k: v[:rows, 0] for k, v in batch.items() if k.startswith("observation.") and "_is_pad" not in k}
    return {**obs, "task": list(batch["task"][:rows])}


def test_training_steps_on_a_foreign_dataset(setup, dataset_root):
    policy = setup.policy
    assert policy.config.demo_root == str(dataset_root) and policy.config.fps == 10
    assert policy._exclude_own_episode
    optim = torch.optim.Adam(policy.get_optim_params(), lr=policy.config.lr)
    policy.train()
    batches = setup.batches()
    for _ in range(3):
        batch = next(batches)
        assert batch[RGB_KEY].shape == (6, 5, 3, 16, 16) and batch[ACTION].shape == (6, 4, 4)  # windows
        loss, info = policy.forward(batch)
        optim.zero_grad()
        loss.backward()
        optim.step()
        assert math.isfinite(loss.item())
        assert set(info) == {"l_pos_act", "l_pos_inv", "l_g_act", "l_g_inv", "tasks"}  # tasks: demo draws
        assert all(isinstance(v, float) for v in info.values())
        assert info["tasks"] == len(set(batch["task"]))


def test_table5_ablations_train_without_their_modules(setup, dataset_root):
    """`inverse_model=False` and `visual_self_attention=False` (supplementary Table 5) build neither module,
    and a training step runs and learns through what is left."""
    from lerobot_scan.policies.common.visual import ChannelSelfAttention2d

    cfg = small_config(inverse_model=False, visual_self_attention=False)
    ablated = make_training_setup(cfg, REPO, dataset_root, batch_size=6)
    policy = ablated.policy
    assert policy.actor.inverse_model is None
    assert not any(isinstance(m, ChannelSelfAttention2d) for m in policy.modules())
    assert any(isinstance(m, ChannelSelfAttention2d) for m in setup.policy.modules())  # the default
    policy.train()
    loss, info = policy.forward(next(ablated.batches()))
    loss.backward()
    assert set(info) == {"l_pos_act", "l_g_act", "tasks"} and math.isfinite(loss.item())
    assert all(p.grad is not None for p in policy.visual_rgbd.parameters())
    with pytest.raises(ValueError, match="visual_self_attention"):
        ScanConfig(obs_type="state", visual_self_attention=False)


def test_demo_frames_without_gradient_cut_only_the_visual_heads_demo_path(setup):
    """`demo_grad=False`: the same loss and the same gradient of the demo module (it still trains on the demo
    embeddings), while the visual head's gradient loses the demo frames' part."""
    batch = next(setup.batches())
    grads = {}
    for demo_grad in (True, False):
        policy = copy.deepcopy(setup.policy)  # the same weights and demo-draw state
        policy.config.demo_grad = demo_grad
        policy.train()
        torch.manual_seed(0)
        loss, _ = policy.forward(batch)
        loss.backward()
        grads[demo_grad] = (
            loss.item(),
            {n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None},
        )
    (loss_on, on), (loss_off, off) = grads[True], grads[False]
    assert loss_on == loss_off and on.keys() == off.keys()
    demo = [n for n in on if n.startswith("demo_module.")]
    head = [n for n in on if n.startswith("visual_rgbd.")]
    assert demo and head
    assert all(torch.equal(on[n], off[n]) for n in demo)
    assert not all(torch.allclose(on[n], off[n]) for n in head)
    with pytest.raises(ValueError, match="demo_grad"):
        MetaBCConfig(demo_grad=False)


def test_overfits_one_batch(dataset_root):
    torch.manual_seed(0)
    setup = make_training_setup(small_config(random_shift=0), REPO, dataset_root, batch_size=8)
    policy, batch = setup.policy, next(setup.batches())
    policy.train()
    optim = torch.optim.Adam(policy.get_optim_params(), lr=1e-3)
    losses = []
    for _ in range(100):
        loss, _ = policy.forward(batch)
        optim.zero_grad()
        loss.backward()
        optim.step()
        losses.append(loss.item())
    first, last = sum(losses[:10]) / 10, sum(losses[-10:]) / 10
    assert last < first - 2.0, f"loss {first:.2f} -> {last:.2f}"


def test_demo_bank_groups_by_task_and_excludes(dataset_root):
    bank = DemoBank(REPO, dataset_root, RGB_KEY, DEPTH_KEY, max_frames=6)
    assert len(bank.tasks) == 3
    episodes = bank.episodes_of("synthetic task 1")
    assert len(episodes) == 3
    draw = bank.sample("synthetic task 1", k=5, rng=np.random.default_rng(0), exclude=[episodes[0]])
    assert sorted(draw) == sorted(episodes[1:])  # fewer than K remain: all of them
    frames = bank.frames(episodes[0])
    assert frames.dtype == torch.uint8 and frames.shape[1:] == (4, 16, 16) and frames.shape[0] == 6
    assert bank.frames(episodes[0]) is frames  # cached
    assert bank.preload() == 9 and len(bank._frames) == 9  # every episode of the 3 tasks, once
    assert bank.frames(episodes[0]) is frames
    assert bank.eval_demos("synthetic task 1", 2, seed=0) == bank.eval_demos("synthetic task 1", 2, seed=0)
    with pytest.raises(ValueError, match="synthetic task 0"):
        bank.episodes_of("stack the blue cube")


def test_select_action_caches_demos_and_counts_steps(setup):
    policy = setup.policy
    policy.eval()
    policy.reset()
    obs = single_step_obs(next(setup.batches()))
    first = policy.select_action(obs)
    assert first.shape == (2, 4) and set(first[:, -1].tolist()) <= {-1.0, 1.0}
    assert policy._step.tolist() == [1, 1]
    assert set(policy._encoded_cache) == set(obs["task"])
    extras = next(iter(policy.last_extras.values()))
    assert torch.allclose(extras["attention"].sum(-1), torch.ones_like(extras["attention"][..., 0]))
    policy.select_action(obs)
    assert policy._step.tolist() == [2, 2]
    policy.reset()
    assert torch.equal(policy.select_action(obs), first)  # same demos, step 0 again


def test_training_step_drops_cached_demo_encodings(setup):
    policy = setup.policy
    batch = next(setup.batches())
    policy.eval().select_action(single_step_obs(batch))
    assert policy._encoded_cache
    policy.train().forward(batch)  # weights are about to change
    assert not policy._encoded_cache


def test_set_demonstrations_overrides_the_dataset(setup):
    policy = setup.policy.eval()
    obs = single_step_obs(next(setup.batches()), rows=1)
    task = obs["task"][0]
    policy.reset()
    policy.select_action(obs)
    from_dataset = policy.last_extras[task]["contexts"].clone()
    demo = {RGB_KEY: torch.rand(9, 3, 16, 16), DEPTH_KEY: torch.rand(9, 3, 16, 16)}
    policy.set_demonstrations(task, [demo])
    policy.reset()
    policy.select_action(obs)
    contexts = policy.last_extras[task]["contexts"]
    assert contexts.shape[1] == 1 and not torch.allclose(contexts, from_dataset[:, :1])
    with pytest.raises(ValueError, match=DEPTH_KEY):
        policy.set_demonstrations(task, [{RGB_KEY: torch.rand(4, 3, 16, 16)}])
    del policy._user_demos[task]
    policy._encoded_cache.clear()


def test_unknown_task_is_a_clear_error(setup):
    obs = single_step_obs(next(setup.batches()), rows=1)
    with pytest.raises(ValueError, match="has no demonstrations.*synthetic task"):
        setup.policy.select_action({**obs, "task": ["pour the tea"]})


def test_save_and_load_round_trip(setup, tmp_path):
    policy = setup.policy.eval()
    policy.save_pretrained(tmp_path)
    loaded = ScanPolicy.from_pretrained(tmp_path)
    own, other = policy.state_dict(), loaded.state_dict()
    assert own.keys() == other.keys() and all(torch.equal(own[k], other[k]) for k in own)
    assert loaded.config.demo_root == policy.config.demo_root and not loaded._exclude_own_episode
    obs = single_step_obs(next(setup.batches()))
    policy.reset()
    loaded.reset()
    assert torch.equal(policy.select_action(obs), loaded.select_action(obs))


def test_mismatched_weights_are_an_error(setup, tmp_path):
    setup.policy.save_pretrained(tmp_path)
    config = ScanPolicy.from_pretrained(tmp_path).config
    config.lstm_hidden_dim = 32
    with pytest.raises(ValueError, match="shape mismatches"):
        ScanPolicy.from_pretrained(tmp_path, config=config)
    weights = load_file(tmp_path / "model.safetensors")
    weights.pop("actor.action_head.log_sigma")
    save_file(weights, tmp_path / "model.safetensors")
    with pytest.raises(ValueError, match="missing.*log_sigma"):
        ScanPolicy.from_pretrained(tmp_path)


def test_missing_features_are_named(tmp_path):
    make_synthetic_dataset(tmp_path / "nocrop", n_tasks=1, episodes_per_task=2, episode_length=4,
                           image_size=16, with_crop=False)  # fmt: skip
    with pytest.raises(ValueError, match=CROP_KEY):
        make_training_setup(small_config(), REPO, tmp_path / "nocrop")
    make_synthetic_dataset(tmp_path / "rgb", n_tasks=2, episodes_per_task=2, episode_length=4,
                           image_size=16, with_depth=False)  # fmt: skip
    with pytest.raises(ValueError, match=DEPTH_KEY):
        make_training_setup(small_config(), REPO, tmp_path / "rgb")
    # RGB-only data trains with depth_key=None.
    setup = make_training_setup(small_config(depth_key=None), REPO, tmp_path / "rgb", batch_size=4)
    loss, _ = setup.policy.forward(next(setup.batches()))
    assert math.isfinite(loss.item())
    with pytest.raises(ValueError, match=r"lacks the feature\(s\) \[.observation.images.depth.\]"):
        DemoBank(REPO, tmp_path / "rgb", RGB_KEY, DEPTH_KEY, max_frames=4)


def test_config_validation():
    with pytest.raises(ValueError, match="`preset`"):
        ScanConfig(device="cpu", preset="gpu")
    with pytest.raises(ValueError, match="`n_demos`"):
        ScanConfig(device="cpu", n_demos=0)
    paper = ScanConfig(device="cpu", preset="paper")
    assert (paper.trunk, paper.image_size, paper.max_demo_frames) == ("sa_resnet18", 128, 100)


def test_env_depth_step_matches_dataset_encoding():
    from gym_scan.depth import encode_depth

    depth = torch.rand(2, 8, 8, 1) * 2.0
    out = ScanDepthEncoderStep().observation({"observation.depth": depth, OBS_STATE: torch.zeros(2, 4)})
    assert "observation.depth" not in out and out[DEPTH_KEY].shape == (2, 3, 8, 8)
    expected = torch.from_numpy(encode_depth(depth[1].numpy())).permute(2, 0, 1).float() / 255
    assert torch.equal(out[DEPTH_KEY][1], expected)


def test_env_config_features_map_to_policy_keys():
    from lerobot.envs.utils import env_to_policy_features

    features = env_to_policy_features(ScanEnvConfig(image_size=32))
    assert {RGB_KEY, CROP_KEY, DEPTH_KEY, OBS_STATE, ACTION} <= set(features)
    assert features[RGB_KEY].shape == (3, 32, 32)


def test_paper_preset_trains_a_step(dataset_root):
    cfg = small_config(preset="paper", image_size=32, max_demo_frames=4, n_demos=1)
    setup = make_training_setup(cfg, REPO, dataset_root, batch_size=2)
    assert type(setup.policy.visual_rgbd.rgb_trunk).__name__ == "SAResNet18"
    loss, _ = setup.policy.forward(next(setup.batches()))
    loss.backward()
    assert math.isfinite(loss.item())

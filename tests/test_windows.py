"""Training on playout windows (Algorithm 1): a sample is W consecutive states of one episode whose states
share one draw of K demos. The window loss must be exactly the per-state loss averaged over real states,
padding past an episode's end must count for nothing, and a window's own episode is never its demo."""

from __future__ import annotations

from typing import Any

import pytest
import test_policy_scan as scan_tests
import torch
from lerobot.utils.constants import ACTION
from torch.utils.data import default_collate

import lerobot_scan.policies.common.policy as policy_module
from lerobot_scan.policies.common.visual import random_channel_gain, random_shift
from lerobot_scan.synthetic import RGB_KEY
from lerobot_scan.training import TrainingSetup, make_training_setup

dataset_root = scan_tests.dataset_root
W = 4


def _setup(root, **overrides: Any) -> TrainingSetup:
    cfg = scan_tests.small_config(train_window=W, random_shift=0, **overrides)
    return make_training_setup(cfg, scan_tests.REPO, root, batch_size=4)


def _batch(setup: TrainingSetup, rows: list[int]) -> dict[str, Any]:
    """Preprocessed batch of the windows starting at dataset rows ``rows``."""
    return setup.preprocessor(default_collate([setup.dataset[i] for i in rows]))


def _near_ends(setup: TrainingSetup) -> list[int]:
    """Window starts: one mid-episode, two that run past their episode's end, one at an episode's start."""
    eps = setup.dataset.meta.episodes
    end0, end1 = int(eps[0]["dataset_to_index"]), int(eps[1]["dataset_to_index"])
    return [2, end0 - 2, end1 - 1, end1]


def _fixed_draws(setup: TrainingSetup, monkeypatch) -> None:
    """The same K + 1 demos of each task for every call, so a window and its states see one draw."""
    bank = setup.policy.demo_bank
    draws = {task: bank.episodes_of(task)[: setup.policy.config.n_demos + 1] for task in bank.tasks}
    monkeypatch.setattr(bank, "sample", lambda task, k, rng, exclude=(): list(draws[task]))


def _state_batch(batch: dict[str, Any], i: int, fps: int) -> dict[str, Any]:
    """The single-state batch (frames t+i, t+i+1; action t+i) cut out of a window batch."""
    out = {}
    for key, value in batch.items():
        if key.startswith("observation.") and torch.is_tensor(value) and value.ndim >= 2:
            out[key] = value[:, i : i + 2]
        elif key.startswith(ACTION):
            out[key] = value[:, i : i + 1]
        else:
            out[key] = value
    out["timestamp"] = batch["timestamp"] + i / fps
    return out


def _fixed_draw_batch(root, monkeypatch) -> tuple[Any, dict[str, Any]]:
    """An eval-mode SCAN (no dropout, no shift) with fixed demo draws and a batch of windows with padding."""
    torch.manual_seed(0)
    setup = _setup(root)
    _fixed_draws(setup, monkeypatch)
    setup.policy.eval()
    return setup.policy, _batch(setup, _near_ends(setup))


def _row(value: Any, row: int) -> Any:
    return value[row : row + 1] if torch.is_tensor(value) or isinstance(value, list) else value


def test_window_loss_is_the_mean_of_its_states_losses(dataset_root, monkeypatch):
    policy, batch = _fixed_draw_batch(dataset_root, monkeypatch)  # both passes see the same network
    _, window = policy.forward(batch)
    policy.config.train_window = 1
    act_real = ~batch[f"{ACTION}_is_pad"]  # (B, W)
    inv_real = act_real & ~batch[f"{RGB_KEY}_is_pad"][:, 1:]
    per_state = {name: torch.zeros(act_real.shape) for name in window}
    for i in range(W):
        single = _state_batch(batch, i, policy.config.fps)
        for row in range(act_real.shape[0]):  # one state at a time: the masked means are per-state values
            _, terms = policy.forward({k: _row(v, row) for k, v in single.items()})
            for name, value in terms.items():
                per_state[name][row, i] = value
    assert act_real.sum() < act_real.numel() and inv_real.sum() < act_real.sum()  # padding is exercised
    for name, value in window.items():
        real = inv_real if name.endswith("_inv") else act_real
        expected = per_state[name][real].mean().item()
        assert value == pytest.approx(expected, rel=1e-4, abs=1e-5), name


def test_padded_states_and_pairs_count_for_nothing(dataset_root, monkeypatch):
    policy, batch = _fixed_draw_batch(dataset_root, monkeypatch)
    reference, _ = policy.forward(batch)
    garbage = {k: v.clone() if torch.is_tensor(v) else v for k, v in batch.items()}
    frame_pad = batch[f"{RGB_KEY}_is_pad"]
    for key in [k for k in batch if k.startswith("observation.") and not k.endswith("_is_pad")]:
        garbage[key][frame_pad] = torch.rand_like(garbage[key][frame_pad])
    garbage[ACTION][batch[f"{ACTION}_is_pad"]] = 5.0
    changed, _ = policy.forward(garbage)
    assert frame_pad.any()
    torch.testing.assert_close(changed, reference)


def test_states_share_their_window_draw_never_their_own_episode(dataset_root, monkeypatch):
    torch.manual_seed(0)
    setup = _setup(dataset_root)
    policy = setup.policy
    seen = []

    def spy(draws, tasks, episodes, k):
        result = assign(draws, tasks, episodes, k)
        seen.append((result, list(episodes)))
        return result

    assign = policy_module.assign_demos
    monkeypatch.setattr(policy_module, "assign_demos", spy)
    batches = setup.batches()
    policy.train()
    for _ in range(3):
        batch = next(batches)
        assert batch[RGB_KEY].shape[1] == W + 1 and batch[ACTION].shape[1] == W
        policy.forward(batch)
    for (unique, demo_index, demo_mask), episodes in seen:
        assert len(episodes) == 4 * W
        for row, own in enumerate(episodes):
            demos = {unique[j] for j in demo_index[row][demo_mask[row]].tolist()}
            assert own not in demos and len(demos) == policy.config.n_demos
        windows = demo_index.view(4, W, -1)
        assert (windows == windows[:, :1]).all()  # one draw per window


def test_each_state_gets_its_own_step(dataset_root):
    setup = _setup(dataset_root)
    rows = _near_ends(setup)
    batch = _batch(setup, rows)
    states = setup.policy._playout_states(batch)
    frame_index = setup.dataset.hf_dataset["frame_index"]
    real = states.act_mask.view(len(rows), W)
    for b, start in enumerate(rows):
        for i in range(W):
            if real[b, i]:
                assert states.step.view(len(rows), W)[b, i].item() == int(frame_index[start + i])


def test_random_shift_moves_whole_images_by_at_most_pad():
    x = torch.arange(2 * 2 * 6 * 6, dtype=torch.float32).view(2, 2, 6, 6)
    g = torch.Generator().manual_seed(0)
    out = random_shift(x, 2, generator=g)
    assert out.shape == x.shape
    for n in range(2):
        matches = [
            (dy, dx)
            for dy in range(-2, 3)
            for dx in range(-2, 3)
            if torch.equal(
                out[n, :, 2:4, 2:4], x[n, :, 2 + dy : 4 + dy, 2 + dx : 4 + dx]
            )  # the centre is never clamped
        ]
        assert len(matches) == 1  # one shift, shared by both channels
    assert torch.equal(random_shift(x, 0), x)


def test_gripper_changes_get_their_weight(dataset_root):
    setup = _setup(dataset_root, gripper_change_weight=5.0)
    rows = _near_ends(setup)
    states = setup.policy._playout_states(_batch(setup, rows))
    is_open = (states.action[:, -1] > 0).view(len(rows), W)
    weight = states.gripper_weight.view(len(rows), W)
    real = states.act_mask.view(len(rows), W)
    expected = real.float()
    expected[:, 1:][(is_open[:, 1:] != is_open[:, :-1]) & real[:, 1:]] = 5.0
    torch.testing.assert_close(weight, expected)
    assert set(weight.unique().tolist()) <= {0.0, 1.0, 5.0}


def test_crop_colour_jitter_scales_each_crop_channel_and_leaves_the_front_camera(dataset_root):
    """random_channel_gain: one gain per image and channel in [1 - j, 1 + j], clamped to [0, 1]; in training
    the policy applies it to the crop camera's playout frames only (the front camera finds the bowl)."""
    x = torch.full((4, 3, 5, 5), 0.5)
    out = random_channel_gain(x, 0.8, generator=torch.Generator().manual_seed(0))
    gains = out[:, :, 0, 0] / 0.5
    assert torch.equal(out, gains[:, :, None, None].expand_as(out) * 0.5)  # uniform within a channel
    assert ((gains >= 0.2) & (gains <= 1.8)).all() and gains.unique().numel() == 12
    assert random_channel_gain(torch.ones(2, 3, 4, 4), 0.8).max() <= 1
    assert torch.equal(random_channel_gain(x, 0.0), x)
    with pytest.raises(ValueError, match="crop_colour_jitter"):
        scan_tests.small_config(crop_colour_jitter=1.0)

    setup = _setup(dataset_root, crop_colour_jitter=0.5)
    batch, flat = _batch(setup, [2, 5]), (lambda t: t.flatten(0, 1))
    with torch.no_grad():
        plain_p, plain_crp = setup.policy._encode_playout(batch, flat, augment=False)
        jitter_p, jitter_crp = setup.policy._encode_playout(batch, flat, augment=True)
    assert torch.equal(jitter_p, plain_p) and not torch.allclose(jitter_crp, plain_crp)

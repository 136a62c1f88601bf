"""Unit tests of the shared SCAN layers: visual heads, ActorNet and its losses, stage conscious attention,
demo subsampling. No dataset needed."""

import math

import numpy as np
import pytest
import torch

from lerobot_scan.policies.common.actor import (
    ActorNet,
    HeadOutput,
    actor_losses,
    gripper_nll,
    position_nll,
    sinusoidal_positional_encoding,
)
from lerobot_scan.policies.common.demos import assign_demos, eval_rng, stack_demos, subsample_indices
from lerobot_scan.policies.common.visual import ChannelSelfAttention2d, SAResNet18, SmallSATrunk, VisualHead
from lerobot_scan.policies.scan.modeling_scan import StageConsciousAttention


def test_channel_self_attention_starts_as_identity_and_keeps_shape():
    torch.manual_seed(0)
    sa = ChannelSelfAttention2d(8)
    x = torch.randn(2, 8, 5, 6)
    assert torch.equal(sa(x), x)  # gamma = 0 at init (SAGAN)
    with torch.no_grad():
        sa.gamma.fill_(1.0)
    y = sa(x)
    assert y.shape == x.shape and not torch.allclose(y, x)
    assert sa.query.out_channels == sa.key.out_channels == 8  # query/key keep the channel count


@pytest.mark.parametrize("trunk_cls, out_dim", [(SmallSATrunk, 64), (SAResNet18, 512)])
def test_trunk_shapes(trunk_cls, out_dim):
    for channels in (3, 1):
        assert trunk_cls(channels)(torch.rand(2, channels, 32, 32)).shape == (2, out_dim)


def test_visual_head_rgbd_and_rgb_only():
    rgbd = VisualHead("small", use_depth=True, embed_dim=128, dropout=0.5, image_size=32)
    rgb = VisualHead("small", use_depth=False, embed_dim=128, dropout=0.5, image_size=32)
    frames, depth = torch.rand(3, 3, 48, 48), torch.rand(3, 1, 48, 48)  # resized to 32
    assert rgbd(frames, depth).shape == rgb(frames).shape == (3, 128)
    with pytest.raises(ValueError, match="depth"):
        rgbd(frames)


def test_positional_encoding():
    pe = sinusoidal_positional_encoding(100, 7)
    assert pe.shape == (100, 7)
    assert torch.allclose(pe[0, 0::2], torch.zeros(4)) and torch.allclose(pe[0, 1::2], torch.ones(3))
    assert torch.allclose(pe[5, 0], torch.tensor(math.sin(5.0)))


def _head(mean, log_sigma, logits):
    return HeadOutput(torch.tensor(mean), torch.tensor(log_sigma), torch.tensor(logits))


def test_position_nll_matches_hand_computation():
    out = _head([[0.2, -0.1], [0.0, 0.0]], [math.log(0.5), 0.0], [[0.0, 0.0], [0.0, 0.0]])
    target = torch.tensor([[0.6, 0.3], [5.0, 5.0]])
    mask = torch.tensor([True, False])  # the second sample must not count
    half_log_2pi = 0.5 * math.log(2 * math.pi)
    x = half_log_2pi + math.log(0.5) + 0.4**2 / (2 * 0.25)
    y = half_log_2pi + 0.0 + 0.4**2 / 2
    assert position_nll(out, target, mask).item() == pytest.approx(x + y, rel=1e-6)


def test_gripper_nll_matches_hand_computation():
    out = _head([[0.0], [0.0]], [0.0], [[0.0, math.log(3.0)], [1.0, 0.0]])
    is_open = torch.tensor([True, False])
    p_open = [0.75, 1 / (1 + math.e)]  # softmax index 1
    expected = -(math.log(p_open[0]) + math.log(1 - p_open[1])) / 2
    assert gripper_nll(out, is_open, torch.tensor([True, True])).item() == pytest.approx(expected, rel=1e-6)


def test_total_loss_weights_and_masks():
    torch.manual_seed(0)
    actor = ActorNet(8, 4, 6, 4, (16,), max_len=10)
    emb = torch.randn(5, 8)
    step = torch.arange(5) * 10  # t >= max_len uses the last row
    out_act = actor.act(emb, emb, torch.randn(5, 4), torch.randn(5, 6), step)
    out_inv = actor.inverse(emb, emb, emb, emb)
    action = torch.rand(5, 4) * 2 - 1
    act_mask, inv_mask = torch.ones(5, dtype=torch.bool), torch.tensor([1, 1, 1, 0, 0], dtype=torch.bool)
    total, terms = actor_losses(out_act, out_inv, action, act_mask, inv_mask, lambda_pos=2.0, lambda_g=0.5)
    expected = 2.0 * (terms["l_pos_act"] + terms["l_pos_inv"]) + 0.5 * (terms["l_g_act"] + terms["l_g_inv"])
    assert total.item() == pytest.approx(expected, rel=1e-5)
    first3 = HeadOutput(out_inv.mean[:3], out_inv.log_sigma, out_inv.gripper_logits[:3])
    inv_first3 = position_nll(first3, action[:3, :3], torch.ones(3, dtype=torch.bool)).item()
    assert terms["l_pos_inv"] == pytest.approx(inv_first3, rel=1e-5)
    assert out_act.mean.abs().max() <= 1.0  # Tanh


def test_without_an_inverse_model_its_losses_are_left_out():
    """Supplementary Table 5's ablation: no inverse model is built and L_total is the action head's alone."""
    torch.manual_seed(0)
    actor = ActorNet(8, 4, 6, 4, (16,), max_len=10, inverse_model=False)
    assert actor.inverse_model is None
    with pytest.raises(RuntimeError, match="without an inverse model"):
        actor.inverse(*[torch.randn(2, 8)] * 4)
    emb, action, mask = torch.randn(5, 8), torch.rand(5, 4) * 2 - 1, torch.ones(5, dtype=torch.bool)
    out_act = actor.act(emb, emb, torch.randn(5, 4), torch.randn(5, 6), torch.arange(5))
    total, terms = actor_losses(out_act, None, action, mask, mask, lambda_pos=2.0, lambda_g=0.5)
    assert set(terms) == {"l_pos_act", "l_g_act"}
    assert total.item() == pytest.approx(2.0 * terms["l_pos_act"] + 0.5 * terms["l_g_act"], rel=1e-6)


def test_head_output_to_action_is_plus_minus_one_gripper():
    out = _head([[0.1, 0.2, 0.3], [0.0, 0.0, 0.0]], [0.0, 0.0, 0.0], [[0.0, 2.0], [2.0, 0.0]])
    expected = torch.tensor([[0.1, 0.2, 0.3, 1.0], [0.0, 0.0, 0.0, -1.0]])
    assert torch.allclose(out.to_action(), expected)


def test_stage_conscious_attention_ignores_padding():
    torch.manual_seed(0)
    sca = StageConsciousAttention(embed_dim=8, lstm_hidden_dim=4).eval()
    demos = [torch.randn(5, 8), torch.randn(3, 8)]
    emb_p = torch.randn(2, 8)
    index, mask = torch.tensor([[0, 1], [1, 0]]), torch.ones(2, 2, dtype=torch.bool)
    padded, lengths = stack_demos(demos)
    garbage = padded.clone()
    garbage[1, 3:] = 1e3  # padded frames of demo 1 hold anything
    emb_a, extras = sca.task_embedding(emb_p, sca.encode_demos(padded, lengths), index, mask)
    emb_b, _ = sca.task_embedding(emb_p, sca.encode_demos(garbage, lengths), index, mask)
    assert torch.allclose(emb_a, emb_b)
    attn = extras["attention"]  # (B, K, L)
    assert attn.shape == (2, 2, 5)
    assert torch.allclose(attn.sum(-1), torch.ones(2, 2))
    assert torch.all(attn[0, 1, 3:] == 0) and torch.all(attn[1, 0, 3:] == 0)
    # Demo 1 alone, without padding, gives the same context.
    alone = sca.encode_demos(demos[1][None], torch.tensor([3]))
    _, extras_alone = sca.task_embedding(emb_p[:1], alone, torch.zeros(1, 1, dtype=torch.long), mask[:1, :1])
    assert torch.allclose(extras["contexts"][0, 1], extras_alone["contexts"][0, 0], atol=1e-6)


def test_task_embedding_averages_only_used_demos():
    torch.manual_seed(0)
    sca = StageConsciousAttention(embed_dim=8, lstm_hidden_dim=4)
    padded, lengths = stack_demos([torch.randn(4, 8), torch.randn(4, 8)])
    encoded = sca.encode_demos(padded, lengths)
    emb_p = torch.randn(1, 8)
    one, _ = sca.task_embedding(emb_p, encoded, torch.tensor([[0, 1]]), torch.tensor([[True, False]]))
    ref, _ = sca.task_embedding(emb_p, encoded, torch.tensor([[0]]), torch.tensor([[True]]))
    assert torch.allclose(one, ref)


def test_subsample_keeps_first_and_last():
    idx = subsample_indices(57, 20)
    assert len(idx) <= 20 and idx[0] == 0 and idx[-1] == 56 and np.all(np.diff(idx) > 0)
    assert subsample_indices(7, 20).tolist() == list(range(7))


def test_eval_rng_is_keyed_on_task_and_seed():
    a = eval_rng("put the red cube in the bowl", 3).integers(1 << 30, size=4)
    b = eval_rng("put the red cube in the bowl", 3).integers(1 << 30, size=4)
    c = eval_rng("put the red cube in the bowl", 4).integers(1 << 30, size=4)
    assert a.tolist() == b.tolist() != c.tolist()


def test_assign_demos_never_uses_the_own_episode():
    draws = {"a": [4, 1, 7], "b": [2, 5], "c": [9]}
    tasks, own = ["a", "a", "a", "b", "c"], [1, 4, 3, 5, 9]
    unique, index, mask = assign_demos(draws, tasks, own, k=2)
    rows = [[unique[i] for i, m in zip(ix, mk, strict=True) if m] for ix, mk in zip(index, mask, strict=True)]
    assert rows == [[4, 7], [1, 7], [4, 1], [2], [9]]  # fewer than K: fewer demos; none: the own one
    assert sorted(unique) == [1, 2, 4, 7, 9]
    _, index, mask = assign_demos({"a": [4, 1]}, ["a", "a"], [None, None], k=2)
    assert mask.all() and index.tolist() == [[0, 1], [0, 1]]


def test_keypoint_pooling_finds_the_peak_and_keeps_mean_checkpoints():
    from lerobot_scan.policies.common.visual import SpatialSoftmax

    x = torch.full((1, 2, 5, 5), -50.0)
    x[0, 0, 4, 0] = 50.0  # bottom left
    x[0, 1, 0, 4] = 50.0  # top right
    assert torch.allclose(SpatialSoftmax()(x), torch.tensor([[-1.0, 1.0, 1.0, -1.0]]), atol=1e-4)
    keypoints = VisualHead(
        "small", use_depth=False, embed_dim=16, dropout=0.0, image_size=32, pooling="keypoints"
    )
    assert keypoints(torch.rand(2, 3, 32, 32)).shape == (2, 16)
    # The paper's mean pooling adds no parameters: checkpoints written before the option still load.
    mean = VisualHead("small", use_depth=False, embed_dim=16, dropout=0.0, image_size=32)
    assert not any("keypoints" in name for name in mean.state_dict())


def test_multiscale_pooling_adds_fine_keypoints_of_the_quarter_resolution_map():
    from lerobot_scan.policies.common.visual import N_FINE_KEYPOINTS, SmallSATrunk

    trunk = SmallSATrunk(3, width=8, pooling="multiscale")
    mean = SmallSATrunk(3, width=8)
    assert trunk.out_dim == mean.out_dim + 2 * N_FINE_KEYPOINTS
    x = torch.rand(2, 3, 32, 32)
    out = trunk(x)
    assert out.shape == (2, trunk.out_dim)
    fine = trunk.stem[:4](x)
    assert fine.shape[-2:] == (8, 8)  # H/4: a 2-3 px object spans cells here, not a fraction of one
    torch.testing.assert_close(out[:, mean.out_dim :], trunk.fine(fine))
    # Same parameter names as the mean trunk plus the fine head: mean checkpoints are untouched.
    extra = set(trunk.state_dict()) - set(mean.state_dict())
    assert extra and all(name.startswith("fine.") for name in extra)

"""Tests of the baselines of the SCAN paper (AAAI 2022, "Compared Baselines"): BC, TaskEmb, TANet, meta-BC.

Unit tests of each demo module on random tensors, then every registered policy type end to end on the small
synthetic dataset of SCAN's tests (``test_policy_scan.dataset_root``): shapes, overfitting, save/load,
``lerobot-train``, and the behaviour that defines each baseline.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import test_policy_scan as scan_tests
import torch
from lerobot.configs import PreTrainedConfig
from lerobot.policies.factory import get_policy_class
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import nn
from torch.func import functional_call

import lerobot_scan
from lerobot_scan.policies.metabc.modeling_metabc import DAMLAdaptationLoss, MetaBCPolicy, adapt_parameters
from lerobot_scan.policies.scan.modeling_scan import StageConsciousAttention
from lerobot_scan.policies.tanet.modeling_tanet import TANetDemoModule
from lerobot_scan.policies.taskemb.modeling_taskemb import TaskEmbDemoModule, first_last_frames
from lerobot_scan.synthetic import DEPTH_KEY, RGB_KEY
from lerobot_scan.training import TrainingSetup, make_training_setup

lerobot_scan.register()  # every policy type, for LeRobot's factories

dataset_root = scan_tests.dataset_root  # SCAN's module-scoped synthetic dataset fixture, reused
single_step_obs = scan_tests.single_step_obs
REPO = scan_tests.REPO
D = 8
# Small everything (as SCAN's tests): 16 px frames, 2 demos of at most 6 frames, no dropout (deterministic
# overfitting and round trips).
SMALL = {"device": "cpu", "push_to_hub": False, "image_size": 16, "max_demo_frames": 6, "n_demos": 2,
         "dropout": 0.0, "embed_dim": 32, "actor_hidden_dims": (64,), "train_window": 4}  # fmt: skip
TYPES = {
    "bc": {},
    "taskemb": {},
    "tanet": {"hidden_dim": 32, "num_heads": 2},
    "metabc": {},
    "metabc_daml": {"algorithm": "daml"},
}


def _ones(index: torch.Tensor) -> torch.Tensor:
    return torch.ones_like(index, dtype=torch.bool)


def _demos(n: int = 4, max_len: int = 10, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    lengths = torch.randint(3, max_len + 1, (n,), generator=g)
    lengths[0] = max_len
    emb = torch.randn(n, max_len, D, generator=g)
    emb = emb * (torch.arange(max_len)[None, :, None] < lengths[:, None, None])  # zero padding
    return emb, lengths


def _prepend_pause(emb: torch.Tensor, lengths: torch.Tensor, i: int, shift: int) -> tuple[torch.Tensor, ...]:
    """Demo ``i`` starts with ``shift`` copies of its first frame (a pause), the rest is unchanged."""
    n, length, d = emb.shape
    out = torch.zeros(n, length + shift, d)
    out[:, :length] = emb
    out[i, : shift + length] = torch.cat([emb[i, :1].expand(shift, d), emb[i]], dim=0)
    new_lengths = lengths.clone()
    new_lengths[i] += shift
    return out, new_lengths


def _memoryless(lstm: nn.LSTM) -> None:
    """No recurrence and closed forget gates: the BiLSTM output at t depends on frame t only."""
    hidden = lstm.hidden_size
    with torch.no_grad():
        for name, p in lstm.named_parameters():
            if name.startswith("weight_hh"):
                p.zero_()
            elif name.startswith("bias_ih"):
                p[hidden : 2 * hidden] = -50.0  # gate order: input, forget, cell, output


# Demo modules on random tensors.


def test_taskemb_first_and_valid_last_frame() -> None:
    emb, lengths = _demos()
    summary = first_last_frames(emb, lengths)
    assert summary.shape == (4, 2 * D)
    for i in range(4):
        assert torch.equal(summary[i, :D], emb[i, 0])
        assert torch.equal(summary[i, D:], emb[i, lengths[i] - 1])
    with pytest.raises(ValueError, match="lengths"):
        first_last_frames(emb, torch.tensor([0, 3, 3, 3]))


def test_taskemb_ignores_middle_frames_and_padding() -> None:
    module = TaskEmbDemoModule(D)
    emb, lengths = _demos()
    index = torch.tensor([[0, 1], [2, 3], [0, 3]])
    mask = torch.tensor([[True, True], [True, True], [True, False]])
    task, _ = module.task_embedding(torch.randn(3, D), module.encode_demos(emb, lengths), index, mask)
    summary = first_last_frames(emb, lengths)
    torch.testing.assert_close(task[0], (summary[0] + summary[1]) / 2)
    torch.testing.assert_close(task[2], summary[0])  # unused slots are left out of the mean
    changed = emb.clone()
    for i in range(4):
        changed[i, 1 : lengths[i] - 1] = torch.randn(int(lengths[i]) - 2, D)  # middle frames
        changed[i, lengths[i] :] = 7.0  # padding after the end
    task2, _ = module.task_embedding(torch.randn(3, D), module.encode_demos(changed, lengths), index, mask)
    torch.testing.assert_close(task, task2)


def test_tanet_shapes_masks_and_grouping() -> None:
    torch.manual_seed(0)
    module = TANetDemoModule(D, hidden_dim=12, num_heads=2).eval()
    emb, lengths = _demos()
    encoded = module.encode_demos(emb, lengths)
    assert encoded[0].shape == (4, 10, 12)
    assert torch.all(encoded[0][1, lengths[1] :] == 0)
    index = torch.tensor([[1, 2], [1, 2], [3, 2]])
    task, extras = module.task_embedding(torch.randn(3, D), encoded, index, _ones(index))
    attn = extras["attention"]
    assert task.shape == (3, 12) and attn.shape == (3, 10)
    torch.testing.assert_close(attn.sum(-1), torch.ones(3))
    assert torch.all(attn[0, torch.maximum(lengths[1], lengths[2]) :] == 0)  # past every demo's end
    # Fusing the distinct demo sets once gives what fusing each sample on its own gives.
    fused_all, _ = module.fuse(encoded, index, _ones(index))
    for b in range(3):
        one = index[b : b + 1]
        torch.testing.assert_close(fused_all[b], module.fuse(encoded, one, _ones(one))[0][0])


def test_tanet_shorter_demo_stops_contributing() -> None:
    """After demo 1 ends, the fused sequence is what demo 0 alone gives (the mean runs over valid demos)."""
    torch.manual_seed(0)
    module = TANetDemoModule(D, hidden_dim=12, num_heads=2).eval()
    emb, _ = _demos()
    encoded = module.encode_demos(emb, torch.tensor([10, 4, 10, 10]))
    pair, alone = torch.tensor([[0, 1]]), torch.tensor([[0, 0]])
    fused_pair, valid = module.fuse(encoded, pair, _ones(pair))
    fused_alone, _ = module.fuse(encoded, alone, _ones(alone))
    torch.testing.assert_close(fused_pair[0, 4:], fused_alone[0, 4:])
    assert not torch.allclose(fused_pair[0, :4], fused_alone[0, :4])
    assert valid.all()


def test_misaligned_demo_changes_tanet_while_scan_attention_follows_the_shift() -> None:
    """Prepend a pause to one demo. TANet averages by absolute timestamp, so its fused sequence and task
    embedding change; SCAN attends to each demo separately, so its attention peak moves by the pause length
    (both with memoryless BiLSTMs, so that only the attention mechanisms are compared)."""
    torch.manual_seed(0)
    shift = 3
    emb, lengths = _demos(n=2)
    shifted, shifted_lengths = _prepend_pause(emb, lengths, i=1, shift=shift)
    index = torch.tensor([[0, 1]])
    emb_p = emb[1, 5:6] + 0.1 * torch.randn(1, D)  # a playout frame close to stage "frame 5" of demo 1

    tanet = TANetDemoModule(D, hidden_dim=12, num_heads=2).eval()
    _memoryless(tanet.encoder.lstm)
    task, _ = tanet.task_embedding(emb_p, tanet.encode_demos(emb, lengths), index, _ones(index))
    task_shifted, _ = tanet.task_embedding(
        emb_p, tanet.encode_demos(shifted, shifted_lengths), index, _ones(index)
    )
    assert (task - task_shifted).abs().max() > 1e-2

    scan = StageConsciousAttention(D, lstm_hidden_dim=6).eval()
    _memoryless(scan.lstm)
    one = torch.tensor([[1]])
    _, extras = scan.task_embedding(emb_p, scan.encode_demos(emb, lengths), one, _ones(one))
    encoded_shifted = scan.encode_demos(shifted, shifted_lengths)
    _, extras_shifted = scan.task_embedding(emb_p, encoded_shifted, one, _ones(one))
    peak = int(extras["attention"][0, 0].argmax())
    assert peak > 0  # not the paused frame, so the peak is unique after the shift
    assert int(extras_shifted["attention"][0, 0].argmax()) == peak + shift


def test_maml_inner_loop_reduces_loss_and_keeps_graph() -> None:
    torch.manual_seed(0)
    net = nn.Linear(3, 1)
    x, y = torch.randn(16, 3), torch.randn(16, 1)
    params = dict(net.named_parameters())

    def loss_fn(p: dict[str, torch.Tensor]) -> torch.Tensor:
        return (functional_call(net, p, (x,)) - y).pow(2).mean()

    adapted = adapt_parameters(loss_fn, params, num_steps=3, step_size=0.1, first_order=False)
    assert loss_fn(adapted) < loss_fn(params)
    assert all(not torch.equal(adapted[n], params[n]) for n in params)
    # Second order: the outer gradient flows through the inner gradient, unlike FOMAML's.
    g2 = torch.autograd.grad(loss_fn(adapted), net.weight)[0]
    first_order = adapt_parameters(loss_fn, params, num_steps=3, step_size=0.1, first_order=True)
    g1 = torch.autograd.grad(loss_fn(first_order), net.weight)[0]
    assert not torch.allclose(g1, g2)


def test_daml_learned_loss_is_meta_trainable() -> None:
    """The learned loss enters the outer loss only through the inner gradient; psi still gets a gradient."""
    torch.manual_seed(0)
    policy, learned = nn.Linear(4, 2), DAMLAdaptationLoss(2, hidden_dim=6, kernel_size=3, num_layers=2)
    video = torch.randn(2, 7, 4)
    valid = torch.ones(2, 7, dtype=torch.bool)
    valid[1, 5:] = False

    def inner(p: dict[str, torch.Tensor]) -> torch.Tensor:
        return learned(functional_call(policy, p, (video,)), valid)

    adapted = adapt_parameters(inner, dict(policy.named_parameters()), 1, 0.1, first_order=False)
    outer = functional_call(policy, adapted, (torch.randn(5, 4),)).pow(2).mean()
    grads = torch.autograd.grad(outer, list(learned.parameters()), allow_unused=True)
    assert all(g is not None and g.abs().sum() > 0 for g in grads)
    # Frames after a demo's end do not change the loss.
    padded = video.clone()
    padded[1, 5:] = 100.0
    torch.testing.assert_close(learned(policy(video), valid), learned(policy(padded), valid))
    with pytest.raises(ValueError, match="kernel_size"):
        DAMLAdaptationLoss(2, 4, 2, 1)


# Registered policies on the synthetic dataset.


def _setup(type_key: str, root: Path, batch_size: int = 6, **overrides: Any) -> TrainingSetup:
    """Policy, processors and data of ``type_key`` (a key of TYPES) built as lerobot-train builds them."""
    cfg = PreTrainedConfig.get_choice_class(type_key.split("_")[0])(**SMALL, **TYPES[type_key], **overrides)
    return make_training_setup(cfg, REPO, root, batch_size=batch_size)


@pytest.mark.parametrize("type_key", list(TYPES))
def test_policy_shapes_overfit_and_round_trip(type_key: str, dataset_root: Path, tmp_path: Path) -> None:
    torch.manual_seed(0)
    setup = _setup(type_key, dataset_root)
    policy, batch = setup.policy, next(setup.batches())
    assert get_policy_class(policy.config.type) is type(policy)
    if type_key == "tanet":  # stride resolved so that the longest training episode keeps 6 frames
        assert policy.config.demo_stride == math.ceil(max(setup.dataset.meta.episodes["length"]) / 6)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    losses = []
    for _ in range(6):
        policy.train()
        loss, metrics = policy.forward(batch)
        assert loss.ndim == 0 and all(isinstance(v, float) for v in metrics.values())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert sum(losses[-2:]) < sum(losses[:2]), losses

    step = single_step_obs(batch)
    policy.reset()
    action = policy.select_action(step)
    assert action.shape == (2, 4) and torch.isfinite(action).all()
    policy.save_pretrained(tmp_path / "ckpt")
    assert json.loads((tmp_path / "ckpt" / "config.json").read_text())["type"] == policy.config.type
    loaded = type(policy).from_pretrained(tmp_path / "ckpt")
    loaded.reset()
    policy.reset()
    with torch.inference_mode():  # as lerobot-eval calls it (meta-BC must still adapt)
        torch.testing.assert_close(loaded.select_action(step), policy.select_action(step))


@pytest.mark.parametrize("type_key", list(TYPES))
def test_windows_per_task_gives_every_type_batches_of_one_task(type_key: str, dataset_root: Path) -> None:
    """`windows_per_task` is honoured by every type, those without a demo module (BC, meta-BC) too: until
    session 48 their constructors never asked for task batches, so they trained on LeRobot's mixed order
    (meta-BC adapting once per task of the batch, ~4x the cost) under a config that said otherwise."""
    setup = _setup(type_key, dataset_root, batch_size=4, windows_per_task=4)
    batches = setup.batches()
    tasks = [set(next(batches)["task"]) for _ in range(6)]
    assert all(len(t) == 1 for t in tasks), tasks
    assert len(set.union(*tasks)) > 1  # the batches still visit several tasks
    mixed = _setup(type_key, dataset_root, batch_size=4).batches()  # off: LeRobot's order mixes them
    assert any(len(set(next(mixed)["task"])) > 1 for _ in range(6))
    if type_key.startswith("metabc"):
        setup.policy.train()
        assert setup.policy.forward(next(batches))[1]["tasks"] == 1.0  # one inner loop per step


def test_taskemb_policy_ignores_middle_frames_of_a_demo(dataset_root: Path) -> None:
    torch.manual_seed(0)
    setup = _setup("taskemb", dataset_root)
    policy, step = setup.policy, single_step_obs(next(setup.batches()), rows=1)
    task = step["task"][0]
    g = torch.Generator().manual_seed(0)
    demos = [{RGB_KEY: torch.randint(0, 256, (9, 3, 16, 16), generator=g, dtype=torch.uint8),
              DEPTH_KEY: torch.randint(0, 256, (9, 3, 16, 16), generator=g, dtype=torch.uint8)}
             for _ in range(2)]  # fmt: skip

    def act(demos: list[dict[str, torch.Tensor]]) -> torch.Tensor:
        policy.set_demonstrations(task, demos)
        policy.reset()
        return policy.predict_action_chunk(step)

    reference = act(demos)
    middle = [{k: v.clone() for k, v in d.items()} for d in demos]
    for d in middle:
        d[RGB_KEY][1:-1] = 255 - d[RGB_KEY][1:-1]
    torch.testing.assert_close(act(middle), reference)
    last = [{k: v.clone() for k, v in d.items()} for d in demos]
    last[0][RGB_KEY][-1] = 255 - last[0][RGB_KEY][-1]
    assert not torch.allclose(act(last), reference)


@pytest.mark.parametrize("algorithm", ["maml", "daml"])
def test_metabc_adapts_on_the_task_demos(algorithm: str, dataset_root: Path) -> None:
    torch.manual_seed(0)
    setup = _setup("metabc", dataset_root, algorithm=algorithm, inner_lr=0.05)
    policy, task = setup.policy, setup.dataset.meta.tasks.index[0]
    assert isinstance(policy, MetaBCPolicy)
    policy.eval()
    adapted = policy.adapted_parameters(task)
    meta = policy.meta_parameters()
    assert adapted.keys() == meta.keys()
    assert any(not torch.equal(adapted[n], meta[n]) for n in meta)
    assert adapted is policy.adapted_parameters(task)  # cached per task
    episodes = policy.demo_bank.eval_demos(task, policy.config.n_demos, 0)
    demos = policy.demo_transitions(episodes)
    if algorithm == "maml":
        assert demos.action.shape == (demos.frames.shape[0], 4) and demos.crop is not None
        # Demo states and actions are normalised exactly as the preprocessor normalises playouts.
        raw = setup.dataset.hf_dataset[int(setup.dataset.meta.episodes[episodes[0]]["dataset_from_index"])]
        ref = setup.preprocessor({OBS_STATE: raw[OBS_STATE][None], ACTION: raw[ACTION][None]})
        torch.testing.assert_close(demos.state[0], ref[OBS_STATE][0])
        torch.testing.assert_close(demos.action[0], ref[ACTION][0])
    with torch.no_grad():
        emb_d, emb_crp = policy.embed_demos(demos)
        before = policy.adaptation_objective(demos, emb_d, emb_crp, meta)
        after = policy.adaptation_objective(demos, emb_d, emb_crp, adapted)
    assert after < before


@pytest.mark.slow
@pytest.mark.parametrize("policy_type", ["bc", "taskemb", "tanet", "metabc"])
def test_lerobot_train_smoke(policy_type: str, dataset_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "train"
    cmd = [
        str(Path(sys.executable).parent / "lerobot-train"),
        f"--dataset.repo_id={REPO}",
        f"--dataset.root={dataset_root}",
        f"--policy.type={policy_type}",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--policy.image_size=16",
        "--policy.max_demo_frames=6",
        "--policy.n_demos=2",
        "--steps=2",
        "--batch_size=4",
        "--num_workers=0",
        "--save_freq=2",
        "--log_freq=1",
        f"--output_dir={out}",
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = out / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((ckpt / "config.json").read_text())["type"] == policy_type
    assert (ckpt / "model.safetensors").exists() and (ckpt / "policy_preprocessor.json").exists()


def test_vision_lr_gives_the_visual_heads_and_the_readout_their_own_group(dataset_root: Path) -> None:
    setup = _setup("bc", dataset_root, vision_lr=1e-3)
    policy = setup.policy
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())  # as lerobot-train
    rest, vision = optimizer.param_groups
    assert rest["lr"] == policy.config.lr and vision["lr"] == 1e-3
    heads = {id(p) for m in (policy.visual_rgbd, policy.visual_crop) for p in m.parameters()}
    assert {id(p) for p in vision["params"]} == heads
    assert len(rest["params"]) + len(vision["params"]) == len(list(policy.parameters()))
    with pytest.raises(ValueError, match="vision_lr"):
        PreTrainedConfig.get_choice_class("bc")(vision_lr=0.0)

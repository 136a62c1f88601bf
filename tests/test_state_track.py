"""The state track of the shared policy layer on a real state-only collection: which inputs each track keeps,
the encoder's normalisation and appearance noise, demos as environment-state sequences, checkpoints."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from gym_scan import collect  # noqa: E402
from lerobot_scan.policies.scan.configuration_scan import ScanConfig  # noqa: E402
from lerobot_scan.policies.scan.modeling_scan import ScanPolicy  # noqa: E402
from lerobot_scan.protocol.export import export  # noqa: E402
from lerobot_scan.training import make_training_setup  # noqa: E402

REPO = "local/state"


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("state") / "pp_base_panda"
    args = ["--task", "pp", "--split", "base", "--robot", "panda", "--obs-type", "state", "--env-indices",
            "0,1", "--episodes-per-env", "3", "--workers", "1", "--root", str(root)]  # fmt: skip
    assert collect.main(args) == 0
    return root


def config(**overrides) -> ScanConfig:
    kwargs = dict(device="cpu", push_to_hub=False, obs_type="state", n_demos=2, train_window=4,
                  appearance="keep", appearance_noise=1.0)  # fmt: skip
    return ScanConfig(**{**kwargs, **overrides})


@pytest.fixture(scope="module")
def setup(root: Path):
    return make_training_setup(config(), REPO, root, batch_size=4)


def test_each_track_keeps_only_its_inputs(root: Path, setup) -> None:
    assert set(setup.policy.config.input_features) == {OBS_STATE, OBS_ENV_STATE}
    with pytest.raises(ValueError, match="observation.images.front"):
        make_training_setup(ScanConfig(device="cpu", push_to_hub=False), REPO, root)  # images: none here


def test_encoder_normalises_with_the_data_and_perturbs_only_appearance(setup) -> None:
    encoder = setup.policy.visual_rgbd
    env_state = torch.tensor(np.asarray(setup.dataset.hf_dataset[OBS_ENV_STATE]), dtype=torch.float32)
    np.testing.assert_allclose(encoder.loc, env_state.mean(0), atol=1e-4)
    names = setup.dataset.meta.features[OBS_ENV_STATE]["names"]
    flagged = {n for n, m in zip(names, encoder.noise_mask.tolist(), strict=True) if m}
    assert flagged == {f"{slot}_bowl_{f}" for slot in ("front", "rear")
                       for f in ("r", "g", "b", "sides", "radius", "wall_height")}  # fmt: skip
    x = env_state[:8]
    seen = []
    encoder.mlp.register_forward_hook(lambda m, i, o: seen.append(i[0]))
    encoder.train()
    encoder(x)
    encoder.eval()
    encoder(x)
    noisy, clean = seen
    changed = (noisy - clean).abs().amax(0) > 0
    assert changed.tolist() == [
        bool(m) for m in encoder.noise_mask.tolist()
    ]  # appearance only, training only
    torch.testing.assert_close(clean, (x - encoder.loc) / encoder.scale)
    # appearance="drop" (the default): the same dimensions are zeroed, in training and evaluation.
    encoder.drop = True
    seen.clear()
    for mode in (encoder.train, encoder.eval):
        mode()
        encoder(x)
    for inputs in seen:
        assert (inputs[:, encoder.noise_mask.bool()] == 0).all()
        torch.testing.assert_close(
            inputs[:, ~encoder.noise_mask.bool()], clean[:, ~encoder.noise_mask.bool()]
        )
    encoder.drop = False


def test_demos_are_environment_state_sequences(setup) -> None:
    policy = setup.policy
    bank = policy.demo_bank
    task = bank.tasks[0]
    episode = bank.episodes_of(task)[0]
    frames = bank.frames(episode)
    start, end = bank._rows[episode]
    rows = np.asarray(setup.dataset.hf_dataset[start:end][OBS_ENV_STATE])
    assert frames.dtype == torch.float32 and frames.shape[1] == 22 and len(frames) <= 25
    np.testing.assert_allclose(frames[0], rows[0]) and np.testing.assert_allclose(frames[-1], rows[-1])
    policy.set_demonstrations(task, [{OBS_ENV_STATE: rows}])
    with pytest.raises(ValueError, match=r"\(L, 22\)"):
        policy.set_demonstrations(task, [{OBS_ENV_STATE: rows[:, :5]}])


def test_trains_and_round_trips(setup, tmp_path: Path) -> None:
    policy = setup.policy
    optim = torch.optim.Adam(policy.get_optim_params(), lr=1e-3)
    batch = next(setup.batches())
    policy.train()
    losses = []
    for _ in range(40):
        loss, _ = policy.forward(batch)
        optim.zero_grad()
        loss.backward()
        optim.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] - 1.0
    policy.save_pretrained(tmp_path)
    loaded = ScanPolicy.from_pretrained(tmp_path)
    for name in ("loc", "scale", "noise_mask"):
        torch.testing.assert_close(getattr(loaded.visual_rgbd, name), getattr(policy.visual_rgbd, name))
    obs = {k: v[:2, 0] for k, v in batch.items() if k in (OBS_STATE, OBS_ENV_STATE)}
    obs["task"] = list(batch["task"][:2])
    demos = [{OBS_ENV_STATE: batch[OBS_ENV_STATE][0]}]  # the same demos for both (see the test above)
    for task in set(obs["task"]):
        policy.set_demonstrations(task, demos)
        loaded.set_demonstrations(task, demos)
    policy.reset()
    loaded.reset()
    torch.testing.assert_close(policy.select_action(obs), loaded.select_action(obs))


def test_each_training_process_draws_its_own_demos(root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """accelerate / torchrun set RANK: ranks must not draw the same demos for the same tasks."""
    draws = {}
    for rank in ("0", "1"):
        monkeypatch.setenv("RANK", rank)
        policy = make_training_setup(config(), REPO, root, batch_size=2).policy
        draws[rank] = [policy._next_demo_rng().integers(1 << 30) for _ in range(4)]  # 4 training steps
    assert draws["0"] != draws["1"] and len(set(draws["0"])) == 4  # and each step draws anew


def test_ema_is_evaluated_and_the_trained_weights_are_resumed(root: Path, tmp_path: Path) -> None:
    """ema_decay > 0: eval() runs the average, train() the trained weights; a checkpoint keeps both, whatever
    mode it is saved in, and resumes its average."""
    setup = make_training_setup(config(ema_decay=0.9), REPO, root, batch_size=4)
    policy = setup.policy
    optim = torch.optim.Adam(policy.get_optim_params(), lr=1e-3)
    batch = next(setup.batches())
    policy.train()
    for _ in range(20):
        loss, _ = policy.forward(batch)
        optim.zero_grad()
        loss.backward()
        optim.step()
        policy.update()  # as lerobot-train does after each optimiser step
    name = "actor.action_head.position.weight"
    trained = dict(policy.named_parameters())[name].detach().clone()
    average = policy.ema.get_buffer(name.replace(".", "__")).clone()
    assert policy.ema.updates.item() == 20 and not torch.allclose(trained, average)
    policy.eval()
    torch.testing.assert_close(dict(policy.named_parameters())[name], average)
    policy.save_pretrained(tmp_path)  # in eval mode: must still save the trained weights as the weights
    policy.train()
    torch.testing.assert_close(dict(policy.named_parameters())[name], trained)
    with pytest.raises(RuntimeError, match="swapped in"):
        policy.eval()
        policy.update()
    loaded = ScanPolicy.from_pretrained(tmp_path)  # LeRobot puts it in eval mode: the average
    torch.testing.assert_close(dict(loaded.named_parameters())[name], average)
    assert loaded.ema.updates.item() == 20
    loaded.train()  # resuming: the trained weights
    torch.testing.assert_close(dict(loaded.named_parameters())[name], trained)
    # ema_decay=0 (scan-fewshot-eval --trained-weights): the trained weights, evaluated, the average dropped.
    plain = ScanPolicy.from_pretrained(tmp_path, config=replace(loaded.config, ema_decay=0.0))
    assert plain.ema is None and not plain.training
    torch.testing.assert_close(dict(plain.named_parameters())[name], trained)
    # scan-export bakes the average in: the exported folder evaluates it without any EMA machinery.
    shipped = export(tmp_path, tmp_path / "shipped", {})
    baked = ScanPolicy.from_pretrained(shipped)
    assert baked.config.ema_decay == 0 and baked.ema is None
    torch.testing.assert_close(dict(baked.named_parameters())[name], average)

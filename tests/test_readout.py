"""The image track's auxiliary position loss: which dims it regresses, its normalised loss, its errors."""

from __future__ import annotations

import types

import pytest
import torch

from gym_scan.state import environment_state_names
from lerobot_scan.policies.common.readout import StateReadout, make_state_readout, position_dims
from lerobot_scan.policies.scan.configuration_scan import ScanConfig


def test_position_dims_are_the_objects_positions():
    assert position_dims(environment_state_names(False)) == (
        "cube_x", "cube_y", "cube_z", "front_bowl_x", "front_bowl_y", "front_bowl_z",
        "rear_bowl_x", "rear_bowl_y", "rear_bowl_z",
    )  # fmt: skip
    assert position_dims(environment_state_names(True))[-3:] == ("cup_x", "cup_y", "cup_z")


def test_loss_is_normalised_and_masked():
    readout = StateReadout(in_dim=4, n_dims=2)
    readout.set_statistics([1, 3], {"mean": [0.0, 1.0, 0.0, -2.0], "std": [1.0, 0.5, 1.0, 2.0]})
    with torch.no_grad():
        readout.linear.weight.zero_()
        readout.linear.bias.copy_(torch.tensor([2.0, 1.0]))  # predicts state (2, 0) in normalised units
    state = torch.tensor([[9.0, 2.0, 9.0, 0.0], [9.0, 1.0, 9.0, -2.0]])  # normalised: (2, 1) and (0, 0)
    emb = torch.zeros(2, 4)
    assert readout.loss(emb, state, torch.tensor([1.0, 0.0])).item() == pytest.approx(0.0)
    assert readout.loss(emb, state, torch.tensor([0.0, 1.0])).item() == pytest.approx((4 + 1) / 2)


def test_errors_name_the_problem():
    with pytest.raises(ValueError, match="image track"):
        ScanConfig(obs_type="state", aux_state_weight=1.0)
    with pytest.raises(ValueError, match=">= 0"):
        ScanConfig(aux_state_weight=-1.0)
    meta = types.SimpleNamespace(features={"observation.state": {"names": None}}, repo_id="local/old")
    with pytest.raises(ValueError, match="observation.environment_state.*local/old"):
        make_state_readout(ScanConfig(aux_state_weight=1.0), meta, None)
    assert make_state_readout(ScanConfig(), meta, None) is None

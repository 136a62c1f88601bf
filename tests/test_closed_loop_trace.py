"""tools/closed_loop_trace.py's repaint intervention: the target bowl in the scene takes the new colour (the
cameras chosen see it, the others the bowl's own), the distractor and the physics keep theirs."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np

import gym_scan  # noqa: F401  (registers the env ids)


def test_repaint_changes_the_target_bowl_only() -> None:
    spec = importlib.util.spec_from_file_location(
        "trace", Path(__file__).parent.parent / "tools/closed_loop_trace.py"
    )
    trace = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(trace)
    env = gym.make("ScanPickPlacePush-v0", split="novel", env_index=0, image_size=64)  # black target
    scan = env.unwrapped
    obs, _ = env.reset(seed=0)
    model = scan.model
    target = np.flatnonzero(model.geom_bodyid == model.body("target_bowl").id)
    distractor = np.flatnonzero(model.geom_bodyid == model.body("distractor_bowl").id)
    before = model.geom_rgba.copy()
    trace.repaint_target_bowl(scan, "0.8,0.8,0.8")
    assert len(target) > 0 and np.allclose(model.geom_rgba[target], [0.8, 0.8, 0.8, 1.0])
    assert np.array_equal(model.geom_rgba[distractor], before[distractor])
    others = np.setdiff1d(np.arange(model.ngeom), target)
    assert np.array_equal(model.geom_rgba[others], before[others])
    after = trace.observe_repainted(scan, before, ["front", "crop"])
    # The black bowl turned light grey in the front camera (the crop camera looks at the arm's base at reset).
    assert after["pixels"]["front"].mean() > obs["pixels"]["front"].mean() + 1
    assert np.array_equal(after["agent_pos"], obs["agent_pos"])
    # One camera repainted, the other rendered with the scene's own colours; the repaint stays in the model.
    crop_only = trace.observe_repainted(scan, before, ["crop"])
    assert np.array_equal(crop_only["pixels"]["front"], obs["pixels"]["front"])
    assert np.array_equal(
        trace.observe_repainted(scan, before, ["front"])["pixels"]["front"], after["pixels"]["front"]
    )
    assert np.allclose(model.geom_rgba[target], [0.8, 0.8, 0.8, 1.0])
    env.close()

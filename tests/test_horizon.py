"""`horizon: auto`: each interaction model predicts as many waypoints as its longest training
segment needs (no simulator)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose
from foci_policies.model import synthetic
from foci_policies.model.config import ModelConfig
from foci_policies.model.horizon import auto_horizon, path_length, segment_horizon
from foci_policies.model.inference import load
from foci_policies.model.training import train_interactions

SMALL_MODEL = {
    "width": 32,
    "heads": 4,
    "num_points": 128,
    "pointcloud_encoder": {"name": "pointnet2"},
    "text_encoder": {"name": "hash"},
    "goal_head": {"name": "gmm", "params": {"hidden": 64}},
}


def circle(radius: float, turns: float = 1.0, poses: int = 64) -> Pose:
    """A knob's path round a crank: positions on a circle, the orientation kept."""
    angles = np.linspace(0.0, 2 * np.pi * turns, poses)
    m = np.repeat(np.eye(4)[None], poses, 0)
    m[:, 0, 3], m[:, 1, 3] = radius * np.cos(angles), radius * np.sin(angles)
    return Pose(m)


def line(length: float, poses: int = 64) -> Pose:
    m = np.repeat(np.eye(4)[None], poses, 0)
    m[:, 2, 3] = np.linspace(0.0, length, poses)
    return Pose(m)


def test_a_full_turn_needs_many_waypoints_and_a_short_place_few():
    metres, radians = path_length(circle(0.08))
    assert metres == pytest.approx(2 * np.pi * 0.08, rel=2e-3) and radians == pytest.approx(0.0, abs=1e-9)
    assert segment_horizon(circle(0.08), 0.03, np.radians(30), 24) == 18  # 0.50 m at 3 cm
    assert segment_horizon(line(0.02), 0.03, np.radians(30), 24) == 2
    assert segment_horizon(line(0.05), 0.03, np.radians(30), 24) == 3
    assert segment_horizon(circle(0.08, turns=3), 0.03, np.radians(30), 24) == 24  # at most max_horizon
    # turning in place counts by its angle: 90 deg at 30 deg apart is 4 waypoints
    turning = Pose(np.stack([Pose.from_axis_angle(np.array([0, 0, a])).matrix for a in np.linspace(0, np.pi / 2, 16)]))
    assert segment_horizon(turning, 0.03, np.radians(30), 24) == 4


def test_auto_gives_each_kind_the_horizon_of_its_longest_segment(tmp_path):
    grasps = synthetic.grasp_from_above(2, 2, seed=0, points=128)  # 8 cm approaches: 4 waypoints
    places = synthetic.place_on_top(2, 2, seed=1, points=128)
    places = [dataclasses.replace(s, rel_traj=circle(0.08) if i == 0 else s.rel_traj) for i, s in enumerate(places)]
    model = {**SMALL_MODEL, "horizon": "auto"}
    assert auto_horizon(places, ModelConfig(**model)) == 18
    paths = train_interactions(
        grasps + places, model, {"steps": 2, "batch_size": 2, "threads": 1}, tmp_path, show_progress=False
    )
    goi, ooi = load(paths["GOI"]), load(paths["OOI"])
    assert ooi.horizon == 18 and goi.horizon == auto_horizon(grasps, ModelConfig(**model)) < 18
    source, target = places[0].source_cloud, places[0].target_cloud
    predicted = ooi.predict(source, target, places[0].instruction, samples=1)
    assert len(predicted[0]) == 18


def test_the_horizon_is_a_count_or_auto():
    from foci_policies.model.training import parse_config

    with pytest.raises(FociError, match="model.horizon"):
        parse_config(ModelConfig, {"horizon": "many"}, "model")
    from foci_policies.config import FociPolicyConfig

    assert FociPolicyConfig(horizon="auto").horizon == "auto" and FociPolicyConfig(horizon=5).horizon == 5

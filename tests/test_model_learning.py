"""Small real training runs of the interaction model, each with a threshold a model that ignores
its inputs would miss. Apart from test_model.py so that the test workers share them out."""

from __future__ import annotations

import json

import numpy as np
import pytest

from foci_policies.model import synthetic
from foci_policies.model.inference import load
from foci_policies.model.training import train
from tests.small_model import FAST, SMALL_MODEL


def test_model_overfits_geometry_dependent_goals(tmp_path):
    samples = synthetic.place_on_top(12, 2, seed=0, points=384)
    calls = []
    path = train(samples, SMALL_MODEL, {**FAST, "steps": 400}, tmp_path, progress=calls.append, show_progress=False)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert (tmp_path / "loss_curve.png").stat().st_size > 1000 and len(calls) == 400
    assert calls[-1]["step"] == 400 and calls[0]["lr"] == pytest.approx(1e-3)

    # A model that ignores the clouds can do no better than the mean goal (or the commoner yaw).
    goals = np.stack([s.rel_traj[-1].translation for s in samples])
    mean_error = np.linalg.norm(goals - goals.mean(0), axis=1).mean()
    assert mean_error > 0.01
    predictor = load(path)
    t_err, r_err, mid_err = [], [], []
    for i, s in enumerate(samples):
        traj = predictor.predict(s.source_cloud, s.target_cloud, s.instruction, seed=i)[0]
        assert traj.shape == (3,)
        t, r = traj[-1].distance(s.rel_traj[-1])
        t_err.append(t)
        r_err.append(np.rad2deg(r))
        mid_err.append(traj[0].distance(s.rel_traj[0])[0])
    assert np.mean(t_err) < 0.25 * mean_error, (np.mean(t_err), mean_error)
    assert np.mean(r_err) < 5.0  # the yaw flips by 90 degrees with the box's long side: 45 if ignored
    assert np.mean(mid_err) < 0.25 * mean_error
    assert metrics["goal_translation_error_m"] < 0.25 * mean_error


def test_gmm_covers_two_goal_modes_where_one_stage_collapses(tmp_path):
    samples = synthetic.two_goal_modes(16, seed=0, offset=0.06)
    modes = np.array([[0.06, 0.0, 0.0], [-0.06, 0.0, 0.0]])
    gmm = load(train(samples, SMALL_MODEL, {**FAST, "steps": 200}, tmp_path / "gmm", show_progress=False))
    one = load(
        train(
            samples,
            {**SMALL_MODEL, "goal_head": {"name": "one-stage", "params": {"hidden": 128}}},
            {**FAST, "steps": 200},
            tmp_path / "one",
            show_progress=False,
        )
    )
    s = samples[0]
    draws = gmm.predict(s.source_cloud, s.target_cloud, s.instruction, samples=32, seed=0)
    goals = draws[:, -1].translation
    nearest = np.linalg.norm(goals[:, None] - modes[None], axis=-1)  # (32, 2)
    assert nearest.min(axis=0).max() < 0.015  # each mode has a sample within 1.5 cm
    share = (nearest.argmin(axis=1) == 0).mean()
    assert 0.2 < share < 0.8
    assert nearest[0].min() < 0.015  # the first trajectory is a mode's mean, not between them
    single = one.predict(s.source_cloud, s.target_cloud, s.instruction, samples=4)[:, -1].translation
    assert np.allclose(single, single[0])
    assert np.linalg.norm(single[0] - modes, axis=1).min() > 0.03  # between the two, near neither


def test_instruction_selects_the_goal_across_tasks(tmp_path):
    # Multi-task: the same scene, and the instruction alone says which side the block goes.
    samples = synthetic.two_goal_modes(16, seed=1, offset=0.06)
    for i, s in enumerate(samples):
        s.instruction = "put the block right of the cube" if i % 2 == 0 else "put the block left of the cube"
        s.task = "right" if i % 2 == 0 else "left"
    predictor = load(train(samples, SMALL_MODEL, {**FAST, "steps": 300}, tmp_path, show_progress=False))
    assert predictor.tasks == ["left", "right"]
    s = samples[0]
    right = predictor.predict(s.source_cloud, s.target_cloud, "put the block right of the cube")[0, -1]
    left = predictor.predict(s.source_cloud, s.target_cloud, "put the block left of the cube")[0, -1]
    assert np.linalg.norm(right.translation - [0.06, 0, 0]) < 0.01
    assert np.linalg.norm(left.translation - [-0.06, 0, 0]) < 0.01

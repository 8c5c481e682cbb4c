"""Interaction segments: signals, change points, segmenters, waypoints, variability, calibration.

Synthetic demos (`foci_segmentation.synthetic`) have a known onset of each slow interaction phase.
"""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.errors import DataFileError, PluginError
from foci_core.geometry.relative_motion import relative_track, relative_waypoints, waypoint_times, with_waypoints
from foci_core.geometry.se3 import Pose
from foci_core.plugins.registry import load_registry
from foci_segmentation.analysis import intervals, variability
from foci_segmentation.calibration import calibrate, pelt_penalty
from foci_segmentation.changepoints import detect_change_points, penalty_value
from foci_segmentation.config import FixedConfig, PeltConfig
from foci_segmentation.segmenters import FixedSegmenter, PeltSegmenter, WholeSubtaskSegmenter
from foci_segmentation.signals import angular_speed, linear_speed, min_max, subtask_signals
from foci_segmentation.spread import relative_spread, trajectory_spread
from foci_segmentation.subtasks import goals_from_gripper, subtask_goals, subtask_windows
from foci_segmentation.synthetic import TASK, synthetic_demos


@pytest.fixture(scope="module")
def demos_and_truth():
    return synthetic_demos(12, seed=3)


@pytest.fixture
def segmentation_registry(monkeypatch):
    monkeypatch.setenv("FOCI_PLUGINS", "segmentation")
    return load_registry()


# ----------------------------------------------------------------------------- signals


def test_speeds_match_a_known_screw_motion():
    rng = np.random.default_rng(0)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    steps = np.arange(40)
    rate = np.where(steps < 20, 1e-2, 2e-5)  # the second half turns 500x slower
    angles = np.cumsum(np.r_[0.0, rate[:-1]])
    poses = Pose.from_axis_angle(angles[:, None] * axis, np.c_[0.003 * steps, np.zeros(40), np.zeros(40)])
    np.testing.assert_allclose(linear_speed(poses), 0.003, rtol=1e-9)
    np.testing.assert_allclose(angular_speed(poses)[:-1], rate[:-1], rtol=1e-6)


def test_angular_speed_ignores_the_quaternion_sign():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(30, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    flipped = q * np.where(np.arange(30) % 2 == 0, 1.0, -1.0)[:, None]
    a = angular_speed(Pose.from_pos_quat(np.zeros((30, 3)), q, "wxyz"))
    b = angular_speed(Pose.from_pos_quat(np.zeros((30, 3)), flipped, "wxyz"))
    np.testing.assert_allclose(a, b, atol=1e-9)
    assert np.all(a <= np.pi + 1e-9)


def test_normalised_signals_and_distance(demos_and_truth):
    demo = demos_and_truth[0][0]
    windows = subtask_windows(demo, TASK)
    goi = subtask_signals(demo, TASK, windows[0])
    # GOI distance: TCP to the peg, which ends at the grasp (TCP at the peg's centre)
    assert goi.distance[0] > 0.1 and goi.distance[-1] < 0.005
    s = goi.stacked
    assert s.shape == (windows[0].frames, 3)
    assert np.allclose(s.min(axis=0), 0.0) and np.allclose(s.max(axis=0), 1.0)
    assert np.all(min_max(np.full(5, 2.0)) == 0.0)
    ooi = subtask_signals(demo, TASK, windows[1])
    assert ooi.frames[0] == windows[0].goal and ooi.distance[-1] < 0.03  # peg inserted in the box


# ----------------------------------------------------------------------------- subtask ends


def test_goals_from_gripper_events_match_the_recorded_ends(demos_and_truth):
    for demo, truth in zip(*demos_and_truth):
        assert goals_from_gripper(demo, TASK) == list(truth.goals)
        assert not demo.gripper_closed[truth.goals[0]] and demo.gripper_closed[truth.goals[0] + 1]
        assert demo.gripper_closed[truth.goals[1]] and not demo.gripper_closed[truth.goals[1] + 1]


def test_goals_fall_back_to_the_gripper_and_fail_clearly(demos_and_truth):
    demo, truth = demos_and_truth[0][0], demos_and_truth[1][0]
    import dataclasses

    unrecorded = dataclasses.replace(demo, subtask_ends=[])
    assert subtask_goals(unrecorded, TASK) == list(truth.goals)
    never_closed = dataclasses.replace(demo, subtask_ends=[], gripper_closed=np.zeros(demo.length, bool))
    with pytest.raises(DataFileError, match="subtask 0 ends when the gripper closes"):
        subtask_goals(never_closed, TASK)


# ----------------------------------------------------------------------------- change points


def test_penalty_scaling():
    assert penalty_value(0.6, 100, 3) == pytest.approx(0.6 * np.log(100) * 3)
    assert penalty_value(0.6, 40, 3) == pytest.approx(0.5 * 0.6 * np.log(40) * 3)


@pytest.mark.parametrize("backend", ["exact", "kernelcpd", "pelt"])
def test_pelt_recovers_known_onsets_within_two_frames(demos_and_truth, backend):
    segmenter = PeltSegmenter(PeltConfig(backend=backend))
    for demo, truth in zip(*demos_and_truth):
        segments = segmenter.segment(demo, TASK)
        assert [s.t_goal for s in segments] == list(truth.goals)
        for seg, onset in zip(segments, truth.onsets):
            assert abs(seg.t_start - onset) <= 2, (demo.seed, seg.t_start, onset)
            assert seg.t_start in seg.change_points


def test_exact_and_kernelcpd_find_the_same_change_points_as_pelt(demos_and_truth):
    rng = np.random.default_rng(7)
    signals = [subtask_signals(d, TASK, w).stacked for d in demos_and_truth[0][:6] for w in subtask_windows(d, TASK)]
    # piecewise-constant random signals with noise as well
    for _ in range(6):
        cuts = np.sort(rng.choice(np.arange(10, 110), 3, replace=False))
        levels = rng.uniform(0, 1, (4, 3))
        x = np.concatenate(
            [np.repeat(levels[i : i + 1], n, 0) for i, n in enumerate(np.diff(np.r_[0, cuts, 120]))]
        ) + rng.normal(0, 0.05, (120, 3))
        signals.append(x)
    for beta in (0.2, 0.6, 1.0):
        for x in signals:
            p = detect_change_points(x, beta, backend="pelt")
            assert detect_change_points(x, beta, backend="exact") == p
            assert detect_change_points(x, beta, backend="kernelcpd") == p
    for x in signals[::3]:  # with candidates every 5 frames (ruptures' default jump)
        assert detect_change_points(x, 0.6, jump=5, backend="exact") == detect_change_points(
            x, 0.6, jump=5, backend="pelt"
        )


def test_exact_solver_beats_or_ties_every_other_segmentation():
    import itertools

    import ruptures as rpt

    from foci_segmentation.exact_cpd import optimal_breakpoints

    rng = np.random.default_rng(9)
    x = np.r_[rng.normal(0, 1, (8, 2)), rng.normal(3, 1, (9, 2))]
    cost = rpt.costs.CostRbf().fit(x)

    def objective(bkps):
        pts = [0, *bkps]
        return sum(cost.error(a, b) for a, b in zip(pts, pts[1:])) + 1.5 * len(bkps)

    found = objective(optimal_breakpoints(x, 1.5, min_size=2))
    for k in range(0, 4):  # every segmentation with up to 3 change points, pieces >= 2 frames
        for cps in itertools.combinations(range(2, 16), k):
            pts = [0, *cps, 17]
            if min(np.diff(pts)) >= 2:
                assert found <= objective([*cps, 17]) + 1e-9


def test_change_points_too_close_to_the_goal_are_passed_over(demos_and_truth):
    demo = demos_and_truth[0][0]
    paper = PeltSegmenter(PeltConfig(min_frames=0)).segment(demo, TASK)
    windows = subtask_windows(demo, TASK)
    assert PeltSegmenter(PeltConfig()).segment(demo, TASK) == paper  # onsets here are >= 10 frames out
    for i, (seg, w) in enumerate(zip(paper, windows)):
        # a minimum just over this segment's length skips its onset for the one before it
        longer = PeltSegmenter(PeltConfig(min_frames=seg.t_goal - seg.t_start + 1)).segment(demo, TASK)[i]
        earlier = [p for p in seg.change_points if p < seg.t_start]
        assert longer.t_start == max(earlier, default=w.start) < seg.t_start
        assert longer.t_goal == seg.t_goal and longer.change_points == seg.change_points


def test_no_change_point_gives_the_whole_subtask(demos_and_truth):
    demo = demos_and_truth[0][0]
    huge = PeltSegmenter(PeltConfig(penalty=1e6))
    windows = subtask_windows(demo, TASK)
    for seg, w in zip(huge.segment(demo, TASK), windows):
        assert seg.change_points == [] and seg.t_start == w.start
    assert detect_change_points(np.zeros((4, 3)), 0.6, min_size=3) == []  # too short to cut


def test_retry_at_a_lower_penalty_finds_a_weak_change():
    rng = np.random.default_rng(2)
    x = np.r_[np.zeros(60), np.full(60, 0.3)][:, None] + rng.normal(0, 0.2, (120, 1))
    x = np.repeat(x, 3, axis=1)
    beta = next(
        b for b in np.arange(0.1, 20, 0.1) if not detect_change_points(x, b, retry_factor=1.0)
    )  # the first beta finding nothing
    assert detect_change_points(x, beta, retry_factor=0.3), "the retry at 0.3x should find the change"
    assert detect_change_points(x, beta, retry_factor=0.3, retry_min_frames=500) == []


# ----------------------------------------------------------------------------- fixed / none


@pytest.mark.parametrize("alias,frames", [("fixed10", 10), ("fixed15", 15), ("fixed20", 20)])
def test_fixed_segments_span_n_frames(segmentation_registry, demos_and_truth, alias, frames):
    segmenter = segmentation_registry.build("segmenter", alias)
    assert segmenter.config.frames == frames
    for demo, truth in zip(*demos_and_truth):
        segments = segmenter.segment(demo, TASK)
        assert [s.length for s in segments] == [frames, frames]
        assert [s.t_goal for s in segments] == list(truth.goals)
        assert segments[0].segmenter == f"fixed{frames}"


def test_fixed_is_cut_at_the_previous_subtask_end(demos_and_truth):
    demo = demos_and_truth[0][0]
    long = FixedSegmenter(FixedConfig(frames=10_000)).segment(demo, TASK)
    whole = WholeSubtaskSegmenter().segment(demo, TASK)
    assert [(s.t_start, s.t_goal) for s in long] == [(s.t_start, s.t_goal) for s in whole]
    assert whole[0].t_start == 0 and whole[1].t_start == whole[0].t_goal


def test_bad_parameters_are_one_line_errors(segmentation_registry, monkeypatch):
    from foci_core.data.inputs import build_part
    from foci_core.plugins import registry

    def build_segmenter(name, settings=()):
        return build_part("segmenter", name, settings)

    monkeypatch.setattr(registry, "_CACHED", segmentation_registry)
    with pytest.raises(PluginError, match="parameter penalty.*got -1"):
        build_segmenter("pelt", ["penalty=-1"])
    with pytest.raises(PluginError, match="jump must be 1, got 5"):
        build_segmenter("pelt", ["backend=kernelcpd", "jump=5"])
    with pytest.raises(PluginError, match="parameter pentaly"):
        build_segmenter("pelt", ["pentaly=0.5"])
    with pytest.raises(PluginError, match="unknown segmenter 'fixd'"):
        build_segmenter("fixd")
    assert build_segmenter("pelt", ["penalty=0.4", "jump=5"]).config.backend == "auto"


def test_pelt_with_jump_uses_python_pelt(demos_and_truth):
    demo, truth = demos_and_truth[0][0], demos_and_truth[1][0]
    segments = PeltSegmenter(PeltConfig(jump=5)).segment(demo, TASK)
    for seg, onset, w in zip(segments, truth.onsets, subtask_windows(demo, TASK)):
        assert (seg.t_start - w.start) % 5 == 0
        assert abs(seg.t_start - onset) <= 5


# ----------------------------------------------------------------------------- waypoints


def test_relative_waypoints(demos_and_truth):
    demo = demos_and_truth[0][0]
    segs = with_waypoints(demo, PeltSegmenter().segment(demo, TASK), 7)
    for seg in segs:
        rel = seg.rel_poses
        assert rel.shape == (7,)
        track = relative_track(demo, seg.source, seg.target)
        assert rel[0].allclose(track[seg.t_start], atol=1e-9)
        assert rel[-1].allclose(track[seg.t_goal], atol=1e-9)
        expected = demo.object_poses[seg.target][seg.t_goal].inv() @ demo.source_poses(seg.source)[seg.t_goal]
        assert rel[-1].allclose(expected, atol=1e-9)
        times = waypoint_times(seg, 7)
        assert times[0] == seg.t_start and times[-1] == seg.t_goal
    # GOI ends with the TCP at the peg's centre, pointing down
    goal = segs[0].rel_poses[-1]
    assert np.linalg.norm(goal.translation) < 0.002
    assert np.allclose(goal.rotation, np.diag([1.0, -1.0, -1.0]), atol=0.01)
    # a fractional waypoint interpolates its neighbours
    mid = relative_waypoints(demo, segs[0], 3)[1]
    t = (segs[0].t_start + segs[0].t_goal) / 2
    lo = int(np.floor(t))
    track = relative_track(demo, "gripper", "peg")
    expected = track[lo].interpolate(track[lo + 1], t - lo)
    assert mid.allclose(expected, atol=1e-9)


def test_waypoints_outside_the_demo_fail(demos_and_truth):
    import dataclasses

    demo = demos_and_truth[0][0]
    seg = dataclasses.replace(PeltSegmenter().segment(demo, TASK)[0], t_goal=demo.length + 3)
    with pytest.raises(DataFileError, match="outside demo"):
        relative_waypoints(demo, seg, 5)


# ----------------------------------------------------------------------------- spread


def test_spread_of_known_offsets():
    base = Pose.from_rt(np.eye(3), np.zeros((5, 3)))
    shifted = [Pose.from_rt(np.eye(3), np.tile([s * 0.01, 0.0, 0.0], (5, 1))) for s in (-1, 1)]
    assert trajectory_spread([base, base]).translation_cm == pytest.approx(0.0, abs=1e-9)
    s = trajectory_spread(shifted)
    assert s.translation_cm == pytest.approx(1.0) and s.rotation_deg == pytest.approx(0.0, abs=1e-6)
    turned = [Pose.from_axis_angle(np.tile([0, 0, np.radians(a)], (5, 1))) for a in (-10, 10)]
    assert trajectory_spread(turned).rotation_deg == pytest.approx(10.0, rel=1e-6)


def test_symmetric_targets_are_folded():
    rng = np.random.default_rng(4)
    rel = Pose.from_axis_angle(rng.normal(0, 0.3, (6, 3)), rng.normal(0, 0.05, (6, 3)))
    quarter = Pose.from_axis_angle(np.array([0.0, 0.0, np.pi / 2]))
    other = quarter.inv() @ rel  # the same motion seen from a cube frame turned by 90 deg
    plain = relative_spread([rel, other])
    folded = relative_spread([rel, other], target_symmetry="cube")
    assert plain.rotation_deg > 40 and folded.rotation_deg == pytest.approx(0.0, abs=1e-6)
    assert folded.translation_cm == pytest.approx(0.0, abs=1e-9)
    assert relative_spread([rel, other], target_symmetry="cylinder-z").rotation_deg is None


# ----------------------------------------------------------------------------- analyses


def test_segments_vary_less_than_full_trajectories(demos_and_truth):
    demos = demos_and_truth[0]
    auto = variability(demos, TASK, PeltSegmenter())
    whole = variability(demos, TASK, WholeSubtaskSegmenter())
    assert auto["full"]["translation_cm"] > 3.0 and auto["full"]["rotation_deg"] > 10.0
    for kind in ("GOI", "OOI"):
        k = auto["kinds"][kind]
        assert k["translation_cm"] < 0.1 * auto["full"]["translation_cm"]
        assert k["rotation_reduction_pct"] > 90.0
        assert whole["kinds"][kind]["translation_cm"] > 10 * k["translation_cm"]


def test_interval_statistics(demos_and_truth):
    demos, truth = demos_and_truth
    report = intervals(demos, TASK, PeltSegmenter())
    expected = [t.goals[0] - t.onsets[0] for t in truth]
    goi = report["kinds"]["GOI"]
    assert goi["count"] == len(demos)
    assert goi["mean"] == pytest.approx(np.mean(expected), abs=2.0)
    assert goi["std"] == pytest.approx(np.std(expected), abs=1.0)
    assert 0.0 < goi["fraction_mean"] < 1.0


def test_penalty_calibration(demos_and_truth):
    demos = demos_and_truth[0][:6]
    betas = (0.0, 0.3, 0.6)
    paper = pelt_penalty(PeltConfig(min_frames=0))  # beta 0 then cuts down to min_size frames
    result = calibrate([(TASK, demos)], betas, paper)
    sweep = result["tasks"][0]["sweep"]
    assert [r["value"] for r in sweep] == list(betas)
    assert min(r["score"] for r in sweep) == 0.0 and max(r["score"] for r in sweep) == 1.0
    assert sweep[0]["interval_frames"] < 5 < sweep[2]["interval_frames"]  # beta 0 cuts everywhere
    assert result["best_value"] > 0.0
    literal = calibrate([(TASK, demos)], betas, paper, length_term="compactness")
    assert literal["best_value"] == 0.0  # the degenerate optimum the default term avoids


def test_segmentation_plot(tmp_path, demos_and_truth):
    from foci_segmentation.plotting import plot_segmentation

    demo = demos_and_truth[0][0]
    path = plot_segmentation(demo, TASK, PeltSegmenter().segment(demo, TASK), tmp_path / "seg.png")
    import matplotlib.image

    image = matplotlib.image.imread(path)
    assert image.shape[0] > 400 and image.shape[1] > 800

"""wipe-board (plugins/foci_maniskill/wipe_board.py): the expert wipes the board on the real
simulator and the camera sees both objects; the coverage check counts only what the sponge's
underside passed over, so the wipe's last pose, or a straight stroke from its first to its
last, leaves most of the board unwiped."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import simulator_or_skip

MIN_POINTS, MIN_INSIDE = 20, 0.9  # as tests/test_camera_views.py


def _sponge_at(x: float, y: float, height: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, 3] = [x, y, height]
    return pose


def _wiped_along(points: list[tuple[float, float]], height: float, steps: int = 200) -> float:
    """The share of the board (at the origin, unturned) a sponge wipes moved through `points`."""
    from foci_maniskill.wipe_board import board_cells, cells_under

    cells = board_cells()
    wiped = np.zeros(len(cells), bool)
    for a, b in zip(points[:-1], points[1:]):
        for t in np.linspace(0.0, 1.0, steps):
            x, y = (1 - t) * np.asarray(a) + t * np.asarray(b)
            wiped |= cells_under(_sponge_at(x, y, height), np.eye(4), cells)
    return float(wiped.mean())


def test_only_the_path_over_the_board_wipes_it():
    from foci_maniskill.wipe_board import BOARD_HALF, SPONGE_HALF, WIPE_HEIGHT

    along, across = BOARD_HALF[0] - SPONGE_HALF[0], BOARD_HALF[1] - SPONGE_HALF[1]
    touching = BOARD_HALF[2] + SPONGE_HALF[2]  # the underside on the board's top
    u_path = [(-along, -across), (along, -across), (along, across), (-along, across)]
    assert _wiped_along(u_path, touching) == 1.0
    assert _wiped_along(u_path[-1:] * 2, touching) < 0.25  # the last pose alone
    assert _wiped_along([u_path[0], u_path[-1]], touching) < 0.5  # straight from first to last
    assert _wiped_along(u_path, touching + WIPE_HEIGHT + 0.002) == 0.0  # held above the board


@pytest.mark.sim
def test_the_expert_wipes_the_board_and_the_camera_sees_it():
    from foci_core.plugins.registry import get_registry

    spec = get_registry().task("wipe-board").spec
    sim = simulator_or_skip(["wipe-board"])
    demo = sim.expert_demo(spec, 0)
    assert demo.success, demo.meta.get("expert_failure", "the task check failed")
    assert float(sim.env.evaluate()["wiped"][0]) >= 0.9
    missed = []
    for seed in (0, 10000, 10037):  # a demo seed and two evaluation seeds (100 in benchmarks)
        obs = sim.reset(spec, seed)
        cam = obs.camera
        for name in spec.objects:
            local = cam.extrinsics.inv().apply(obs.object_poses[name].apply(sim.object_mesh(name).vertices))
            uv = local[:, :2] / local[:, 2:] * np.diag(cam.intrinsics)[:2] + cam.intrinsics[:2, 2]
            inside = np.mean(
                (local[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
            )
            if len(obs.clouds.get(name, ())) < MIN_POINTS or inside < MIN_INSIDE:
                missed.append(f"seed {seed}: {name}")
        assert float(sim.env.evaluate()["wiped"][0]) == 0.0  # a reset starts the board unwiped
    assert not missed, missed

"""Which columns the camera saw apart from the scene are parts of a task object rather than
clutter (the planning scene's observed obstacles)."""

from __future__ import annotations

import numpy as np

from foci_core.types import CollisionObject


def within_an_object(fixture: CollisionObject, objects: list[CollisionObject]) -> bool:
    """Whether an observed column (`observed_obstacles`) stands wholly within one of `objects`'
    model's box, at the object's estimate: it is then a part of the object the camera saw apart
    from the rest, not clutter (a drawer's tray seen through its cabinet's gaps, a few specks
    5-15 cm from the points the grounding gave the drawer, stood as a column the drawer was
    pulled through: most of open-drawer's planning misses). Asked of the articulated objects
    only: an L-shaped tool's box holds table it does not cover, where clutter may stand. The
    table, or a fixture with a mesh, is never one."""
    from foci_core.perception.obstacles import TABLE

    if fixture.box_half_extents is None or fixture.mesh is not None or fixture.name == TABLE:
        return False
    half = np.asarray(fixture.box_half_extents, float)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * half
    corners = fixture.pose.apply(corners)
    for obj in objects:
        if obj.mesh is None:
            continue
        vertices = np.asarray(obj.mesh.vertices, float)
        local = obj.pose.inv().apply(corners)
        if np.all(local >= vertices.min(axis=0)) and np.all(local <= vertices.max(axis=0)):
            return True
    return False

"""Recipe keys of the `model-search` and `render-ids` groundings (light imports only)."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from foci_core.parts.config import GroundingConfig


class DepthFilterConfig(GroundingConfig):
    """A grounding that reads its picture through the depth filter (`foci_core.perception.depth`)."""

    depth_filter: bool = Field(
        True,
        description="filter the depth where the picture is noisy (its noise measured from the picture; "
        "a plane fitted to each pixel's neighbours on its surface), as a camera driver's spatial filter",
    )


class ModelSearchConfig(DepthFilterConfig):
    """The camera alone: the robot removed by its model, the table by a plane, each task object
    found among the clusters left by its model's shape, size and colour."""

    robot_margin: float = Field(0.01, gt=0, description="points this close to an arm or hand link are the robot (m)")
    finger_margin: float = Field(
        0.005, gt=0, description="... to a finger link (kept small: a held object touches the fingers) (m)"
    )
    robot_spacing: float = Field(0.003, gt=0, description="spacing of the samples on the robot's link meshes (m)")
    table_band: float = Field(
        0.004,
        gt=0,
        description="points this close above the table plane are the table, until an object takes them back (m)",
    )
    plane_tolerance: float = Field(0.004, gt=0, description="RANSAC inlier distance of the table plane (m)")
    workspace_reach: float = Field(1.2, gt=0, description="points farther from the robot base (xy) are scene (m)")
    max_height: float = Field(0.6, gt=0, description="points higher over the table are scene (m)")
    cluster_cell: float = Field(
        0.01,
        gt=0,
        description="voxel cell of the clustering; below ~15 mm the default camera's grazing faces fall apart (m)",
    )
    min_cluster_points: int = Field(10, ge=1, description="smaller clusters are speckle")
    size_tolerance: float = Field(
        0.008, ge=0, description="a cluster's extents may differ from a model's by this much unpenalised (m)"
    )
    free_hidden: float = Field(
        0.25,
        ge=0,
        le=1,
        description="the share of one of its extents that a free object's cluster may lack unpenalised "
        "(a single view misses its far side; a jointed part inside its anchor may lack it all)",
    )
    model_scales: tuple[float, float] | None = Field(
        None,
        description="the objects may be between these many times their models' size (objects of "
        "another size than the user's scans: the object-scale perturbation with the shipped models; "
        "pair it with pose_estimator.fit_scale); None: the models' own sizes",
    )
    color_sigma: float = Field(0.05, gt=0, description="chromaticity distance at which the colour cue falls to 1/e")
    color_floor: float = Field(
        0.5,
        ge=0,
        le=1,
        description="the colour cue never falls below this: a repainted object is still found by its shape, "
        "which outweighs another shape of its colour",
    )
    min_score: float = Field(0.05, ge=0, le=1, description="an object takes no cluster scoring below this")
    shape_check_ratio: float = Field(
        0.5, ge=0, le=1, description="a runner-up within this ratio of the best cluster is told apart by registration"
    )
    reclaim_distance: float = Field(
        0.006, gt=0, description="table-band points this close to an object's points and of its colour join it (m)"
    )
    hold_distance: float = Field(
        0.06, gt=0, description="a closed gripper's TCP this close to an object's points holds it (m)"
    )
    marker_min_points: int = Field(15, ge=1, description="a marker blob needs this many off-colour table points")
    shape_registration: dict[str, Any] = Field(
        default_factory=lambda: {
            "global_method": "none",
            "rotation_grid": 24,
            "refine_top": 2,
            "refinement": "point-to-plane",
            "fine_iterations": 16,
            "polish_margin": 0.0,
        },
        description="parameters of the `registration` fit that tells close candidates apart by shape",
    )
    seed: int = Field(0, description="seed of the RANSAC plane fit and the registration")

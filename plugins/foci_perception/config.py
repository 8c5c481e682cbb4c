"""Parameters of the pose estimators (recipe keys). Light imports only."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator

from foci_core.parts.config import PoseEstimatorConfig

# Bounds of the uniform per-axis noise of the paper's robustness study: (metres, degrees).
NOISE_LEVELS: dict[str, tuple[float, float]] = {
    "mild": (0.005, 2.0),
    "medium": (0.01, 5.0),
    "hard": (0.02, 10.0),
}


class GroundTruthConfig(PoseEstimatorConfig):
    """The simulator's privileged poses; nothing to set."""


class RegistrationConfig(PoseEstimatorConfig):
    voxel_size: float | None = Field(
        None, gt=0, description="Downsampling voxel (m); None: the mesh's diagonal / 40, within [min_voxel, max_voxel]."
    )
    min_voxel: float = Field(0.002, gt=0, description="Smallest automatic voxel (m).")
    max_voxel: float = Field(0.01, gt=0, description="Largest automatic voxel (m).")
    model_points: int = Field(4000, ge=200, description="Points sampled on the mesh surface.")
    min_points: int = Field(15, ge=3, description="Fewer observed points than this: no estimate.")
    global_method: Literal["ransac", "fgr", "both", "none"] = Field(
        "ransac", description="FPFH-based global registration giving hypotheses besides the grid."
    )
    ransac_iterations: int = Field(20000, ge=100, description="RANSAC iterations on FPFH matches.")
    ransac_hypotheses: int = Field(4, ge=1, description="Best distinct RANSAC poses kept.")
    rotation_grid: int = Field(
        48, ge=0, description="Extra hypotheses: rotations spread over SO(3) placed at the observed centroid (0: none)."
    )
    plane_faces: int = Field(
        6,
        ge=0,
        description="Extra hypotheses: each of this many largest planar model faces "
        "laid onto the dominant observed planes (0: none).",
    )
    coarse_iterations: int = Field(12, ge=1, description="Coarse (batched) ICP iterations per hypothesis.")
    refine_top: int = Field(4, ge=1, description="Hypotheses refined by the fine ICP.")
    fine_iterations: int = Field(40, ge=1, description="Fine ICP iterations.")
    refinement: Literal["point-to-plane", "gicp"] = Field(
        "gicp", description="Fine ICP: Generalized ICP (open3d) or point-to-plane with normal-compatible matches."
    )
    polish_margin: float = Field(
        0.02,
        ge=0,
        description="After Generalized ICP, a point-to-plane pass from each result replaces it "
        "where it scores better by more than this (0: off).",
    )
    upright_margin: float = Field(
        0.02,
        ge=0,
        description="Refined poses scoring within this of the best are told apart by "
        "how upright they leave the object (its z axis along world +z): "
        "what a symmetric-looking view cannot decide (0: off).",
    )
    tie_votes: float = Field(
        0.8,
        ge=0,
        le=1,
        description="Where the model has colours of two hues or more and fewer than this share of the "
        "winner's inliers show one of them (the object repainted: its colours no longer say which end "
        "is which), the winner turned by each rotation of its box onto itself is scored too, and the "
        "turns whose shape fits as well (within upright_margin) are given as `info['ties']` (world "
        "poses), for the policy to choose among by what its demos showed (0: off).",
    )
    leader_turns: bool = Field(
        False,
        description="Score the refined leader turned by each rotation of its "
        "bounding box onto itself, so that the upright tie-break "
        "can choose among poses the view cannot tell apart (off by "
        "default: at test time it did not help plug-charger; "
        "recipes/plug-charger.yaml turns it on for its demos' "
        "labels, docs/perception.md).",
    )
    upright_turns: bool = Field(
        True,
        description="Where the refined leader does not stand as modelled (its z "
        "axis over 25 deg off world +z), also score it turned by each "
        "rotation of its bounding box that stands it up, so that the "
        "upright tie-break can choose: a post's two ends look alike "
        "(crank-turn's knob). Implied by leader_turns.",
    )
    inlier_distance: float = Field(1.5, gt=0, description="Inlier distance of the scores, in voxels.")
    robot_occludes: bool = Field(
        True,
        description="The robot's own points (Observation.robot_cloud) hide "
        "what is behind them, as other objects' points do.",
    )
    use_camera: bool = Field(
        True, description="Score coverage and violation from the camera (needs Observation.camera)."
    )
    use_color: bool = Field(
        True,
        description="Multiply the score by colour agreement when the observation has "
        "point colours and the mesh vertex colours of two hues or more "
        "(tells a peg's head from its tail); else geometry only.",
    )
    fit_scale: bool = Field(
        False,
        description="Fit one uniform scale of the model besides its pose (a similarity ICP after "
        "the rigid registration), for objects of another size than their models (the "
        "object-scale perturbation with the shipped models); the estimate's info gives it as "
        "`scale`, and the pose is the scaled model's.",
    )
    scale_range: tuple[float, float] = Field(
        (0.6, 1.5), description="The scales `fit_scale` may fit (the model's size times these)."
    )
    seed: int = Field(0, description="Seed of RANSAC sampling.")

    @field_validator("scale_range")
    @classmethod
    def _scale_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0.0 < v[0] <= 1.0 <= v[1]:
            raise ValueError("scale_range must be [min, max] with 0 < min <= 1 <= max")
        return v


class NoisyConfig(PoseEstimatorConfig):
    base: str = Field("gt", description="The estimator whose poses get noise (any registered name).")
    base_params: dict[str, Any] = Field(default_factory=dict, description="Parameters of `base`.")
    translation: float = Field(
        NOISE_LEVELS["medium"][0], ge=0, description="Bound of the uniform noise on each world axis (m)."
    )
    rotation_deg: float = Field(
        NOISE_LEVELS["medium"][1], ge=0, le=180, description="Bound of the uniform noise about each world axis (deg)."
    )
    seed: int = Field(0, description="Seed of the noise; each object name draws its own stream.")

"""Configs of the policies. Light: pydantic and the model's training config only."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from foci_core.parts.config import PolicyConfig
from foci_core.perception.obstacles import ObservedSceneConfig
from foci_policies.model.config import (
    AugmentationConfig,
    FusionLayers,
    Heads,
    Horizon,
    MaxHorizon,
    NumPoints,
    PoseFeatures,
    TrainingConfig,
    WaypointSpacing,
    WaypointTurnDeg,
    Width,
)


class ComplianceSettings(PolicyConfig):
    """The compliant final approach (`execution.tracking: compliant`): the last stretch of an
    object-object segment in small steps, each checked against the wrist force."""

    final_distance: float = Field(
        0.3,
        gt=0,
        description="the last this much of the segment's tracked path (m) "
        "goes compliantly (the default: all of it, as a peg "
        "meets the walls of its hole from its entry on)",
    )
    step: float = Field(0.002, gt=0, description="TCP travel per step (m)")
    force_limit: float = Field(
        10.0,
        gt=0,
        description="a step that meets more wrist force than this (N, "
        "less its reading at rest before the approach) is taken back",
    )
    search_radius: float = Field(
        0.003,
        ge=0,
        description="sideways search when the tip jams: offsets up to this "
        "far across the approach direction (m); 0: stop at once",
    )
    search_points: int = Field(8, ge=0, description="offsets tried per jam, on a spiral out to search_radius")


class FeedbackSettings(PolicyConfig):
    """Closed loop (`execution.closed_loop`): what the robot sees again while it works, and what
    counts as the world having moved."""

    every_steps: int = Field(
        0,
        ge=0,
        description="while a segment is tracked, see the target and the held "
        "object again every this many control steps (0: only at "
        "each segment's start; each look renders the camera)",
    )
    moved_m: float = Field(
        0.01,
        gt=0,
        description="an object seen this far (m) from where the robot believed "
        "it has moved: its new pose is taken and the rest re-planned",
    )
    turned_deg: float = Field(5.0, gt=0, description="... or turned this much (deg; up to its symmetry)")
    replans: int = Field(3, ge=0, description="at most this many re-plans of one segment's tracked part")
    grasp_turn_deg: float = Field(
        45.0,
        gt=0,
        description="a held object seen again is taken as a parallel grip lets it move: a pivot "
        "about the fingers' closing axis through the TCP, of at most this much (deg)",
    )
    grasp_tilt_deg: float = Field(
        10.0, gt=0, description="... the estimate off that pivot by at most this much turn (deg) ..."
    )
    grasp_shift_m: float = Field(0.015, gt=0, description="... and this much shift (m); else it is refused")
    grasp_slide_m: float = Field(
        0.06,
        ge=0,
        description="... except along a long object's length, where the shift may be this much (m): a "
        "view the fingers cut leaves a prism's place along its length open (only its turn is taken)",
    )
    empty_grasp_width: float = Field(
        0.003,
        ge=0,
        description="fingers closer than this (m) after a grasp: it "
        "closed on nothing, and is tried once more from "
        "the target as seen again",
    )


class ExecutionSettings(PolicyConfig):
    """How predicted TCP poses become robot motion, shared by every policy."""

    closed_loop: bool = Field(
        False,
        description="see the task objects again while working (execution.feedback): "
        "at each segment's start, and every feedback.every_steps while "
        "tracking; where the target or the held object moved, the rest "
        "is re-expressed in its new frame and re-planned; an empty grasp "
        "is tried once more. false: open loop, as the paper",
    )
    feedback: FeedbackSettings = Field(default_factory=FeedbackSettings)

    approach_check: bool = Field(
        True,
        description="no effect: the free move to the first waypoint is always "
        "planned collision-free (kept so that the recipes earlier "
        "versions wrote into run folders still load)",
    )
    retreat_height: float = Field(0.05, ge=0, description="lift after a release (m)")
    approach_from_above: float = Field(
        0.03,
        ge=0,
        le=0.2,
        description="a held object's free move to a segment rises this much where "
        "the arm is, goes to this far above the first waypoint and "
        "descends straight onto it (m; 0: straight there), where the "
        "way from above can be planned",
    )
    way_in: bool = Field(
        True,
        description="a segment whose first waypoint has the held object already inside "
        "its target is entered from outside, along the segment's own line",
    )
    rest_before_contact: bool = Field(
        True,
        description="hold at an object-object segment's first waypoint until "
        "the loaded arm is there, and keep the raise that took",
    )
    symmetry_turns: bool = Field(
        True,
        description="a grasp of a symmetric object, or the place of a held one, "
        "whose path collides or has no IK is tried again turned by "
        "the object's symmetries about the vertical (a cube's quarter "
        "turns), before anything moves",
    )
    partial_push: bool = Field(
        True,
        description="a push whose far end the arm cannot follow (its reach ends "
        "first) is carried as far as it can be, and the task's check "
        "decides; false: such a push fails before the arm moves",
    )
    push_again: int = Field(
        3,
        ge=0,
        le=10,
        description="after a push, what is left of it is pushed again from the object as the "
        "camera sees it at rest, up to this many times (0: one open-loop stroke)",
    )
    push_tolerance: float = Field(
        0.003, gt=0, le=0.05, description="... while the object is more than this short of the push's reach (m)"
    )
    settle_steps: int = Field(10, ge=0, description="steps to hold still at the end of an episode")
    pose_error_translation: float = Field(0.02, gt=0, description="estimate off from gt beyond this (m): pose failure")
    pose_error_rotation_deg: float = Field(10.0, gt=0, description="... or beyond this (deg)")
    planning_scene: Literal["observed", "privileged"] = Field(
        "observed",
        description="obstacles other than the task objects: read off the camera's scene cloud, "
        "or the simulator's true fixtures (upper-bound ablation)",
    )
    observed_scene: ObservedSceneConfig = Field(default_factory=ObservedSceneConfig)
    tracking: Literal["position", "compliant"] = Field(
        "position",
        description="the end of an object-object segment: followed in position as planned (the "
        "paper's), or in small steps that stop at a wrist-force limit and search "
        "sideways when the held object jams (execution.compliance)",
    )
    compliance: ComplianceSettings = Field(default_factory=ComplianceSettings)


class FociPolicyConfig(PolicyConfig):
    """The Foci Policy: predict the interaction segment in the target's frame, then plan."""

    evaluation_settings = (
        "samples",
        "reobserve",
        "execution",
        "training.threads",
        "approach_standoff",
        "in_hand_correction",
    )

    horizon: Horizon
    waypoint_spacing: WaypointSpacing
    waypoint_turn_deg: WaypointTurnDeg
    max_horizon: MaxHorizon
    width: Width
    heads: Heads
    fusion_layers: FusionLayers
    num_points: NumPoints
    voxel_size: float = Field(0.004, gt=0, description="canonical clouds are voxelised at this size (m)")
    sampling: Literal["fps", "random"] = "fps"
    pose_features: PoseFeatures
    samples: int = Field(3, ge=1, description="trajectories drawn per subtask; tried best first until one plans")
    reobserve: bool = Field(False, description="observe and re-estimate poses before each subtask (closed loop)")
    in_hand_correction: bool = Field(
        False,
        description="once the first waypoint of an object-object segment is reached, see the held "
        "object again and correct the rest of the segment by its grasp offset as seen "
        "(a held tool turns in the hand); the paper's execution is open loop",
    )
    labels: Literal["estimated", "privileged"] = Field(
        "estimated",
        description="object poses along the demos: from the pose estimator at the demos' "
        "observations, carried through grasps (the paper's), or the simulator's "
        "recorded tracks (upper-bound ablation)",
    )
    multitask: bool = Field(
        False,
        description="one GOI and one OOI model over all the recipe's tasks, the "
        "instruction selecting the task (the paper's); else one per task",
    )
    gripper_points: int = Field(512, ge=16, description="points of the canonical gripper cloud (GOI source)")
    approach_standoff: float = Field(
        0.0,
        ge=0,
        description="> 0: go to the predicted final pose only, from this far back along the TCP's "
        "approach axis (m), touching the target only on that last straight stretch "
        "(goal-only's approach); 0: the predicted segment's own waypoints",
    )
    training: TrainingConfig = Field(default_factory=TrainingConfig)
    execution: ExecutionSettings = Field(default_factory=ExecutionSettings)

    @model_validator(mode="after")
    def _heads_divide_width(self):
        # checked here, at recipe load, not only when the model is built after the demos
        if self.width % self.heads:
            raise ValueError(f"width {self.width} is not divisible by heads {self.heads}")
        return self


class GoalOnlyConfig(FociPolicyConfig):
    """Foci with n = 1: only the final relative pose (static-goal paradigm)."""

    horizon: int = Field(1, ge=1, le=1, description="fixed at 1: the static goal")
    approach_standoff: float = Field(
        0.05,
        gt=0,
        description="the final pose is approached from this far back along the TCP's approach "
        "axis (m), the stand-off of the scripted experts' grasps and places",
    )


class ReplayConfig(PolicyConfig):
    """The demo's TCP keyframes, carried to the new scene by Generalized ICP of object clouds."""

    evaluation_settings = ("voxel_size", "max_correspondence", "iterations", "execution")

    voxel_size: float = Field(0.004, gt=0)
    max_correspondence: float = Field(0.03, gt=0, description="GICP correspondence distance (m)")
    iterations: int = Field(60, ge=1)
    labels: Literal["estimated", "privileged"] = Field(
        "estimated", description="object poses along the demo for the segmenter: estimated, or recorded (ablation)"
    )
    execution: ExecutionSettings = Field(default_factory=ExecutionSettings)


class KeyframeBCConfig(PolicyConfig):
    """Action-centric baseline: scene cloud -> world-frame TCP keyposes, regressed directly."""

    evaluation_settings = ("execution",)

    width: int = Field(128, ge=8)
    num_points: int = Field(2048, ge=16, description="points of the scene cloud")
    steps: int = Field(3000, ge=1, description="most optimiser steps; fewer when the held-out loss stops improving")
    validate_every: int = Field(50, ge=1, description="steps between held-out checks")
    patience: int = Field(8, ge=1, description="held-out checks without improvement before training stops")
    validation_scenes: int = Field(64, ge=1, description="held-out scenes: the demos under augmentations of their own")
    batch_size: int = Field(8, ge=1)
    lr: float = Field(3e-4, gt=0)
    weight_decay: float = Field(0.01, ge=0)
    seed: int = 0
    augmentation: AugmentationConfig = Field(
        default_factory=AugmentationConfig, description="per-object cloud augmentation, as Foci's training"
    )
    augment_translation: float = Field(0.1, ge=0, description="scene and keyposes shifted together on the table (m)")
    augment_yaw_deg: float = Field(180.0, ge=0, le=180, description="... and turned together about the vertical (deg)")
    labels: Literal["estimated", "privileged"] = Field(
        "estimated", description="object poses along the demos for the segmenter: estimated, or recorded (ablation)"
    )
    execution: ExecutionSettings = Field(default_factory=ExecutionSettings)

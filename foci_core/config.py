"""Typed configuration bases. Every part's config rejects unknown keys (pydantic extra="forbid")."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class PartConfig(BaseModel):
    """Base of every plugin's parameters. Subclass it and add typed fields with defaults.

    Unknown keys are an error, so a misspelt parameter in a recipe never passes silently.
    """

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


class SimulatorConfig(PartConfig):
    pass


class SegmenterConfig(PartConfig):
    pass


class PoseEstimatorConfig(PartConfig):
    pass


class PointCloudEncoderConfig(PartConfig):
    pass


class TextEncoderConfig(PartConfig):
    pass


class GoalHeadConfig(PartConfig):
    pass


class PlannerConfig(PartConfig):
    pass


class EmbodimentConfig(PartConfig):
    pass


class PolicyConfig(PartConfig):
    pass

"""Typed configuration bases. Every part's config, and every recipe section, refuses values that
cannot be meant: unknown keys (pydantic extra="forbid"), infinite or NaN numbers, a boolean
where a number goes (pydantic would read `true` as 1), and integers beyond 2^31 - 1 (no count,
size or seed here is that large; numpy and the simulator refuse such seeds)."""

from __future__ import annotations

import math
import types
import typing
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, ValidationInfo, field_validator

LARGEST_INT = 2**31 - 1


def _admits(annotation: Any) -> set[type]:
    """The plain types among int, float and bool that a field annotation accepts, looking
    through Optional / Union / Annotated and into list items."""
    origin = typing.get_origin(annotation)
    if annotation in (int, float, bool):
        return {annotation}
    if origin in (typing.Union, types.UnionType):
        return set().union(*(_admits(a) for a in typing.get_args(annotation)))
    if origin is typing.Annotated:
        return _admits(typing.get_args(annotation)[0])
    return set()


def _items_of(annotation: Any) -> Any:
    """The item annotation of list[X] / tuple[X, ...] (or None)."""
    origin = typing.get_origin(annotation)
    if origin in (list, tuple, set, frozenset):
        args = [a for a in typing.get_args(annotation) if a is not Ellipsis]
        return args[0] if args else None
    return None


def _check_number(value: Any, accepted: set[type]) -> None:
    if isinstance(value, float) and accepted and not math.isfinite(value):
        raise ValueError(f"expected a finite number, got {value}")
    if isinstance(value, bool):
        if accepted and bool not in accepted:
            raise ValueError(f"expected a number, got the boolean {str(value).lower()}")
    elif (
        (isinstance(value, int) or (isinstance(value, float) and float not in accepted))
        and int in accepted
        and abs(value) > LARGEST_INT
    ):
        raise ValueError(f"{value} is beyond {LARGEST_INT} (2^31 - 1): not a value that can be meant")


class CheckedModel(BaseModel):
    """Strict base of recipe sections and part configs (see the module docstring)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _meant_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        if field is None:
            return value
        _check_number(value, _admits(field.annotation))
        item = _items_of(field.annotation)
        if item is not None and isinstance(value, (list, tuple)):
            accepted = _admits(item)
            for v in value:
                _check_number(v, accepted)
        return value


class PartConfig(CheckedModel):
    """Base of every plugin's parameters. Subclass it and add typed fields with defaults.

    Unknown keys are an error, so a misspelt parameter in a recipe never passes silently; so
    are infinite numbers, booleans where numbers go and absurdly large integers.
    """


class SimulatorConfig(PartConfig):
    pass


class GroundingConfig(PartConfig):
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
    # Parameters (dotted for nested ones) that act only while the policy runs episodes, so an
    # evaluation may change them; every other parameter is fixed by the checkpoint it trained.
    evaluation_settings: ClassVar[tuple[str, ...]] = ()

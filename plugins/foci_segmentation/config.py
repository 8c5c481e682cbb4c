"""Parameters of the segmenters (recipe keys). Light imports only: the registry reads these."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from foci_core.parts.config import SegmenterConfig


class PeltConfig(SegmenterConfig):
    """PELT with an RBF kernel on the normalised signal [v, w, d] of each subtask.

    The penalty handed to the solver is `penalty * ln(n) * 3` for a window of n frames, halved
    for windows shorter than `short_window`; when nothing is found in a window of at least
    `retry_min_frames` frames, it is tried once more at `retry_factor` times that penalty. When
    still nothing is found, the segment is the whole subtask (from the previous subtask's end).
    A change point less than `min_frames` frames before t_g is passed over: it marks where the
    arm slows to rest before the gripper event, not where the interaction begins.
    """

    penalty: float = Field(0.6, ge=0.0, description="beta: larger finds fewer change points")
    min_size: int = Field(3, ge=1, description="shortest piece between change points, in frames")
    jump: int = Field(1, ge=1, description="change points only every `jump` frames (1: any frame)")
    backend: Literal["auto", "exact", "pelt", "kernelcpd"] = Field(
        "auto",
        description="exact (= auto): NumPy dynamic programming, same optimum as pelt; "
        "pelt: ruptures' Python Pelt; kernelcpd: ruptures' C solver (jump 1 only)",
    )
    short_window: int = Field(50, ge=0, description="windows shorter than this get half the penalty")
    min_frames: int = Field(
        10,
        ge=0,
        description="shortest interaction segment, in frames: later "
        "change points (a deceleration before t_g) are passed over; 0: the paper's rule",
    )
    retry_factor: float = Field(0.3, gt=0.0, le=1.0)
    retry_min_frames: int = Field(20, ge=0)

    @model_validator(mode="after")
    def _kernelcpd_needs_unit_jump(self) -> PeltConfig:
        if self.backend == "kernelcpd" and self.jump != 1:
            raise ValueError(
                f"backend 'kernelcpd' searches every frame; jump must be 1, got {self.jump} "
                "(use backend 'pelt' for jump > 1)"
            )
        return self


class FixedConfig(SegmenterConfig):
    """The last `frames` frames before each subtask's end (cut at the previous subtask's end)."""

    frames: int = Field(15, ge=1)


class WholeSubtaskConfig(SegmenterConfig):
    """No parameters: the segment is the whole subtask."""

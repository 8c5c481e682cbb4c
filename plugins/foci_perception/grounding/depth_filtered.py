"""What every grounding of this package that reads depth shares: the picture it reads, filtered
where it is noisy (`foci_core.perception.depth.denoised`, on with `depth_filter`)."""

from __future__ import annotations

from foci_core.perception.depth import denoised
from foci_core.types import CameraFrame

from .config import DepthFilterConfig


class DepthFiltered:
    """Mixin of a grounding whose config is a `DepthFilterConfig`."""

    config: DepthFilterConfig

    def seen(self, frame: CameraFrame) -> CameraFrame:
        """The frame as this grounding reads it: its depth filtered where it is noisy (with
        `depth_filter`). Its points keep their rows, so the found clouds (and a segmentation's
        indices) are rows of it."""
        return denoised(frame) if self.config.depth_filter else frame

"""The report's episode videos: MP4 through imageio's ffmpeg and a GIF preview, linked from report.md."""

from __future__ import annotations

import numpy as np

from foci_core.results.report import write_video


def _frames(count: int = 24, height: int = 48, width: int = 64) -> list[np.ndarray]:
    """A white square crossing a black image, one step per frame."""
    out = []
    for k in range(count):
        frame = np.zeros((height, width, 3), np.uint8)
        frame[10:20, 2 * k : 2 * k + 10] = 255
        out.append(frame)
    return out


def test_video_and_preview_hold_the_frames(tmp_path):
    import imageio.v2 as imageio

    mp4, gif = write_video(tmp_path / "episodes" / "stack-cube-run0-episode0", _frames(), fps=5.0)
    reader = imageio.get_reader(mp4)
    decoded = [f for f in reader]
    assert len(decoded) == 24 and decoded[0].shape == (48, 64, 3)
    assert reader.get_meta_data()["fps"] == 5.0
    # the square moved as drawn (lossy codec: compare where the bright pixels are)
    for k in (0, 12, 23):
        columns = np.nonzero(decoded[k][15, :, 0] > 128)[0]
        assert abs(columns.mean() - (2 * k + 4.5)) < 1.5
    preview = imageio.mimread(gif)
    assert len(preview) == 24 and preview[0].shape[:2] == (24, 32)  # every frame (fps <= 8), half size
    assert write_video(tmp_path / "none", [], fps=5.0) == []


def test_report_links_each_video_preview(tmp_path):
    from foci_core.plugins.registry import load_registry
    from foci_core.recipes.recipe import build_recipe
    from foci_core.results.report import write_report
    from tests import toy_plugins

    registry = load_registry(extra_plugins=[toy_plugins])
    recipe = build_recipe(toy_plugins.TOY_RECIPE, "<test>", registry=registry)
    write_video(tmp_path / "episodes" / "toy-stack-run0-episode0", _frames(8), fps=10.0)
    summary = {
        "recipe": "toy",
        "tasks": {
            "toy-stack": {
                "episodes": 0,
                "runs": 0,
                "success_per_run": [],
                "success_mean": float("nan"),
                "success_std": float("nan"),
                "failures": {},
            }
        },
    }
    text = write_report(tmp_path, recipe, summary).read_text()
    assert (
        "[![toy-stack-run0-episode0](episodes/toy-stack-run0-episode0.gif)](episodes/toy-stack-run0-episode0.mp4)"
        in text
    )

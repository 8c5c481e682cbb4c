"""Load Foci's LeRobot exports with LeRobot's own `LeRobotDataset` and read a frame of each.

Run with a Python that has `lerobot` (docs/lerobot.md), not Foci's:
    python scripts/lerobot_load_check.py DIR [DIR ...] [--frame K] [--png OUT.png]
Prints one line per dataset: frames, episodes, the image's and the action's shape, the task.
--png writes frame K of the first dataset, as LeRobot decoded it from the video.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("roots", nargs="+", type=Path)
    parser.add_argument("--frame", type=int, default=-1, help="Frame to read (default: the last).")
    parser.add_argument("--png", type=Path, default=None)
    # LeRobot's default decoder, torchcodec, loads FFmpeg's shared libraries from the system;
    # PyAV (a LeRobot dependency) brings its own
    parser.add_argument("--video-backend", default="pyav", choices=["pyav", "torchcodec"])
    args = parser.parse_args()

    import lerobot
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from PIL import Image

    for i, root in enumerate(args.roots):
        ds = LeRobotDataset(repo_id=f"foci/{root.name}", root=root, video_backend=args.video_backend)
        k = args.frame if args.frame >= 0 else len(ds) - 1
        item = ds[k]
        image = item["observation.images.front"]
        print(
            f"lerobot {lerobot.__version__}  {root.name}: {len(ds)} frames, {ds.num_episodes} episodes, fps {ds.fps}; "
            f"frame {k}: image {tuple(image.shape)}, state {tuple(item['observation.state'].shape)}, "
            f"action {tuple(item['action'].shape)}, depth {tuple(item['observation.depth'].shape)}, "
            f"shows step {int(item['observation.image_step'])}, task {item['task']!r}"
        )
        if args.png is not None and i == 0:
            pixels = (image.permute(1, 2, 0).numpy() * 255).round().clip(0, 255).astype(np.uint8)
            args.png.parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(pixels).save(args.png)
            print(f"wrote {args.png}")


if __name__ == "__main__":
    main()

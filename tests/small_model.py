"""The small interaction model the model tests train: quick on a CPU, still able to fit."""

SMALL_MODEL = {
    "width": 64,
    "heads": 4,
    "num_points": 256,
    "pointcloud_encoder": {"name": "pointnet2", "params": {"group_size": 32}},
    "text_encoder": {"name": "hash"},
    "goal_head": {"name": "gmm", "params": {"hidden": 128}},
}
FAST = {"lr": 1e-3, "threads": 1, "seed": 0}

# turn-tap (a procedural articulated task, plugins/foci_maniskill/articulated.py) with the settings of the other
# tasks: one demonstration, PELT segments, PointNet++ tokens with masking,
# a 5-component GMM goal head, collision-free planning; 25 unseen episodes x 3 runs.
name: turn-tap
seed: 0
tasks: [turn-tap]
demos: {count: 1, seed: 0}
evaluation: {episodes: 25, runs: 3, seed: 10000}
simulator: {type: maniskill}
segmenter: {type: pelt, penalty: 0.6}
pose_estimator: {type: gt}
pointcloud_encoder: {type: pointnet2}
text_encoder: {type: hash}
goal_head: {type: gmm, components: 5}
planner: {type: fcl-rrt}
embodiment: {type: panda}
policy:
  type: foci
  horizon: 3
  width: 128
  num_points: 2048
  training: {steps: 1500, batch_size: 8, threads: 1}

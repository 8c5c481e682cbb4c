# The suite: every task with the settings the per-task recipes share (each of them is
# `base: suite.yaml` plus its name and task). One demonstration, PELT segments, PointNet++
# tokens, a 5-component GMM goal head, collision-free planning; 25 unseen episodes x 3 runs.
name: suite
seed: 0
tasks: [open-drawer, peg-insertion, place-sphere, plug-charger, poke-cube, pull-cube-tool, stack-cube,
        stack-pyramid, turn-tap]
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

# The default recipe: the whole Foci method on one task, sized for a 2-core CPU machine
# (one demonstration, a small model, a short training run, a few unseen episodes).
# `foci run recipes/quickstart.yaml`; swap any part with --set or `foci ablate`.
name: quickstart
seed: 0
tasks: [stack-cube]
demos: {count: 1, seed: 0}
evaluation: {episodes: 25, runs: 3, seed: 10000, plot_episodes: [0]}
simulator: {type: maniskill}
segmenter: {type: pelt, penalty: 0.6}
pose_estimator: {type: registration}  # model-based; `gt` is the paper's w/ GT-pose upper bound
pointcloud_encoder: {type: pointnet2}
text_encoder: {type: hash}
goal_head: {type: gmm, components: 5}
planner: {type: fcl-rrt}
embodiment: {type: panda}
policy:
  type: foci
  horizon: 3
  width: 64
  heads: 4
  num_points: 512
  samples: 3
  training: {steps: 300, batch_size: 8, lr: 0.0003, threads: 1}

# The main table: every task of the suite with the settings the paper reports its first table
# with, sized for a CPU: one demonstration per task, PELT segments (beta = 0.6), model-based
# pose estimates (registration of the object meshes to the camera's clouds), obstacles read off
# the camera, training labels from the demos' estimated poses, the all-MiniLM sentence encoder,
# a 5-component GMM goal head, collision-free planning; 25 unseen episodes x 3 runs.
# `foci run recipes/suite.yaml`; the baselines and upper bounds: docs/RESULTS.md.
name: suite
seed: 0
tasks: [stack-cube, place-sphere, stack-pyramid, peg-insertion, plug-charger, pull-cube-tool, poke-cube,
        open-drawer, turn-tap]
demos: {count: 1, seed: 0}
evaluation: {episodes: 25, runs: 3, seed: 10000, plot_episodes: [0]}
simulator: {type: maniskill}
segmenter: {type: pelt, penalty: 0.6}
pose_estimator: {type: registration}  # `gt` is the named upper bound ("w/ GT pose")
pointcloud_encoder: {type: pointnet2}
text_encoder: {type: minilm}  # `hash` is the ablation without a language model
goal_head: {type: gmm, components: 5}
planner: {type: fcl-rrt}
embodiment: {type: panda}
policy:
  type: foci
  horizon: 3
  width: 128
  heads: 4
  num_points: 1024
  samples: 3
  labels: estimated  # `privileged`: the simulator's recorded object tracks (ablation)
  execution: {planning_scene: observed}  # `privileged`: the simulator's obstacle list (ablation)
  training: {steps: 600, batch_size: 8, lr: 0.0003, threads: 1}

# cube-on-coaster with the suite's settings (one demonstration, registration poses, labels from
# them, obstacles read off the camera); 10 unseen episodes. `base` is a path relative to this file.
base: ../../recipes/suite.yaml
name: cube-on-coaster
tasks: [cube-on-coaster]
evaluation: {episodes: 10, runs: 1, seed: 10000, plot_episodes: [0]}

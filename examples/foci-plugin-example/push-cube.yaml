# push-cube (this package's task) with the suite's settings (recipes/suite.yaml: one
# demonstration, PELT segments, registration poses, labels from them, obstacles read off the
# camera); 10 unseen episodes. Install the package first: pip install examples/foci-plugin-example
base: ../../recipes/suite.yaml
name: push-cube
tasks: [push-cube]
evaluation: {episodes: 10, runs: 1, seed: 10000, plot_episodes: [0]}

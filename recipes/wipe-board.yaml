# wipe-board alone, with the suite's settings (recipes/suite.yaml: one demonstration, registration
# poses, observed obstacles, estimated labels, MiniLM instructions; 25 unseen episodes x 3 runs).
base: suite.yaml
name: wipe-board
tasks: [wipe-board]
# Waypoints as many as each segment needs, as in recipes/suite-path.yaml.
policy: {horizon: auto}

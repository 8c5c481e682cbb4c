# crank-turn alone, with the suite's settings (recipes/suite.yaml: one demonstration, registration
# poses, observed obstacles, estimated labels, MiniLM instructions; 25 unseen episodes x 3 runs).
base: suite.yaml
name: crank-turn
tasks: [crank-turn]
# A full turn is many waypoints, not three (docs/evaluation.md, "Waypoints per segment").
policy: {horizon: auto}

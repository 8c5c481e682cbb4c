# The path suite: tasks whose success depends on the path, not only on a final pose (a full
# turn of a crank, a ring over a hook's bent tip, either of two slots, three subtasks in one
# episode, a small shape into its hole, a reorientation, a push, a wipe over a whole board).
# The main suite's settings (recipes/suite.yaml); `recipes/suite-all.yaml` runs both suites.
base: suite.yaml
name: suite-path
tasks: [crank-turn, drawer-put, ring-on-hook, either-slot, shape-sort, lift-peg-upright, push-t, wipe-board]
# A full turn or a ring's way over a hook's tip is many waypoints, a grasp two or three: each
# interaction model predicts as many as its longest demonstrated segment needs (docs/evaluation.md,
# "Waypoints per segment"); `policy.horizon=3` is the fixed-horizon ablation.
policy: {horizon: auto}

# The path suite: tasks whose success depends on the path, not only on a final pose (a full
# turn of a crank, a ring over a hook's bent tip, either of two slots, three subtasks in one
# episode, a small shape into its hole, a reorientation, a push). The main suite's settings
# (recipes/suite.yaml); `recipes/suite-all.yaml` runs both suites.
base: suite.yaml
name: suite-path
tasks: [crank-turn, drawer-put, ring-on-hook, either-slot, shape-sort, lift-peg-upright, push-t]

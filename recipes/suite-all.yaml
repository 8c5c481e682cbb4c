# Both suites, the main one (recipes/suite.yaml) and the path one (recipes/suite-path.yaml),
# with the main suite's settings but the path suite's waypoints (a full turn is not three
# points; `policy.horizon=3` is the fixed-horizon ablation): the main table over all tasks.
base: suite.yaml
name: suite-all
tasks: [stack-cube, place-sphere, stack-pyramid, peg-insertion, plug-charger, pull-cube-tool, poke-cube,
        open-drawer, turn-tap,
        crank-turn, drawer-put, ring-on-hook, either-slot, shape-sort, lift-peg-upright, push-t, wipe-board]
policy: {horizon: auto}

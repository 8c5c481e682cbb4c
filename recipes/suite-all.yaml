# Both suites, the main one (recipes/suite.yaml) and the path one (recipes/suite-path.yaml),
# with the main suite's settings: the main table over all tasks.
base: suite.yaml
name: suite-all
tasks: [stack-cube, place-sphere, stack-pyramid, peg-insertion, plug-charger, pull-cube-tool, poke-cube,
        open-drawer, turn-tap,
        crank-turn, drawer-put, ring-on-hook, either-slot, shape-sort, lift-peg-upright, push-t, wipe-board]

# turn-tap (a procedural articulated task, plugins/foci_maniskill/articulated.py) with the suite's
# settings (suite.yaml); `foci recipe show recipes/turn-tap.yaml` prints them resolved.
base: suite.yaml
name: turn-tap
tasks: [turn-tap]

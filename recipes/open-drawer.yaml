# open-drawer (a procedural articulated task, plugins/foci_maniskill/articulated.py) with the suite's
# settings (suite.yaml); `foci recipe show recipes/open-drawer.yaml` prints them resolved.
base: suite.yaml
name: open-drawer
tasks: [open-drawer]

# stack-pyramid with the suite's settings (suite.yaml); `foci recipe show recipes/stack-pyramid.yaml` prints them resolved.
base: suite.yaml
name: stack-pyramid
tasks: [stack-pyramid]

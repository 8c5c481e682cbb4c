# stack-cube with the suite's settings (suite.yaml); `foci recipe show recipes/stack-cube.yaml` prints them resolved.
base: suite.yaml
name: stack-cube
tasks: [stack-cube]

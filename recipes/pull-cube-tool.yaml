# pull-cube-tool with the suite's settings (suite.yaml); `foci recipe show recipes/pull-cube-tool.yaml` prints them resolved.
base: suite.yaml
name: pull-cube-tool
tasks: [pull-cube-tool]

# peg-insertion with the suite's settings (suite.yaml); `foci recipe show recipes/peg-insertion.yaml` prints them resolved.
base: suite.yaml
name: peg-insertion
tasks: [peg-insertion]

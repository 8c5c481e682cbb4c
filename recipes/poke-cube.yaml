# poke-cube with the suite's settings (suite.yaml); `foci recipe show recipes/poke-cube.yaml` prints them resolved.
base: suite.yaml
name: poke-cube
tasks: [poke-cube]

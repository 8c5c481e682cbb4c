# place-sphere with the suite's settings (suite.yaml); `foci recipe show recipes/place-sphere.yaml` prints them resolved.
base: suite.yaml
name: place-sphere
tasks: [place-sphere]

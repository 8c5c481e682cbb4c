# plug-charger with the suite's settings (suite.yaml); `foci recipe show recipes/plug-charger.yaml` prints them resolved.
base: suite.yaml
name: plug-charger
tasks: [plug-charger]

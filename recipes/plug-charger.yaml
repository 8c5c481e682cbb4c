# plug-charger alone, with the suite's settings (recipes/suite.yaml: one demonstration, registration
# poses, observed obstacles, estimated labels, MiniLM instructions; 25 unseen episodes x 3 runs),
# and the compliant final approach: the pins (0.5 mm clearance) meet the receptacle's face a few
# millimetres off their slots, and a search out to 6 mm finds the way in (docs/planning.md).
base: suite.yaml
name: plug-charger
tasks: [plug-charger]
policy:
  execution:
    tracking: compliant
    compliance:
      search_radius: 0.006
      search_points: 96

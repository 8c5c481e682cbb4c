# plug-charger alone, with the suite's settings (recipes/suite.yaml: one demonstration, registration
# poses, observed obstacles, estimated labels, MiniLM instructions; 25 unseen episodes x 3 runs)
# and two of its own, both measured in docs/RESULTS.md ("plug-charger: the compliant search
# widened"): the compliant final approach, whose search out to 6 mm finds the slots (0.5 mm of
# clearance) that the pins meet a few millimetres off (docs/planning.md); and registration that
# scores its leader's quarter turns, since the receptacle's square plate looks the same turned
# (docs/perception.md), which keeps a turned receptacle out of the demos' labels.
base: suite.yaml
name: plug-charger
tasks: [plug-charger]
pose_estimator:
  leader_turns: true
policy:
  execution:
    tracking: compliant
    compliance:
      search_radius: 0.006
      search_points: 96

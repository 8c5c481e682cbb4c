"""Motion planners: Pinocchio kinematics + FCL collision RRT-Connect, and straight joint moves."""

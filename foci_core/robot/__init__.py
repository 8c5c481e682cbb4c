"""Robot descriptions (URDF, SRDF, arm joints, TCP) and their kinematics, shared by the
simulator, the planner and perception (a robot's self-filter): `descriptions`, `kinematics`."""

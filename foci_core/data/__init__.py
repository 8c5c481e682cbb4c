"""Files of demonstrations: Foci's HDF5 demo files (`demofile`), LeRobot datasets (`lerobot_format`), and
what commands share when they read a user's input (`inputs`)."""

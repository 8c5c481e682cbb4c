"""ManiSkill3 / SAPIEN simulator backend with the Franka Panda, and the `relational` task suite."""

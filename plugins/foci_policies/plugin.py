"""Registers the policies (entry point `policies` in the group `foci`).

Only configs are imported here; each policy's module loads when it is built.
"""

from foci_core import hookimpl

from .config import FociPolicyConfig, GoalOnlyConfig, KeyframeBCConfig, ReplayConfig


@hookimpl
def foci_register_policy(register):
    register(
        "foci",
        "foci_policies.foci:FociPolicy",
        config=FociPolicyConfig,
        summary="Foci Policy: object-centric interaction segments, then collision-free planning",
    )
    register(
        "goal-only",
        "foci_policies.foci:FociPolicy",
        config=GoalOnlyConfig,
        summary="Foci with n = 1: only the final relative pose (static-goal paradigm)",
    )
    register(
        "replay",
        "foci_policies.replay:ReplayPolicy",
        config=ReplayConfig,
        summary="Replay: demo TCP keyframes carried to the new scene by Generalized ICP",
    )
    register(
        "keyframe-bc",
        "foci_policies.keyframe_bc:KeyframeBCPolicy",
        config=KeyframeBCConfig,
        summary="Action-centric keyframe regression from the scene cloud (RVT-2 / 3D Diffuser Actor paradigm)",
    )

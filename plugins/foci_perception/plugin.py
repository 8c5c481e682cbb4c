"""Registers this package's parts with Foci (entry point `perception` in the group `foci`).

Only light modules (configs) are imported here; implementations load when a part is built.
"""

from foci_core import hookimpl

from .config import NOISE_LEVELS, GroundTruthConfig, NoisyConfig, RegistrationConfig
from .grounding.config import DepthFilterConfig, ModelSearchConfig


@hookimpl
def foci_register_grounding(register):
    register(
        "render-ids",
        "foci_perception.render_ids:RenderIdsGrounding",
        config=DepthFilterConfig,
        aliases={"gt-masks": {}},
        summary="The renderer's segmentation ids (the 'w/ GT masks' upper bound; privileged)",
    )
    register(
        "model-search",
        "foci_perception.grounding.model_search:ModelSearchGrounding",
        config=ModelSearchConfig,
        summary="The camera alone: robot removed by its model, table plane, clusters searched with "
        "each object's model (size, colour, shape)",
    )


@hookimpl
def foci_register_pose_estimator(register):
    register(
        "gt",
        "foci_perception.groundtruth:GroundTruthEstimator",
        config=GroundTruthConfig,
        aliases={"ground-truth": {}},
        summary="The simulator's privileged object poses (the 'w/ GT Pose' upper bound)",
    )
    register(
        "registration",
        "foci_perception.registration:RegistrationEstimator",
        config=RegistrationConfig,
        summary="Mesh to single-view cloud: FPFH + RANSAC hypotheses, ICP, fitness x coverage score",
    )
    register(
        "noisy",
        "foci_perception.noisy:NoisyEstimator",
        config=NoisyConfig,
        aliases={f"noisy-{level}": {"translation": t, "rotation_deg": r} for level, (t, r) in NOISE_LEVELS.items()},
        summary="Another estimator's poses plus seeded uniform noise per axis (mild/medium/hard)",
    )


@hookimpl
def foci_doctor_checks(probe_devices):
    from foci_core.plugins.doctor import package_check

    return [package_check("open3d", "open3d", "open3d")]


@hookimpl
def foci_run_versions():
    from foci_core.plugins.doctor import versions_of

    return versions_of(["open3d"])

"""Start SAPIEN/ManiSkill on whatever Vulkan device this machine has.

ManiSkill parses a render backend string by splitting on ':', so the SwiftShader device
(`pci:0000:00:00.0`) cannot be named through `render_backend`; `open_env` passes it straight to
SAPIEN instead. Importing this module configures Vulkan before SAPIEN is loaded.
"""

from __future__ import annotations

import functools
import warnings
from typing import Any

from foci_core.errors import EnvironmentProblem
from foci_core.vulkan import configure_vulkan

DRIVER = configure_vulkan()

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # SAPIEN warns when it falls back to its own Vulkan loader
    import sapien  # noqa: E402

import gymnasium as gym  # noqa: E402
import mani_skill.envs  # noqa: E402,F401  (registers ManiSkill's environments)

from .quiet import native_stderr_filtered, quiet_maniskill_logger  # noqa: E402

quiet_maniskill_logger()
import mani_skill.envs.sapien_env as _sapien_env  # noqa: E402
from mani_skill.envs.utils.system.backend import parse_sim_and_render_backend as _ms_parse  # noqa: E402

NO_DEVICE_HINT = (
    "no Vulkan rendering device found (SAPIEN needs one even for physics); "
    "run `foci doctor` to install the SwiftShader driver"
)


def _parse_with_pci(sim_backend: str, render_backend: str):
    if isinstance(render_backend, str) and render_backend.startswith("pci:"):
        info = _ms_parse(sim_backend, "none")
        info.render_device = sapien.Device(render_backend)
        info.render_backend = render_backend
        return info
    return _ms_parse(sim_backend, render_backend)


_sapien_env.parse_sim_and_render_backend = _parse_with_pci


@functools.cache
def pick_render_device(preference: str = "auto") -> str:
    """A render backend string ManiSkill accepts: a CUDA GPU first, else a PCI Vulkan device."""
    candidates = ["cuda", "pci:0"] if preference == "auto" else [preference]
    for name in candidates:
        try:
            with native_stderr_filtered():
                device = sapien.Device(name)
        except RuntimeError:
            continue
        if device.can_render():
            return "sapien_cuda" if name == "cuda" else f"pci:{device.pci_string}"
    if preference != "auto":
        raise EnvironmentProblem(f"render device '{preference}' is not available; use 'auto'. " + NO_DEVICE_HINT)
    raise EnvironmentProblem(NO_DEVICE_HINT)


# reward_mode "none": nothing here reads rewards, and a dense reward costs up to half of every
# step (PegInsertionSide's pose algebra); success comes from evaluate() regardless
MAKE_KWARGS = {"obs_mode": "none", "reward_mode": "none", "control_mode": "pd_joint_pos", "sim_backend": "physx_cpu"}


def open_env(env_id: str, render_device: str = "auto", **kwargs: Any):
    """gym.make on the CPU physics backend with a render device picked for this machine (the
    env id must be registered: a task's runtime names the modules that register its envs)."""
    backend = pick_render_device(render_device)
    try:
        with native_stderr_filtered():
            return gym.make(env_id, **MAKE_KWARGS, render_backend=backend, **kwargs)
    except RuntimeError as exc:
        if "rendering device" in str(exc):
            raise EnvironmentProblem(NO_DEVICE_HINT) from exc
        raise


def settle_heap() -> None:
    """ManiSkill collects garbage at every scene rebuild (`gc.collect()` in `BaseEnv._clear`),
    which with torch, trimesh and the parts loaded scans hundreds of thousands of objects: up to
    a second of every reset. Once a task's first scene stands, everything alive is collected and
    then frozen (`gc.freeze`), so that each later collection scans only what came since
    (milliseconds). What was frozen and later dropped (that first scene) is freed at the next
    task's settling."""
    import gc

    gc.unfreeze()
    gc.collect()
    gc.freeze()


def step_action(env: Any, action: Any) -> None:
    """One control step of a ManiSkill env: its controller and physics, as `env.step` runs them,
    without what `env.step` computes after them for its return value (the task's `evaluate()`,
    observations, reward), which nothing here reads and which costs more than the physics of
    a tabletop step; success is asked of `evaluate()` when it is wanted. The env's step count
    advances as `env.step` advances it."""
    base = env.unwrapped
    base._step_action(action)
    base._elapsed_steps += 1


def supported_robots(env_id: str) -> list[str] | None:
    """The robot uids an env class declares (ManiSkill's SUPPORTED_ROBOTS); None if it says not
    (or the env is not registered yet: a task's runtime registers its envs before it asks)."""
    from mani_skill.utils.registration import REGISTERED_ENVS

    spec = REGISTERED_ENVS.get(env_id)
    supported = getattr(spec.cls, "SUPPORTED_ROBOTS", None) if spec is not None else None
    return [s for s in supported if isinstance(s, str)] if supported else None


def versions() -> dict[str, str]:
    import mani_skill

    return {"sapien": sapien.__version__, "mani_skill": mani_skill.__version__, "vulkan": DRIVER}

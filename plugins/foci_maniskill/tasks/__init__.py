"""The `relational` task suite: which ManiSkill environment each task runs and its subtasks.

Pure data (no SAPIEN import), so `foci tasks` stays fast. `TaskRuntime` adds what the simulator
needs to find each task object in the environment.
"""

from __future__ import annotations

from dataclasses import dataclass

from foci_core.types import GRIPPER, ROBOT_BASE, InteractionKind, SubtaskSpec, TaskSpec

SUITE = "relational"
GOI, OOI = InteractionKind.GOI, InteractionKind.OOI


def _grasp(target: str, what: str, verb: str = "pick up") -> SubtaskSpec:
    return SubtaskSpec(GOI, GRIPPER, target, f"{verb} the {what}", "close")


@dataclass(frozen=True)
class TaskRuntime:
    spec: TaskSpec
    robot_uid: str  # ManiSkill robot: PegInsertionSide/PlugCharger accept only panda_wristcam
    actors: dict[str, str]  # foci object name -> attribute of the ManiSkill env (actor or link)
    # (eye, target) of the front camera where its default place misses a task object on some
    # episodes (checked over 100 seeds by tests/test_camera_views.py); None: the default
    camera: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None


def _task(name, env_id, description, subtasks, actors, robot_uid="panda", symmetries=None, markers=(),
          camera=None):
    spec = TaskSpec(name=name, suite=SUITE, env_id=env_id, description=description,
                    subtasks=tuple(subtasks), objects=tuple(actors), robot="panda",
                    symmetries=dict(symmetries or {}), markers=tuple(markers))
    return TaskRuntime(spec, robot_uid, dict(actors), camera)


RUNTIMES: dict[str, TaskRuntime] = {r.spec.name: r for r in [
    _task("stack-cube", "StackCube-v1", "Stack the red cube on the green cube.",
          [_grasp("cube_a", "red cube"),
           SubtaskSpec(OOI, "cube_a", "cube_b", "stack the red cube on the green cube", "open")],
          {"cube_a": "cubeA", "cube_b": "cubeB"}, symmetries={"cube_a": "cube", "cube_b": "cube"}),
    _task("place-sphere", "PlaceSphere-v1", "Place the blue sphere into the shallow bin.",
          [_grasp("sphere", "blue sphere"),
           SubtaskSpec(OOI, "sphere", "bin", "place the sphere in the bin", "open")],
          {"sphere": "obj", "bin": "bin"}, symmetries={"sphere": "sphere", "bin": "flip-z"}),
    _task("stack-pyramid", "StackPyramid-v1",
          "Put the red cube next to the green cube, then the blue cube on top of both.",
          [_grasp("cube_a", "red cube"),
           SubtaskSpec(OOI, "cube_a", "cube_b", "place the red cube next to the green cube", "open"),
           _grasp("cube_c", "blue cube"),
           SubtaskSpec(OOI, "cube_c", "cube_b", "stack the blue cube on the red and green cubes",
                       "open")],
          {"cube_a": "cubeA", "cube_b": "cubeB", "cube_c": "cubeC"},
          symmetries={"cube_a": "cube", "cube_b": "cube", "cube_c": "cube"}),
    _task("peg-insertion", "PegInsertionSide-v1", "Insert the peg sideways into the hole of the box.",
          [_grasp("peg", "peg"),
           SubtaskSpec(OOI, "peg", "box", "insert the peg into the hole", "none")],
          # the peg's head and tail differ in colour; its square section turns by quarters
          {"peg": "peg", "box": "box"}, robot_uid="panda_wristcam", symmetries={"peg": "quarter-turns-x"},
          camera=((0.75, 0.05, 0.6), (-0.05, 0.05, 0.05))),  # further back: the long box fits the view
    _task("plug-charger", "PlugCharger-v1", "Plug the charger into the wall receptacle.",
          [_grasp("charger", "charger"),
           SubtaskSpec(OOI, "charger", "receptacle", "plug the charger into the receptacle", "none")],
          {"charger": "charger", "receptacle": "receptacle"}, robot_uid="panda_wristcam",
          symmetries={"charger": "flip-x", "receptacle": "flip-x"},
          camera=((0.0, 0.65, 0.7), (-0.05, 0.0, 0.05))),  # from the side: from the front the wall hides the charger
    # Success is decided by a third frame: how close the cube ends to the robot's base.
    _task("pull-cube-tool", "PullCubeTool-v1", "Use the L-shaped tool to pull the cube closer.",
          [_grasp("tool", "L-shaped tool"),
           SubtaskSpec(OOI, "tool", "cube", "pull the cube towards the robot with the tool", "none",
                       moves="cube", goal=ROBOT_BASE, contact_frame="goal")],
          {"tool": "l_shape_tool", "cube": "cube"}, symmetries={"cube": "cube"}),
    # ... and here by the red-white target on the table that the cube must end on.
    _task("poke-cube", "PokeCube-v1", "Grasp the peg and poke the cube into the goal region.",
          [_grasp("peg", "peg"),
           SubtaskSpec(OOI, "peg", "cube", "push the cube to the goal with the peg", "none",
                       moves="cube", goal="goal_region")],
          # PokeCube's peg is one colour end to end: a square prism in shape and looks
          {"peg": "peg", "cube": "cube", "goal_region": "goal_region"},
          symmetries={"peg": "square-prism-x", "cube": "cube"}, markers=("goal_region",),
          camera=((0.85, 0.0, 0.65), (0.05, 0.0, 0.0))),  # further back: the goal lies near the table's edge
    # Articulated tasks (plugins/foci_maniskill/articulated.py): the objects are links. The
    # moving link is held to the end; "open" releases the handle once the joint has moved.
    _task("open-drawer", "FociOpenDrawer-v1", "Pull the drawer out of the cabinet by its handle.",
          [_grasp("drawer", "drawer handle", "grasp"),
           SubtaskSpec(OOI, "drawer", "cabinet", "pull the drawer open", "open")],
          {"drawer": "drawer", "cabinet": "cabinet"}),
    _task("turn-tap", "FociTurnTap-v1", "Turn the tap's lever handle counter-clockwise.",
          [_grasp("tap_handle", "tap handle", "grasp"),
           SubtaskSpec(OOI, "tap_handle", "tap_base", "turn the tap handle", "open")],
          # the lever (a bar on a square hub, one colour) looks the same turned over about its length
          {"tap_handle": "tap_handle", "tap_base": "tap_base"}, symmetries={"tap_handle": "flip-x"}),
]}

TASKS: list[TaskSpec] = [r.spec for r in RUNTIMES.values()]

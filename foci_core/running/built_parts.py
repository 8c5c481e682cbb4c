"""The parts of one recipe, each built once, when first used, from the plugin registry."""

from __future__ import annotations

from typing import Any

from foci_core.errors import PluginError
from foci_core.parts.grounding import Grounder
from foci_core.parts.privileged import GuardedSimulator, grant_part
from foci_core.plugins.registry import PART_KINDS, Registry, get_registry
from foci_core.recipes.recipe import Recipe
from foci_core.types import Demo, TaskSpec


class Parts:
    """The recipe's parts, each built once on first use."""

    def __init__(self, recipe: Recipe, registry: Registry | None = None, shared: dict[str, Any] | None = None):
        self.recipe = recipe
        self.registry = registry or get_registry()
        self._built: dict[str, Any] = dict(shared or {})  # parts built elsewhere (a worker's simulator)
        self._guarded: GuardedSimulator | None = None
        self._guarded_for: Any = None  # the simulator behind `_guarded`
        self._demo_sim: Any = None

    def get(self, kind: str) -> Any:
        if kind not in PART_KINDS:
            raise KeyError(kind)
        if kind not in self._built:
            choice = self.recipe.parts[kind]
            part = self.registry.build(kind, choice.canonical, choice.config)
            grant_part(part)  # the privileged reasons it declares (the `gt` estimator's), no others
            self._built[kind] = part  # before connecting: two parts may use each other
            try:
                part.connect(**{name: self._used(kind, name) for name in part.uses})
            except BaseException:
                del self._built[kind]  # not half-connected for the next caller
                raise
        return self._built[kind]

    def _used(self, kind: str, name: str) -> Any:
        """What a `kind` part that declares `name` in its `uses` receives."""
        if name == "simulator":
            return self.simulator
        if name == "choices":
            return dict(self.recipe.parts)
        if name == "registry":
            return self.registry
        if name in PART_KINDS and name != kind:
            return self.get(name)
        accepted = ", ".join([k for k in PART_KINDS if k != kind] + ["choices", "registry"])
        raise PluginError(
            f"{kind} '{self.recipe.parts[kind].name}' uses '{name}', which is not a part it "
            f"can be given; accepted: {accepted}"
        )

    @property
    def simulator(self) -> GuardedSimulator:
        """The simulator as a policy sees it: true object poses, obstacles and contacts behind
        the guard of `foci_core.parts.privileged`, and every observation's points found by the
        recipe's grounding in the camera's frame."""
        if self._guarded is None or self._guarded_for is not self.get("simulator"):
            self._guarded_for = self.get("simulator")
            self._guarded = GuardedSimulator(self._guarded_for, Grounder(self.get("grounding")))
        return self._guarded

    def grounded_demos(self, demos: list[Demo], task: TaskSpec, where: str = "the demo file") -> list[Demo]:
        """`demos` with each recorded observation grounded by the recipe's grounding, as the
        policy's live observations are (`foci_core.parts.grounding`)."""
        grounder = Grounder(self.get("grounding"))
        return [grounder.demo(d, task, where) for d in demos]

    def true_simulator(self) -> Any:
        """The simulator itself: for collecting demos, scoring and plots, never for a policy."""
        return self.get("simulator")

    def demo_simulator(self) -> Any:
        """The simulator the demos are recorded on: the simulator itself, or (with
        `demos.simulator` settings) one of its own, built once."""
        if self.recipe.demo_simulator is None:
            return self.true_simulator()
        if self._demo_sim is None:
            choice = self.recipe.demo_simulator
            self._demo_sim = self.registry.build("simulator", choice.canonical, choice.config)
        return self._demo_sim

    def __getattr__(self, kind: str) -> Any:
        if kind.startswith("_"):
            raise AttributeError(kind)
        try:
            return self.get(kind)
        except KeyError:
            raise AttributeError(kind) from None

    @property
    def built(self) -> tuple[str, ...]:
        """The kinds of the parts built so far, in `PART_KINDS` order."""
        return tuple(kind for kind in PART_KINDS if kind in self._built)

    def begin_episode(self, seed: int) -> None:
        """Build the parts an episode uses (the simulator, its grounding, the policy and the
        parts it uses: so none starts its random state mid-evaluation) and let each built part
        restart its per-episode state from `seed` (`foci_core.parts.interfaces.Part.begin_episode`).
        A part no other uses is not built."""
        self.get("policy")
        _ = self.simulator  # builds the simulator and the recipe's grounding
        for kind in self.built:
            self._built[kind].begin_episode(seed)

    def close(self) -> None:
        for sim in (self._built.get("simulator"), self._demo_sim):
            if sim is not None:
                sim.close()
        self._demo_sim = None

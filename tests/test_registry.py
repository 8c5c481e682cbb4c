import pytest
from pydantic import ValidationError

from foci_core import hookimpl
from foci_core.errors import PluginError
from foci_core.parts.config import SegmenterConfig
from foci_core.plugins import hookspecs
from foci_core.plugins.registry import KINDS, PART_KINDS, load_registry
from tests import toy_plugins


def test_every_kind_is_registered_through_its_hook(toy_registry):
    # one toy part per kind, each arriving through its own foci_register_<kind> hook
    for kind in PART_KINDS:
        assert toy_registry.names(kind), kind
    assert "toy-stack" in toy_registry.tasks
    assert toy_registry.task("toy-stack").simulator == "toy-sim"


@pytest.mark.parametrize("kind", list(KINDS))
def test_each_hook_registers_its_kind(kind, monkeypatch):
    """Every hookspec is exercised: a plugin with only that hook adds exactly that kind."""
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")
    hook_name = f"foci_register_{KINDS[kind]}"

    class OneHook:
        pass

    setattr(OneHook, hook_name, staticmethod(hookimpl(getattr(toy_plugins, hook_name))))
    registry = load_registry(extra_plugins=[OneHook()])
    if kind == "task":
        assert list(registry.tasks) == ["toy-stack"]
        assert all(not registry.plugins[k] for k in PART_KINDS)
    else:
        assert len(registry.plugins[kind]) == 1
        assert all(not registry.plugins[k] for k in PART_KINDS if k != kind)


CONTRIBUTION_HOOKS = {"foci_register_commands", "foci_doctor_checks", "foci_run_versions"}


def _hookspec_names():
    return {n for n in dir(hookspecs) if n.startswith("foci_") and callable(getattr(hookspecs, n))}


def test_hookspecs_match_kinds():
    assert _hookspec_names() == {f"foci_register_{s}" for s in KINDS.values()} | CONTRIBUTION_HOOKS


def test_aliases_with_presets(toy_registry):
    spec, preset = toy_registry.resolve("segmenter", "window5")
    assert spec.name == "window" and preset == {"frames": 5}
    assert toy_registry.build("segmenter", "window5").config.frames == 5
    assert toy_registry.build("segmenter", "window5", {"frames": 7}).config.frames == 7
    assert toy_registry.resolve("segmenter", "w") == (spec, {})
    assert toy_registry.all_names("segmenter") == ["w", "window", "window5"]


def test_unknown_name_lists_the_kind(toy_registry):
    with pytest.raises(PluginError, match=r"unknown segmenter 'windw'; available: w, window, window5"):
        toy_registry.resolve("segmenter", "windw")
    with pytest.raises(PluginError, match="unknown kind"):
        toy_registry.names("segmentor")


def test_duplicate_name_names_both_distributions(monkeypatch):
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")
    registry = load_registry()
    registry.add_plugin(toy_plugins, "foci-first", "1.0")

    class Clash:
        @staticmethod
        def foci_register_segmenter(register):
            register("window5", toy_plugins.WindowSegmenter, config=toy_plugins.WindowConfig)

    with pytest.raises(
        PluginError, match=r"duplicate segmenter name 'window5': registered by foci-first and by foci-second"
    ):
        registry.add_plugin(Clash, "foci-second", "2.0")


def test_alias_presetting_unknown_parameter_is_rejected(monkeypatch):
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")
    registry = load_registry()

    class Bad:
        @staticmethod
        def foci_register_segmenter(register):
            register(
                "bad", toy_plugins.WindowSegmenter, config=toy_plugins.WindowConfig, aliases={"bad3": {"frame": 3}}
            )

    with pytest.raises(PluginError, match="presets unknown parameter"):
        registry.add_plugin(Bad, "x", "1")


def test_invalid_names_and_configs_are_rejected(monkeypatch):
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")
    registry = load_registry()

    class BadName:
        @staticmethod
        def foci_register_segmenter(register):
            register("Bad Name", toy_plugins.WindowSegmenter)

    with pytest.raises(PluginError, match="invalid name"):
        registry.add_plugin(BadName)

    class BadConfig:
        @staticmethod
        def foci_register_segmenter(register):
            register("ok-name", toy_plugins.WindowSegmenter, config=dict)

    with pytest.raises(PluginError, match="PartConfig"):
        registry.add_plugin(BadConfig)


def test_misspelt_hook_is_an_error(monkeypatch):
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")

    class Typo:
        @hookimpl
        def foci_register_segmentr(self, register):
            pass

    with pytest.raises(PluginError, match="foci_register_segmentr"):
        load_registry(extra_plugins=[Typo()])


def test_lazy_factory_string_and_load_error(toy_registry):
    spec, _ = toy_registry.resolve("policy", "toy-policy")
    assert isinstance(spec.factory, str)
    assert spec.load_factory() is toy_plugins._Unbuildable
    spec.factory = "tests.toy_plugins:Missing"
    with pytest.raises(PluginError, match="cannot be loaded"):
        spec.load_factory()


def test_unknown_parameter_is_an_error(toy_registry):
    with pytest.raises(PluginError, match=r"segmenter 'window': unknown parameter frame; accepted: frames"):
        toy_registry.build("segmenter", "window", {"frame": 3})
    with pytest.raises(PluginError, match=r"segmenter 'window5': parameter frames: .*\(got 0\)"):
        toy_registry.build("segmenter", "window5", {"frames": 0})


def test_autoload_switches(monkeypatch):
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")
    assert load_registry().distributions == {}
    monkeypatch.delenv("FOCI_DISABLE_PLUGIN_AUTOLOAD")
    monkeypatch.setenv("FOCI_PLUGINS", "no-such-entry-point")
    assert load_registry().distributions == {}
    monkeypatch.setenv("FOCI_PLUGINS", "segmentation")
    assert set(load_registry().distributions) <= {"foci"}


def test_summary_defaults_to_docstring(toy_registry):
    assert toy_registry.plugins["segmenter"]["window"].summary == "Last N frames before each subtask end (toy)."
    assert toy_registry.plugins["simulator"]["toy-sim"].summary == "toy simulator"


def test_config_base_forbids_extra():
    class C(SegmenterConfig):
        a: int = 1

    with pytest.raises(ValidationError):
        C(b=2)


def test_every_hook_is_documented_with_its_signature_and_tested():
    """As datasette checks its plugin hooks: each hookspec appears in the plugin guide with its
    exact signature, and the toy plugin implements it (so a test here calls it)."""
    import inspect
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    guide = (root / "docs" / "plugins.md").read_text()
    toy = (root / "tests" / "toy_plugins.py").read_text()
    documented = dict(re.findall(r"`(foci_\w+)\(([^`]*)\)`", guide))
    for name in _hookspec_names():
        params = ", ".join(inspect.signature(getattr(hookspecs, name)).parameters)
        assert name in documented, f"{name} missing from docs/plugins.md"
        assert documented[name] == params, (
            f"docs/plugins.md gives {name}({documented[name]}), the hook is {name}({params})"
        )
        assert f"def {name}(" in toy, f"{name} has no toy implementation under test"
    assert set(documented) <= _hookspec_names(), "docs/plugins.md documents hooks that do not exist"


# ------------------------------------------------------------------ pluggy: order, blocking, tracing


def test_contribution_hooks_are_called_through_pluggy(toy_registry):
    results = toy_registry.call_each("foci_run_versions")
    assert [(info.name, r) for info, r in results] == [("tests.toy_plugins", {"toy-lib": "1.0"})]
    ((info, checks),) = toy_registry.call_each("foci_doctor_checks", probe_devices=False)
    assert checks[0].detail == "not probed"


def test_call_order_and_tryfirst_come_from_pluggy(monkeypatch):
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")

    class First:
        @hookimpl
        def foci_run_versions(self):
            return {"who": "first"}

    class Second:
        @hookimpl
        def foci_run_versions(self):
            return {"who": "second"}

    class Early:
        @hookimpl(trylast=True)
        def foci_run_versions(self):
            return {"who": "trylast"}

    registry = load_registry(extra_plugins=[First(), Second(), Early()])
    # first-registered first (pluggy calls last-registered first); trylast moves as pluggy moves it
    assert [r["who"] for _, r in registry.call_each("foci_run_versions")] == ["trylast", "first", "second"]


def test_foci_plugins_blocks_by_name_and_blocked_plugins_are_not_imported(monkeypatch):
    monkeypatch.setenv("FOCI_PLUGINS", "no:segmentation")
    registry = load_registry()
    assert registry.sources["segmentation"].status == "blocked"
    assert registry.manager.is_blocked("segmentation")
    assert "pelt" not in registry.plugins["segmenter"] and "gt" in registry.plugins["pose_estimator"]
    monkeypatch.setenv("FOCI_PLUGINS", "perception,segmentation,no:segmentation")
    registry = load_registry()
    assert [i.name for i in registry.sources.values() if i.status == "loaded"] == ["perception"]


def test_trace_names_each_hook_and_who_answers(monkeypatch, capsys):
    monkeypatch.setenv("FOCI_PLUGINS", "segmentation")
    monkeypatch.setenv("FOCI_TRACE_PLUGINS", "1")
    load_registry()
    err = capsys.readouterr().err
    assert "[foci plugins] foci_register_segmenter(register) -> segmentation" in err


# ------------------------------------------------------------------ a plugin's faults are its own


def test_a_hook_that_raises_sets_only_that_plugin_aside(monkeypatch):
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")
    registry = load_registry(extra_plugins=[toy_plugins])

    class Boom:
        @staticmethod
        @hookimpl
        def foci_register_segmenter(register):
            register("half-done", toy_plugins.WindowSegmenter)

        @staticmethod
        @hookimpl
        def foci_register_planner(register):
            raise RuntimeError("no planner today")

    from foci_core.plugins.entries import PluginInfo

    registry._load_isolated(Boom, PluginInfo("boom", "foci-boom", "0.3", Boom.__module__))
    (broken,) = registry.broken
    assert broken.name == "boom" and broken.status == "broken"
    assert (
        "plugin 'boom' from foci-boom 0.3 failed in foci_register_planner: RuntimeError: no planner today"
        in broken.error
    )
    assert "half-done" not in registry.plugins["segmenter"]  # what it registered before is forgotten
    assert "window" in registry.plugins["segmenter"]  # the others keep theirs
    assert not registry.manager.has_plugin("boom")


def test_a_part_built_as_the_wrong_type_is_its_plugins_fault(toy_registry):
    from foci_core.errors import PluginFault

    with pytest.raises(
        PluginFault,
        match=r"policy 'toy-policy' \(plugin 'tests.toy_plugins' from \(local\)\) "
        r"built a _Unbuildable, not a foci_core.parts.interfaces.Policy",
    ):
        toy_registry.build("policy", "toy-policy")


def test_a_factory_that_raises_is_its_plugins_fault(monkeypatch):
    from foci_core.errors import PluginFault

    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")

    def explode(config):
        raise ZeroDivisionError("division by zero")

    class Fragile:
        @staticmethod
        @hookimpl
        def foci_register_segmenter(register):
            register("fragile", explode, config=toy_plugins.WindowConfig)

    registry = load_registry(extra_plugins=[Fragile])
    with pytest.raises(PluginFault, match=r"segmenter 'fragile' .* failed to build: ZeroDivisionError"):
        registry.build("segmenter", "fragile")


def test_blame_finds_the_part_whose_code_raised(toy_registry):
    segmenter = toy_registry.build("segmenter", "window")
    try:
        segmenter.segment(None, None)  # demo None: its own code raises
    except AttributeError as exc:
        assert toy_registry.blame(exc).startswith("segmenter 'window' (plugin 'tests.toy_plugins'")
    try:
        {}["missing"]
    except KeyError as exc:
        assert toy_registry.blame(exc) is None  # no plugin code ran: Foci's own fault


def test_every_built_in_part_connect_takes_exactly_what_it_uses():
    """A part gets the other parts it works with as named arguments (`Part.uses` -> `connect`),
    never the whole set: each name it declares is one the pipeline can give, and its `connect`
    takes those names and no others."""
    import inspect

    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    for kind in PART_KINDS:
        for name in registry.names(kind):
            cls = registry.plugins[kind][name].load_factory()
            if not isinstance(cls, type):
                continue
            uses = set(cls.uses)
            assert uses <= (set(PART_KINDS) - {kind}) | {"choices", "registry"}, (kind, name, uses)
            params = {
                p
                for p, v in inspect.signature(cls.connect).parameters.items()
                if v.kind == inspect.Parameter.KEYWORD_ONLY
            }
            if uses:
                assert params == uses, (kind, name, uses, params)


def test_a_part_that_uses_what_no_pipeline_gives_is_named():
    from pathlib import Path

    from foci_core.parts.interfaces import Segmenter
    from foci_core.recipes.recipe import load_recipe
    from foci_core.running.built_parts import Parts

    class Greedy(Segmenter):
        uses = ("weather",)

        def segment(self, demo, task):
            return []

    parts = Parts(load_recipe(Path(__file__).parents[1] / "recipes" / "stack-cube.yaml"))
    parts.registry = type("One", (), {"build": staticmethod(lambda kind, name, config: Greedy())})()
    with pytest.raises(PluginError, match="uses 'weather', which is not a part it can be given; accepted: "):
        parts.get("segmenter")
    assert "segmenter" not in parts._built  # not kept half-connected

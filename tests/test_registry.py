import pytest

from foci_core import hookimpl, hookspecs
from foci_core.config import SegmenterConfig
from foci_core.errors import PluginError
from foci_core.registry import KINDS, PART_KINDS, load_registry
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


def test_hookspecs_match_kinds():
    specs = {n for n in dir(hookspecs) if n.startswith("foci_register_")}
    assert specs == {f"foci_register_{s}" for s in KINDS.values()}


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

    with pytest.raises(PluginError, match=r"duplicate segmenter name 'window5': registered by foci-first and by foci-second"):
        registry.add_plugin(Clash, "foci-second", "2.0")


def test_alias_presetting_unknown_parameter_is_rejected(monkeypatch):
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")
    registry = load_registry()

    class Bad:
        @staticmethod
        def foci_register_segmenter(register):
            register("bad", toy_plugins.WindowSegmenter, config=toy_plugins.WindowConfig,
                     aliases={"bad3": {"frame": 3}})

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

    with pytest.raises(Exception):
        C(b=2)


def test_every_hook_is_documented_and_tested():
    """Like llm's check: each hookspec is in the plugin guide and exercised by a test here."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    guide = (root / "docs" / "plugins.md").read_text()
    toy = (root / "tests" / "toy_plugins.py").read_text()
    for name in (n for n in dir(hookspecs) if n.startswith("foci_register_")):
        assert f"`{name}`" in guide, f"{name} missing from docs/plugins.md"
        assert f"def {name}(" in toy, f"{name} has no toy implementation under test"

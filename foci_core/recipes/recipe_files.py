"""Recipe files as written: YAML read with the place of every value, refused where YAML lets
through what cannot be meant (text that is not UTF-8, a key given twice, a key that is a number
or a boolean), and composed from bases.

Composition: a recipe may start from other recipes and state only what differs,

    base: suite.yaml            # or a list, applied in order: [suite.yaml, fast.yaml]
    name: stack-cube
    tasks: [stack-cube]

Paths are relative to the file that names them. Mappings merge key by key, anything else
(scalars, lists) is replaced; a part whose `type` changes starts afresh (the base's parameters
belong to the other plugin). `name` is never inherited: a recipe without its own is named
after its file.

Every value keeps its origin (`FILE:LINE`, or the `--set` that gave it), which the error
messages and `foci recipe show` print.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from foci_core.errors import RecipeError

Key = tuple[Any, ...]  # a path into the recipe: mapping keys (str) and list indices (int)
BASE_KEY = "base"


@dataclass(frozen=True)
class Origin:
    """Where a value came from: a file and line, or a command-line option."""

    file: str | None = None
    line: int | None = None
    option: str | None = None  # e.g. "--set segmenter.penalty=0.4"

    def __str__(self) -> str:
        if self.option is not None:
            return self.option
        return f"{self.file}:{self.line}" if self.line else str(self.file)


@dataclass
class RawRecipe:
    """A recipe's data before validation, with the origin of every written node."""

    data: dict[str, Any]
    origins: dict[Key, Origin] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)  # the file itself first, then its bases

    def origin_of(self, path: Iterable[Any], exact: bool = False) -> Origin | None:
        """The origin of the value at `path`, or (unless `exact`) of its nearest written parent."""
        key = tuple(str(p) if not isinstance(p, int) else p for p in path)
        if exact:
            return self.origins.get(key)
        for n in range(len(key), -1, -1):
            if key[:n] in self.origins:
                return self.origins[key[:n]]
        return None

    def replace(self, path: Key, value: Any, origin: Origin) -> None:
        """Set the value at `path` (creating mappings on the way) and record its origin; what
        was written below `path` before is gone, and so are its origins."""
        node = self.data
        for i, key in enumerate(path[:-1]):
            child = node.get(key)
            if child is None:
                child = node[key] = {}
                self.origins[tuple(path[: i + 1])] = origin
            elif not isinstance(child, dict):
                parent = ".".join(map(str, path[: i + 1]))
                raise RecipeError(
                    f"{origin}: '{parent}' is {_kind_of(child)}, not a mapping, so it has no key '{path[i + 1]}'"
                )
            node = child
        node[path[-1]] = value
        self.origins = {k: o for k, o in self.origins.items() if k[: len(path)] != tuple(path)}

        def record(value: Any, at: Key) -> None:
            self.origins[at] = origin
            if isinstance(value, dict):
                for k, v in value.items():
                    record(v, at + (k,))

        record(value, tuple(path))


def _kind_of(value: Any) -> str:
    return {
        bool: "a boolean",
        int: "a number",
        float: "a number",
        str: "a string",
        list: "a list",
        type(None): "empty",
    }.get(type(value), type(value).__name__)


# ---------------------------------------------------------------------------- bounded YAML

# A recipe is a few hundred values a few levels deep. These bounds refuse, in one line and in
# milliseconds, what YAML allows and no recipe needs: aliases that expand exponentially (a
# "billion laughs" that would fill the memory), an alias inside what it names (a value that
# contains itself), and nesting so deep that reading it would exhaust Python's stack.
MAX_DEPTH = 64
MAX_VALUES = 100_000


class YamlTooLarge(yaml.YAMLError):
    """YAML that a recipe cannot be (see MAX_DEPTH, MAX_VALUES)."""

    def __init__(self, problem: str, mark: Any = None):
        super().__init__(problem)
        self.problem, self.problem_mark = problem, mark


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing nesting beyond MAX_DEPTH as it composes."""

    def __init__(self, stream: str):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise YamlTooLarge(
                    f"nested more than {MAX_DEPTH} levels deep; a recipe is a few levels deep",
                    self.peek_event().start_mark,
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _expanded_size(root: yaml.Node) -> None:
    """Refuse a node graph that contains itself, or holds more than MAX_VALUES values once its
    aliases are expanded (counted without expanding them)."""
    sizes: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        children = (
            []
            if isinstance(node, yaml.ScalarNode)
            else ([n for pair in node.value for n in pair] if isinstance(node, yaml.MappingNode) else list(node.value))
        )
        if done:
            on_path.discard(key)
            sizes[key] = min(MAX_VALUES + 1, 1 + sum(sizes[id(c)] for c in children))
            if sizes[key] > MAX_VALUES:
                raise YamlTooLarge(
                    f"its aliases (*name) expand to more than {MAX_VALUES} values; a recipe "
                    "has a few hundred: write the values out, or use fewer aliases",
                    node.start_mark,
                )
            continue
        if key in sizes:
            continue
        if key in on_path:
            raise YamlTooLarge(
                "an alias (*name) inside the value it names: that value would contain itself", node.start_mark
            )
        on_path.add(key)
        stack.append((node, True))
        for child in children:
            if id(child) in on_path:
                raise YamlTooLarge(
                    "an alias (*name) inside the value it names: that value would contain itself", child.start_mark
                )
            if id(child) not in sizes:
                stack.append((child, False))


def load_bounded_yaml(text: str) -> tuple[yaml.Node | None, Any]:
    """(root node, data) of one YAML document, within the bounds above; raises yaml.YAMLError
    (YamlTooLarge for what is out of bounds)."""
    loader = _BoundedLoader(text)
    try:
        root = loader.get_single_node()
        if root is None:
            return None, None
        _expanded_size(root)
        return root, loader.construct_document(root)
    finally:
        loader.dispose()


def safe_load_bounded(text: str) -> Any:
    """yaml.safe_load within the bounds above (for every YAML Foci reads)."""
    return load_bounded_yaml(text)[1]


# ---------------------------------------------------------------------------- one file


def _decode(path: Path, raw: bytes) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        byte = raw[exc.start : exc.start + 1].hex()
        raise RecipeError(
            f"{path}:{line}: not UTF-8 text (byte 0x{byte} at offset {exc.start}); save the recipe as UTF-8"
        ) from None


def _walk(node: yaml.Node, path: Key, origins: dict[Key, Origin], source: str) -> None:
    """Record the line of every mapping value and list item, and refuse repeated keys (YAML
    would silently keep the last)."""
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for k_node, v_node in node.value:
            if k_node.tag == "tag:yaml.org,2002:merge":
                continue
            name = str(k_node.value)
            line = k_node.start_mark.line + 1
            if name in seen:
                where = ".".join(map(str, path + (name,)))
                raise RecipeError(
                    f"{source}:{line}: {where}: key given twice (first on line "
                    f"{seen[name]}); YAML would keep only the last, so remove one"
                )
            seen[name] = line
            origins[path + (name,)] = Origin(source, line)
            _walk(v_node, path + (name,), origins, source)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            origins[path + (i,)] = Origin(source, item.start_mark.line + 1)
            _walk(item, path + (i,), origins, source)


def _check_keys(data: Any, path: Key, raw: RawRecipe) -> None:
    """Keys are names: `1:` or `yes:` (YAML reads it as a boolean) cannot be one."""
    if isinstance(data, dict):
        for key, value in data.items():
            if not isinstance(key, str):
                where = raw.origin_of(path + (str(key),)) or raw.origin_of(path)
                shown = ".".join(map(str, path + (key,)))
                hint = " (YAML reads yes/no/on/off/true/false as booleans: quote it)" if isinstance(key, bool) else ""
                raise RecipeError(f"{where}: {shown}: the key {key!r} is {_kind_of(key)}, not a name{hint}")
            _check_keys(value, path + (key,), raw)
    elif isinstance(data, list):
        for i, item in enumerate(data):
            _check_keys(item, path + (i,), raw)


def read_recipe_file(path: str | Path) -> RawRecipe:
    """One file, parsed and checked, its bases not yet applied."""
    path = Path(path)
    if path.is_dir():
        raise RecipeError(f"{path}: is a folder, not a recipe file")
    if not path.is_file():
        raise RecipeError(f"{path}: no such recipe file")
    try:
        text = _decode(path, path.read_bytes())
    except OSError as exc:
        raise RecipeError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    source = str(path)
    try:
        root, data = load_bounded_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise RecipeError(f"{path}{line}: not valid YAML: {problem}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise RecipeError(f"{path}:1: a recipe must be a mapping of sections, got {_kind_of(data)}")
    raw = RawRecipe(data, {(): Origin(source, 1)}, [source])
    if root is not None:
        _walk(root, (), raw.origins, source)
    _check_keys(data, (), raw)
    return raw


# ---------------------------------------------------------------------------- composition


def short_forms_expanded(raw: RawRecipe, part_kinds: Iterable[str]) -> RawRecipe:
    """`segmenter: pelt` -> `segmenter: {type: pelt}`, so merging and overrides see one form."""
    for kind in part_kinds:
        value = raw.data.get(kind)
        if isinstance(value, str):
            raw.data[kind] = {"type": value}
            if (kind,) in raw.origins:
                raw.origins[(kind, "type")] = raw.origins[(kind,)]
    return raw


def merged(base: RawRecipe, child: RawRecipe, part_kinds: Iterable[str]) -> RawRecipe:
    """`child` laid over `base` (see the module docstring for the rules)."""
    part_kinds = set(part_kinds)
    replaced: list[Key] = []

    def merge(old: Any, new: Any, path: Key) -> Any:
        if isinstance(old, dict) and isinstance(new, dict):
            if (
                len(path) == 1
                and path[0] in part_kinds
                and "type" in new
                and old.get("type") not in (None, new["type"])
            ):
                replaced.append(path)
                return copy.deepcopy(new)
            out = copy.deepcopy(old)
            for key, value in new.items():
                out[key] = merge(out[key], value, path + (key,)) if key in out else copy.deepcopy(value)
            return out
        replaced.append(path)
        return copy.deepcopy(new)

    data = merge(base.data, child.data, ())
    kept = {k: o for k, o in base.origins.items() if not any(k[: len(r)] == r for r in replaced if r)}
    return RawRecipe(data, {**kept, **child.origins}, child.files + [f for f in base.files if f not in child.files])


def compose_recipe(path: str | Path, part_kinds: Iterable[str], _chain: tuple[Path, ...] = ()) -> RawRecipe:
    """The file with its bases applied (recursively), `base` removed and `name` its own."""
    part_kinds = tuple(part_kinds)
    path = Path(path)
    raw = short_forms_expanded(read_recipe_file(path), part_kinds)
    chain = _chain + (path.resolve(),)
    bases = raw.data.pop(BASE_KEY, None)
    base_origin = raw.origin_of([BASE_KEY])
    raw.origins = {k: o for k, o in raw.origins.items() if not (k and k[0] == BASE_KEY)}
    if bases is None:
        return raw
    names = [bases] if isinstance(bases, str) else bases
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n.strip() for n in names):
        raise RecipeError(f"{base_origin}: base: expected a recipe file name or a list of them, got {bases!r}")
    combined: RawRecipe | None = None
    for name in names:
        base_path = Path(os.path.normpath(Path(name) if Path(name).is_absolute() else path.parent / name))
        if base_path.resolve() in chain:
            cycle = " -> ".join(str(p.name) for p in chain + (base_path.resolve(),))
            raise RecipeError(f"{base_origin}: base: {name} includes itself ({cycle})")
        if base_path.is_dir():
            raise RecipeError(f"{base_origin}: base: {base_path} is a folder, not a recipe file")
        if not base_path.is_file():
            raise RecipeError(f"{base_origin}: base: no such recipe file {base_path}")
        layer = compose_recipe(base_path, part_kinds, chain)
        layer.data.pop("name", None)  # a base's name names the base, not this recipe
        layer.origins = {k: o for k, o in layer.origins.items() if not (k and k[0] == "name")}
        combined = layer if combined is None else merged(combined, layer, part_kinds)
    return raw if combined is None else merged(combined, raw, part_kinds)

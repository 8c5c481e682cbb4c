"""The code's layout: no import circle among a package's modules (a type-only import under
TYPE_CHECKING aside), no function-level import inside foci_core that could hide one, and no
module past 500 lines in the library packages."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PLUGINS = sorted(p for p in (ROOT / "plugins").iterdir() if (p / "__init__.py").is_file())
PACKAGES = [ROOT / "foci_core", ROOT / "foci_cli", *PLUGINS]
MAX_LINES = 500


def _module_name(path: Path, package: Path) -> str:
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_only(tree: ast.Module) -> set[int]:
    """Line numbers inside `if TYPE_CHECKING:` blocks."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for inner in node.body:
                lines.update(range(inner.lineno, (inner.end_lineno or inner.lineno) + 1))
    return lines


def _targets(node: ast.Import | ast.ImportFrom, current: str, is_package: bool, modules: set[str]) -> list[str]:
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names if alias.name in modules]
    if node.level:
        base = current.split(".")
        base = base[: len(base) - node.level + (1 if is_package else 0)]
        module = ".".join(base + ([node.module] if node.module else []))
    else:
        module = node.module or ""
    out = []
    for alias in node.names:
        if f"{module}.{alias.name}" in modules:
            out.append(f"{module}.{alias.name}")
        elif module in modules:
            out.append(module)
    return out


def import_graph(package: Path) -> tuple[dict[str, set[str]], list[str]]:
    """Module -> modules of the same package it imports; and the function-level ones."""
    files = {_module_name(p, package): p for p in package.rglob("*.py")}
    modules = set(files)
    edges: dict[str, set[str]] = {name: set() for name in files}
    local: list[str] = []
    for name, path in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        skip = _type_only(tree)
        in_functions = {
            id(node)
            for fn in ast.walk(tree)
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef))
            for node in ast.walk(fn)
        }
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and node.lineno not in skip:
                found = [t for t in _targets(node, name, path.name == "__init__.py", modules) if t != name]
                edges[name].update(found)
                if found and id(node) in in_functions:
                    local.append(f"{path.relative_to(package.parent)}:{node.lineno} imports {', '.join(found)}")
    return edges, local


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


@pytest.mark.parametrize("package", PACKAGES, ids=lambda p: p.name)
def test_no_import_circle_among_a_packages_modules(package):
    edges, _ = import_graph(package)
    assert not circles(edges), circles(edges)


def test_foci_core_imports_its_own_modules_at_the_top():
    """A function-level import of a sibling module is how a circle hides; third-party libraries
    imported late (torch, h5py, open3d) are another matter and are allowed."""
    _, local = import_graph(ROOT / "foci_core")
    assert not local, "\n".join(local)


def test_the_circle_check_finds_one(tmp_path):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from pkg.b import x\ny = 1\n")
    (package / "b.py").write_text("def x():\n    from pkg.a import y\n    return y\n")
    edges, local = import_graph(package)
    assert circles(edges) == [["pkg.a", "pkg.b"]]
    assert len(local) == 1 and "imports pkg.a" in local[0]


@pytest.mark.parametrize("package", PACKAGES, ids=lambda p: p.name)
def test_no_module_past_500_lines(package):
    long = [
        f"{path.relative_to(ROOT)}: {n} lines"
        for path in sorted(package.rglob("*.py"))
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    ]
    assert not long, "\n".join(long)

"""Each built-in plugin leans on the core alone: it imports `foci_core` and its own package, never
another plugin's package nor the `foci` command's (`foci_cli`), at module level or inside a
function. What several plugins share lives in the core."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PLUGINS = Path(__file__).resolve().parents[1] / "plugins"
PACKAGES = sorted(p.name for p in PLUGINS.iterdir() if (p / "__init__.py").is_file())
FORBIDDEN_ROOTS = {*PACKAGES, "foci_cli"}


def _imported_roots(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name.split(".")[0]) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module.split(".")[0]))
    return out


@pytest.mark.parametrize("package", PACKAGES)
def test_a_plugin_imports_only_the_core_and_itself(package):
    wrong = [
        f"{path.relative_to(PLUGINS)}:{line} imports {root}"
        for path in sorted((PLUGINS / package).rglob("*.py"))
        for line, root in _imported_roots(path)
        if root in FORBIDDEN_ROOTS - {package}
    ]
    assert not wrong, "\n".join(wrong)


def test_the_check_sees_a_function_level_import(tmp_path):
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from foci_planning.kinematics import RobotKinematics\n")
    assert (2, "foci_planning") in _imported_roots(module)

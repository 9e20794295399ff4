"""The shape of app/routers and api_schemas as a maintainer finds it: no import cycle among
the routers' modules, no module of the app over 600 lines, and api_schemas importing nothing
of the app (clients import it alone)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ROUTERS = ROOT / "app" / "routers"


def imported_routers(path: Path) -> set[str]:
    """The modules of app/routers that ``path`` imports (relative or absolute)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1:
                found |= ({node.module.split(".")[0]} if node.module
                          else {a.name for a in node.names})
            elif node.module == "app.routers":
                found |= {a.name for a in node.names}
            elif node.module and node.module.startswith("app.routers."):
                found.add(node.module.split(".")[2])
        elif isinstance(node, ast.Import):
            found |= {a.name.split(".")[2] for a in node.names
                      if a.name.startswith("app.routers.")}
    return found


def cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``edges`` (module -> the modules it imports), None without."""
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> list[str] | None:
        if node in path:
            return path[path.index(node):] + [node]
        if node in done:
            return None
        for nxt in sorted(edges.get(node, ())):
            found = visit(nxt, path + [node])
            if found:
                return found
        done.add(node)
        return None

    for node in sorted(edges):
        found = visit(node, [])
        if found:
            return found
    return None


class TestCycle:
    """The cycle finder itself, on graphs with and without one."""

    def test_finds_a_cycle(self) -> None:
        assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]

    def test_finds_none_in_a_tree(self) -> None:
        assert cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


class TestRouterModules:
    """app/routers' modules."""

    def test_no_import_cycle(self) -> None:
        modules = {p.stem for p in ROUTERS.glob("*.py")}
        edges = {p.stem: imported_routers(p) & modules for p in ROUTERS.glob("*.py")}
        assert sum(map(len, edges.values())) > 0        # the imports were read
        assert cycle(edges) is None

    def test_no_module_over_600_lines(self) -> None:
        # the whole app, the core included (issue 30), and the schemas
        paths = [*(ROOT / "app").rglob("*.py"), *(ROOT / "api_schemas").glob("*.py")]
        assert len(paths) > 50                          # the tree was found
        for path in paths:
            assert len(path.read_text().splitlines()) <= 600, path.relative_to(ROOT)

    def test_api_schemas_import_nothing_of_the_app(self) -> None:
        for path in (ROOT / "api_schemas").glob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    assert not node.module.startswith("app"), (path.name, node.module)

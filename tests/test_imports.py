"""No two modules of pave_core import each other, directly or round a longer circle (issue 49).

Every import counts, at module level or inside a function: a lazy import hides a circle from the
interpreter, not from a reader, who then cannot take one family without its base or the base
without its families. A family imports its base; nothing imports back (pave_core/sim/families.py
and pave_core/models/encoders/ are the factories one level up).
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pave_core"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported_modules(path: Path, modules: set[str]) -> set[str]:
    """pave_core modules a file imports anywhere in it (`from pkg import name` counts as pkg.name
    when that is a module, else as pkg)."""
    package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for alias in node.names:
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base)
    return {name for name in found if name in modules}


def import_graph() -> dict[str, set[str]]:
    files = {_module_name(path): path for path in PACKAGE.rglob("*.py")}
    modules = set(files)
    graph = {}
    for name, path in files.items():
        imported = _imported_modules(path, modules) - {name}
        if path.name == "__init__.py":  # a package gathering its own submodules is not a circle
            imported = {m for m in imported if not m.startswith(name + ".")}
        graph[name] = imported
    return graph


def find_circle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle of the graph (its modules in order, the first repeated at the end), or None."""
    state: dict[str, str] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (circle := visit(nxt)):
                return circle
        state[node] = "done"
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state and (circle := visit(node)):
            return circle
    return None


def test_find_circle_finds_a_long_one_and_passes_a_tree():
    assert find_circle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_circle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_the_graph_sees_module_and_function_level_imports():
    families = import_graph()["pave_core.sim.families"]
    assert "pave_core.sim.env" in families  # at module level
    assert "pave_core.sim.libero" in families  # inside make_env


def test_pave_core_has_no_import_circle():
    circle = find_circle(import_graph())
    assert circle is None, "import circle: " + " -> ".join(circle)

"""The rooms of the code and what each may import (README, "Where things are").

Every import in services/, api/ and workers/ (module level and inside functions) is read with
`ast`; a room is a package under services/ or one top-level module of it, or api/, workers/.
The test fails on an import between rooms that RULES does not allow and on any circle of
imports between rooms. It also holds the size limits of the project: no module over
MAX_MODULE_LINES lines and no function over MAX_FUNCTION_LINES.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAYERED = ("services", "api", "workers")

# room -> the rooms it may import (besides itself)
_BASE = {"signals", "body", "atomic", "settings", "yaml_files"}
RULES: dict[str, set[str]] = {
    "signals": set(),
    "atomic": set(),
    "settings": set(),
    "yaml_files": set(),
    "formats": _BASE | {"motion"},
    "body": {"signals"},
    "weights": {"atomic", "settings"},
    "result": {"atomic"},
    "motion": _BASE,
    "sensors": _BASE | {"motion"},
    "analysis": _BASE | {"motion", "formats", "sensors", "result"},
    "kinematics": _BASE | {"sensors", "analysis", "weights"},
    "dynamics": _BASE | {"motion", "sensors", "analysis", "kinematics", "weights"},
    "render": _BASE | {"motion", "result"},
    "store": _BASE | {"sensors", "result"},
    "pipeline": _BASE | {"result", "weights", "sensors", "kinematics", "dynamics", "analysis",
                         "render"},
    "lab": _BASE | {"formats", "motion", "sensors", "analysis", "kinematics", "dynamics",
                    "result", "pipeline", "weights"},
    "workers": _BASE | {"result", "weights", "sensors", "kinematics", "pipeline", "store"},
    "api": _BASE | {"result", "weights", "sensors", "analysis", "store", "workers"},
}
RULES["cli"] = set(RULES) - {"cli"}


def room_of(module: str) -> str | None:
    """The room of a dotted module name (None outside the layered packages)."""
    parts = module.split(".")
    if parts[0] in ("api", "workers"):
        return parts[0]
    if parts[0] != "services" or len(parts) < 2:
        return None
    return parts[1]


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported(node: ast.AST) -> list[str]:
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        # `from services import lab` imports the room services.lab
        return [f"{node.module}.{a.name}" for a in node.names]
    return []


def import_graph(root: Path) -> dict[tuple[str, str], list[str]]:
    """(from room, to room) -> the files with such an import, for every .py under root's
    layered packages."""
    edges: dict[tuple[str, str], list[str]] = defaultdict(list)
    for top in LAYERED:
        for path in sorted((root / top).rglob("*.py")):
            here = room_of(_module_name(path, root))
            if here is None:
                continue
            for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
                for name in _imported(node):
                    there = room_of(name)
                    if there is not None and there != here:
                        edges[(here, there)].append(str(path.relative_to(root)))
    return edges


def cycles(edges: dict[tuple[str, str], list[str]]) -> list[list[str]]:
    """The circles of the graph: each strongly connected set of more than one room."""
    succ: dict[str, set[str]] = defaultdict(set)
    for a, b in edges:
        succ[a].add(b)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in succ[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(set(succ) | {b for _, b in edges}):
        if v not in index:
            visit(v)
    return out


def test_no_circle_of_imports_between_rooms() -> None:
    found = cycles(import_graph(ROOT))
    assert not found, f"import circles between rooms: {found}"


def test_every_import_between_rooms_is_allowed() -> None:
    edges = import_graph(ROOT)
    unknown = sorted({r for pair in edges for r in pair} - set(RULES))
    assert not unknown, f"rooms without a rule (add them to RULES and the README map): {unknown}"
    bad = [f"{a} -> {b} ({', '.join(sorted(set(files)))})"
           for (a, b), files in sorted(edges.items()) if b not in RULES[a]]
    assert not bad, "imports a room may not make:\n" + "\n".join(bad)


def test_the_checks_see_a_circle_and_a_lazy_import(tmp_path: Path) -> None:
    (tmp_path / "services" / "alpha").mkdir(parents=True)
    (tmp_path / "services" / "alpha" / "__init__.py").write_text("")
    (tmp_path / "services" / "alpha" / "a.py").write_text("from services.beta import b\n")
    (tmp_path / "services" / "beta.py").write_text(
        "def f():\n    from services import alpha\n    return alpha\n")
    edges = import_graph(tmp_path)
    assert set(edges) == {("alpha", "beta"), ("beta", "alpha")}
    assert cycles(edges) == [["alpha", "beta"]]
    assert cycles({("alpha", "beta"): []}) == []


MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80
# Functions allowed over the limit, each with its reason; the list must stay exact (a listed
# function that shrinks below the limit fails the test until it is taken off).
LONG_FUNCTIONS = {
    # Alembic revisions are frozen history: a revision is never edited once released
    "services/store/migrations/versions/0001_initial_schema.py:upgrade",
}


def long_functions(root: Path, limit: int = MAX_FUNCTION_LINES) -> dict[str, int]:
    """'path:name' -> length in lines (decorators excluded) of each function over `limit`."""
    out = {}
    for top in LAYERED:
        for path in sorted((root / top).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    n = node.end_lineno - node.lineno + 1
                    if n > limit:
                        out[f"{path.relative_to(root)}:{node.name}"] = n
    return out


def test_no_function_over_the_limit() -> None:
    found = long_functions(ROOT)
    new = {k: v for k, v in found.items() if k not in LONG_FUNCTIONS}
    assert not new, f"functions over {MAX_FUNCTION_LINES} lines: {new}"
    stale = sorted(LONG_FUNCTIONS - set(found))
    assert not stale, f"within the limit now, take them off LONG_FUNCTIONS: {stale}"


def test_no_module_over_the_limit() -> None:
    big = {str(p.relative_to(ROOT)): n
           for top in LAYERED for p in sorted((ROOT / top).rglob("*.py"))
           if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}
    assert not big, f"modules over {MAX_MODULE_LINES} lines: {big}"


def test_the_function_check_measures_lengths(tmp_path: Path) -> None:
    (tmp_path / "services").mkdir()
    body = "".join(f"        x{i} = {i}\n" for i in range(80))
    (tmp_path / "services" / "m.py").write_text(
        f"def short():\n    return 1\n\n\nclass C:\n    def long(self):\n{body}")
    assert long_functions(tmp_path) == {"services/m.py:long": 81}

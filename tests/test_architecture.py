"""The package's import graph (every import, those inside functions included) has no cycle, every
module belongs to one of the layers of docs/architecture.md, and a module imports only from its
own layer and the layers below it. The page draws these layers (the mermaid chart and the table
of layer -> packages) and, as arrows, only imports the code has."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "lerobot_drail"
ARCHITECTURE = ROOT / "docs" / "architecture.md"

# The layers, bottom first, each with the module prefixes (under lerobot_drail) that make it up;
# "" is the package itself (lerobot_drail/__init__.py: the registrations and __version__).
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("io", ("io",)),
    ("blocks", ("blocks",)),
    ("methods", ("policies", "rewards")),
    ("tasks", ("tasks", "experts")),
    ("package", ("",)),
    ("data", ("data",)),
    ("runs", ("runs",)),
    ("training", ("training",)),
    ("publishing", ("publishing",)),
    ("commands", ("scripts", "sweep")),
]
RANK = {name: rank for rank, (name, _) in enumerate(LAYERS)}


def _modules(package: Path = PACKAGE) -> dict[str, Path]:
    modules = {}
    for path in package.rglob("*.py"):
        parts = list(path.relative_to(package).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path  # "" is the package itself
    return modules


def _import_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    modules = _modules(package)

    def resolve(name: str) -> str | None:
        if name == "lerobot_drail":
            return ""
        if not name.startswith("lerobot_drail."):
            return None
        name = name.removeprefix("lerobot_drail.")
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or ""

    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        package_parts = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text())):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = ["lerobot_drail", *package_parts[: len(package_parts) - node.level + 1]]
                    stem = ".".join(base + ([node.module] if node.module else []))
                else:
                    stem = node.module or ""
                names = [stem] + [f"{stem}.{alias.name}" for alias in node.names]
            for name in names:
                target = resolve(name)
                if target is not None and target != module:
                    graph[module].add(target)
    return graph


def layer_of(module: str) -> str | None:
    """The layer a module (dotted, relative to lerobot_drail; "" the package) belongs to."""
    for name, prefixes in LAYERS:
        for prefix in prefixes:
            if module == prefix or (prefix and module.startswith(prefix + ".")):
                return name
    return None


def layer_edges(graph: dict[str, set[str]]) -> set[tuple[str, str]]:
    """(importing layer, imported layer) for every import between two layers."""
    return {
        (layer_of(module), layer_of(target))
        for module, targets in graph.items()
        for target in targets
        if layer_of(module) != layer_of(target)
    }


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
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
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _reachable(arrows: set[tuple[str, str]], start: str) -> set[str]:
    """The layers a path of arrows leads to from `start`."""
    seen: set[str] = set()
    todo = [start]
    while todo:
        node = todo.pop()
        for a, b in arrows:
            if a == node and b not in seen:
                seen.add(b)
                todo.append(b)
    return seen


def _drawing() -> tuple[list[str], set[tuple[str, str]], dict[str, tuple[set[str], set[str]]]]:
    """What docs/architecture.md draws: the layers (its first mermaid chart's subgraphs, top
    first), the arrows between them, and its table's rows (layer -> packages, layers imported)."""
    text = ARCHITECTURE.read_text()
    chart = re.search(r"```mermaid\n(.*?)```", text, re.S).group(1)
    drawn = re.findall(r"^\s*subgraph (\w+)\[", chart, re.M)
    arrows = set(re.findall(r"^\s*(\w+) --> (\w+)\s*$", chart, re.M))
    table: dict[str, tuple[set[str], set[str]]] = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| ") and cells[0] in RANK and len(cells) >= 3:
            packages = re.findall(r"`lerobot_drail/([\w/.]*)`", cells[1])
            table[cells[0]] = (
                {"" if p == "__init__.py" else p.removesuffix("/").replace("/", ".") for p in packages},
                set(re.findall(r"\w+", cells[2])) & set(RANK),
            )
    return drawn, arrows, table


def test_the_graph_sees_late_imports():
    graph = _import_graph()
    # scripts/eval.py imports evaluation inside its command function.
    assert "runs.evaluation" in graph["scripts.eval"]
    assert "training.run" in graph["training.online"]


def test_no_import_cycles():
    assert _cycles(_import_graph()) == []


def test_a_cycle_is_found():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_every_module_belongs_to_a_layer():
    assert [m for m in sorted(_modules()) if layer_of(m) is None] == []


def test_imports_only_run_downward():
    def rank(module: str) -> int:
        return RANK.get(layer_of(module), -1)  # a module outside the layers: see the test above

    upward = [
        f"{module} ({layer_of(module)}) -> {target} ({layer_of(target)})"
        for module, targets in sorted(_import_graph().items())
        for target in sorted(targets)
        if rank(target) > rank(module) >= 0
    ]
    assert upward == []


def test_the_page_draws_these_layers_and_the_imports_between_them():
    drawn, arrows, table = _drawing()
    edges = layer_edges(_import_graph())
    assert drawn == [name for name, _ in reversed(LAYERS)]  # top first
    # The table: each layer's packages, and every layer it imports directly.
    assert table == {name: (set(prefixes), {b for a, b in edges if a == name}) for name, prefixes in LAYERS}
    # The chart: every arrow is an import the code has, and every import between two layers
    # follows a path of arrows.
    assert sorted(arrows - edges) == []
    assert sorted((a, b) for a, b in edges if b not in _reachable(arrows, a)) == []

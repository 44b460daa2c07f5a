"""The house drawn from the code's own imports: pipeline < models < train < eval < experiments. A floor
imports only the floors below it, and no module imports itself through others (no circle). Every
import counts, those written inside functions too (tests and benchmarks stand outside the house)."""
import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FLOORS = ("pipeline", "models", "train", "eval", "experiments")


def modules() -> dict[str, Path]:
    found = {}
    for floor in FLOORS:
        for f in (REPO / floor).rglob("*.py"):
            parts = list(f.relative_to(REPO).with_suffix("").parts)
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return found


def graph() -> dict[str, set[str]]:
    mods = modules()

    def owner(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    edges = {}
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {owner(a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                found |= {owner(f"{base}.{a.name}") or owner(base) for a in node.names}
        edges[name] = found - {None, name}
    return edges


def floor(module: str) -> int:
    return FLOORS.index(module.split(".")[0])


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while (w := stack.pop()) != v:
                on.discard(w)
                comp.append(w)
            on.discard(v)
            if comp:
                out.append(sorted([v, *comp]))

    for v in edges:
        if v not in index:
            visit(v)
    return out


def test_no_floor_imports_a_higher_one():
    edges = graph()
    upward = sorted((m, d) for m, ds in edges.items() for d in ds if floor(d) > floor(m))
    assert not upward, f"imports from a lower floor up: {upward}"


def test_no_import_circle():
    assert not cycles(graph())


def test_the_checks_see_an_upward_import_and_a_circle():
    edges = {"pipeline.a": {"models.b"}, "models.b": {"pipeline.a"}, "eval.c": set()}
    assert [(m, d) for m, ds in edges.items() for d in ds if floor(d) > floor(m)] == [("pipeline.a", "models.b")]
    assert cycles(edges) == [["models.b", "pipeline.a"]]
    real = graph()                     # module-level and in-function imports of the real code are seen
    assert "pipeline.io" in real["models.hub"] and "models.voltron" in real["models.networks"]

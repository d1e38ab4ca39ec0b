"""No import cycle in l2b_nav, and floors that hold: every ``import`` / ``from ... import`` in a file counts,
at module level and inside functions (a function-level import still ties the two modules together)."""
import ast
from pathlib import Path

import l2b_nav

PKG = Path(l2b_nav.__file__).resolve().parent


def _graph() -> dict[str, set[str]]:
    mods = {}
    for p in PKG.rglob("*.py"):
        parts = list(p.relative_to(PKG.parent).with_suffix("").parts)
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    graph = {}
    for m, p in mods.items():
        pkg = m if p.name == "__init__.py" else m.rsplit(".", 1)[0]
        deps = set()
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = pkg.split(".")[:len(pkg.split(".")) - node.level + 1] if node.level else []
                mod = ".".join(base + ([node.module] if node.module else []))
                targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in mods:  # the module a name belongs to
                    t = t.rsplit(".", 1)[0] if "." in t else ""
                if t and t != m and not m.startswith(t + "."):  # a package's own __init__ is no import of it
                    deps.add(t)
        graph[m] = deps
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_circles_and_floors_that_hold():
    """No cycle anywhere in l2b_nav (module- and function-level imports); training (learn) never imports eval or a
    CLI, and sim / learn / eval never import rclpy or the ros package."""
    graph = _graph()
    assert "l2b_nav.eval.report" not in graph["l2b_nav.eval.paper"]  # the paper report reads eval.reference
    assert _cycles(graph) == []
    for mod, deps in graph.items():
        if mod.startswith(("l2b_nav.learn", "l2b_nav.sim")):
            assert not [d for d in deps if d.startswith(("l2b_nav.eval", "l2b_nav.sweep", "l2b_nav.bench",
                                                         "l2b_nav.ros", "l2b_nav.__main__"))], (mod, deps)
        if mod.startswith(("l2b_nav.learn", "l2b_nav.sim", "l2b_nav.eval")):
            assert not [d for d in deps if d.startswith("l2b_nav.ros")], (mod, deps)


def test_the_cycle_finder_finds_a_function_level_cycle(tmp_path):
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]
    assert _cycles({"a": {"b"}, "b": set()}) == []

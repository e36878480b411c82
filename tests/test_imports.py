"""The package's import graph has no cycle: data flows one way (docs/design.md, "sim/").

Every ``import``/``from ... import`` statement inside ``rich_ocp`` counts, at module level or
inside a function (a lazy import is still a dependency). ``from pkg import name`` is an edge to
the submodule ``pkg.name`` when that is a module, else to the package ``pkg``; relative
imports are resolved."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "rich_ocp"


def _modules() -> dict[str, Path]:
    mods = {}
    for p in PKG.rglob("*.py"):
        rel = p.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = p
    return mods


def import_graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        package = name if is_pkg else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[:len(base) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                for a in node.names:
                    sub = f"{mod}.{a.name}"
                    targets.append(sub if sub in mods else mod)
            for t in targets:
                while t and t not in mods:          # `import rich_ocp.sim.loop as x` etc.
                    t = t.rpartition(".")[0]
                if t and t.startswith("rich_ocp") and t != name:
                    graph[name].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_inside_rich_ocp():
    g = import_graph()
    assert len(g) > 20 and "rich_ocp.sim.loop" in g
    assert cycles(g) == [], cycles(g)


def test_the_cycle_detector_finds_a_cycle():
    g = import_graph()
    g["rich_ocp.sim.schema"] = set(g["rich_ocp.sim.schema"]) | {"rich_ocp.sim.loop"}
    g["rich_ocp.sim.loop"] = set(g["rich_ocp.sim.loop"]) | {"rich_ocp.sim.schema"}
    assert any({"rich_ocp.sim.loop", "rich_ocp.sim.schema"} <= set(c) for c in cycles(g))


def test_sim_does_not_import_the_ocp():
    g = import_graph()
    sim = {m for m in g if m.startswith("rich_ocp.sim")}
    assert not any(t.startswith("rich_ocp.ocp") for m in sim for t in g[m])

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


# --------------------------------------------------------------------------------------
# Private names stay in their module
# --------------------------------------------------------------------------------------
def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _defined_private_names(tree: ast.AST) -> set[str]:
    """The private names a module defines: its functions, classes and assigned names (at any
    level, class bodies included), its parameters, and the attributes it assigns
    (``x._name = ...``, ``self._name: T = ...``)."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            out.add(node.attr)
        elif isinstance(node, ast.arg):
            out.add(node.arg)
        elif isinstance(node, ast.alias) and node.asname:
            out.add(node.asname)
    return {n for n in out if _is_private(n)}


def private_uses(trees: dict[str, ast.AST], packages: set[str]) -> list[str]:
    """Uses of another module's private name, as ``module:line: what``: ``from m import _x`` of
    a package module, and ``obj._x`` / ``getattr(obj, "_x")`` where ``_x`` is defined by some
    other package module and not by the using one (``trees``: module name -> parsed source;
    ``packages``: the names among them that are packages, for relative imports)."""
    defined = {m: _defined_private_names(t) for m, t in trees.items()}
    everywhere = set().union(*defined.values()) if defined else set()
    out = []
    for name, tree in trees.items():
        package = name if name in packages else name.rpartition(".")[0]
        own = defined[name]
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[:len(base) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                if mod in trees and mod != name:
                    out += [f"{name}:{node.lineno}: from {mod} import {a.name}" for a in node.names
                            if _is_private(a.name)]
            elif isinstance(node, ast.Attribute) and _is_private(node.attr):
                if node.attr in everywhere and node.attr not in own:
                    out.append(f"{name}:{node.lineno}: {ast.unparse(node)}")
            elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                  and node.func.id in ("getattr", "setattr", "hasattr", "delattr") and len(node.args) >= 2
                  and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str)
                  and _is_private(node.args[1].value) and node.args[1].value in everywhere
                  and node.args[1].value not in own):
                out.append(f"{name}:{node.lineno}: {ast.unparse(node)}")
    return sorted(out, key=lambda s: (s.split(":")[0], int(s.split(":")[1]), s))


def _package_trees() -> tuple[dict[str, ast.AST], set[str]]:
    mods = _modules()
    return ({m: ast.parse(p.read_text(), str(p)) for m, p in mods.items()},
            {m for m, p in mods.items() if p.name == "__init__.py"})


def test_no_private_name_crosses_a_module_boundary():
    trees, packages = _package_trees()
    assert private_uses(trees, packages) == []


def test_the_private_name_check_finds_each_kind_of_use():
    src = {
        "pkg.a": "_LIMIT = 3\nclass A:\n    def __init__(self):\n        self._n = 0\n    def _step(self):\n"
                 "        return self._n\ndef _helper():\n    return A()._step()\n",
        "pkg.b": "from pkg.a import _helper, A\nfrom . import a as mod\n\ndef f(x):\n    return x._n + mod._LIMIT\n"
                 "\ndef g(x):\n    return getattr(x, '_step')()\n",
        "pkg.c": "from .a import _LIMIT\n",
    }
    trees = {m: ast.parse(s) for m, s in src.items()}
    found = private_uses(trees, {"pkg"})
    assert found == ["pkg.b:1: from pkg.a import _helper", "pkg.b:5: mod._LIMIT", "pkg.b:5: x._n",
                     "pkg.b:8: getattr(x, '_step')", "pkg.c:1: from pkg.a import _LIMIT"], found
    assert private_uses({"pkg.a": trees["pkg.a"]}, {"pkg"}) == []      # inside its module: fine

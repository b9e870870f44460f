"""The layers of fricjax: every import points down, and no two modules import each other.

Every import of every module of ``fricjax`` (subpackages included: ``fricjax.identify``,
``fricjax.tune``, ``fricjax.sweep``, ``fricjax.app``, ...) is read with :mod:`ast`, function-local
imports included, and resolved to the module it names (``from fricjax import demo`` names the
module ``fricjax.demo``; ``from fricjax.design.lmi import verify`` names ``fricjax.design.lmi``).
The test fails

* on an **upward** import: a module importing one of a higher layer (:data:`LAYERS`), and
* on an **import cycle** between modules (a strongly connected group of two or more), whether
  the imports are at the top or inside functions.

The layers (docs/architecture.md): 0 the core (friction models, plant, sensor, references,
controllers, simulate, loop models, LMI, formats); 1 what uses the core (identification, tuning,
sweeps, the fair comparison ``fricjax.compare``); 2 the application (the ``fricjax`` command,
demo, reproduce, docs generator).
"""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import fricjax

#: module-name prefix -> layer (the longest matching prefix wins; a module of fricjax not
#: named here is core)
LAYERS = {
    "fricjax": 0,
    "fricjax.identify": 1,
    "fricjax.tune": 1,
    "fricjax.sweep": 1,
    # the fair comparison: tunes through fricjax.tune and scores through fricjax.sweep, so it
    # sits beside them; the application (demo, reproduce) only calls it and prints
    "fricjax.compare": 1,
    # the design chain (synthesize, tune, sweep every kind under the same rules) and what it
    # reads and writes: an identified joint's templates, the report
    "fricjax.design_chain": 1,
    "fricjax.design_report": 1,
    "fricjax.user_joint": 1,
    "fricjax.app": 2,
    "fricjax.__main__": 2,
}
NAMES = {0: "core", 1: "identify/tune/sweep", 2: "application"}


def layer(mod: str) -> int:
    best = max((p for p in LAYERS if mod == p or mod.startswith(p + ".")), key=len)
    return LAYERS[best]


def modules() -> dict:
    """``{module name: source path}`` of every module of fricjax and its subpackages."""
    out = {"fricjax": Path(fricjax.__file__)}
    todo = [fricjax]
    for sub in ("fricjax.identify", "fricjax.tune"):  # installed from identify/ and tune/
        todo.append(importlib.import_module(sub))
    while todo:
        pkg = todo.pop()
        out[pkg.__name__] = Path(pkg.__file__)
        for m in pkgutil.iter_modules(pkg.__path__):
            name = f"{pkg.__name__}.{m.name}"
            if m.ispkg:
                todo.append(importlib.import_module(name))
            else:
                out[name] = Path(m.module_finder.path) / f"{m.name}.py"
    return out


def imports_of(mod: str, path: Path, known) -> set:
    """The fricjax modules that ``mod`` imports anywhere in its source."""
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "fricjax"}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = mod.split(".") if is_pkg else mod.split(".")[:-1]
                parts = parts[: len(parts) - (node.level - 1)]
                base = ".".join(parts + ([node.module] if node.module else []))
            if base.split(".")[0] != "fricjax":
                continue
            for a in node.names:
                full = f"{base}.{a.name}"
                out.add(full if full in known else base)
    # ``import fricjax.a.b`` names module fricjax.a.b; keep only names that are modules
    resolved = set()
    for m in out:
        while m not in known and "." in m:
            m = m.rsplit(".", 1)[0]
        if m != mod:
            resolved.add(m)
    return resolved


def graph() -> dict:
    mods = modules()
    return {m: imports_of(m, p, mods) for m, p in mods.items()}


def upward(g: dict) -> list:
    return sorted(
        f"{a} ({NAMES[layer(a)]}) imports {b} ({NAMES[layer(b)]})"
        for a, deps in g.items()
        for b in deps
        if layer(b) > layer(a)
    )


def cycles(g: dict) -> list:
    """Strongly connected groups of two or more modules (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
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

    for v in sorted(g):
        if v not in index:
            visit(v)
    return sorted(out)


def test_no_upward_import():
    bad = upward(graph())
    assert not bad, "imports must point down (docs/architecture.md):\n" + "\n".join(bad)


def test_no_import_cycle():
    g = graph()
    bad = cycles(g)
    lines = []
    for comp in bad:
        edges = [f"{a} -> {b}" for a in comp for b in sorted(g[a]) if b in comp]
        lines.append(", ".join(edges))
    assert not bad, "import cycles (function-local imports count):\n" + "\n".join(lines)


def test_the_walk_sees_function_local_imports_and_the_rules_catch_bad_graphs(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from fricjax import demo\n    import fricjax.app.cli as c\n")
    known = {"fricjax", "fricjax.demo", "fricjax.app", "fricjax.app.cli", "fricjax.m"}
    assert imports_of("fricjax.m", src, known) == {"fricjax.demo", "fricjax.app.cli"}
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert not cycles({"a": {"b"}, "b": set()})
    assert upward({"fricjax.friction": {"fricjax.tune.tuner"}})
    assert upward({"fricjax.tune.tuner": {"fricjax.app.demo"}})
    assert upward({"fricjax.compare": {"fricjax.app.demo"}})
    assert upward({"fricjax.friction": {"fricjax.compare"}})
    assert not upward({"fricjax.app.demo": {"fricjax.compare"}})
    assert not upward({"fricjax.app.demo": {"fricjax.tune.tuner", "fricjax.friction"}})
    g = graph()
    assert "fricjax.friction" in g and any(m.startswith("fricjax.identify.") for m in g)


def test_functions_and_modules_stay_small():
    """docs/architecture.md: no function over 120 lines, no module over 700 (issue 23)."""
    long = []
    for mod, path in modules().items():
        src = path.read_text()
        if len(src.splitlines()) > 700:
            long.append(f"{mod}: {len(src.splitlines())} lines")
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 120:
                    long.append(f"{mod}.{node.name}: {n} lines")
    assert not long, "split these (docs/architecture.md):\n" + "\n".join(long)

"""No import circle in ``src/`` or ``benchmarks/``: every import counts (module level,
function-local and ``TYPE_CHECKING`` blocks), read with ``ast`` without importing anything."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def module_names(folder: Path, package: str | None) -> dict[str, Path]:
    """Module name -> file, for a package folder (``package`` its name) or a flat folder of
    scripts (``package=None``: each file a top-level module, as on ``sys.path``)."""
    names = {}
    for p in sorted(folder.rglob("*.py")):
        parts = list(p.relative_to(folder).with_suffix("").parts)
        if package is not None:
            parts = [package, *parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = p
    return names


def import_graph(names: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the modules of ``names`` it imports (anywhere in its source)."""

    def known(name: str) -> str | None:
        while name and name not in names:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for mod, path in names.items():
        is_pkg = path.name == "__init__.py"
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    here = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    here = here[:len(here) - (node.level - 1)]
                    base = ".".join([*here, base] if base else here)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in names else base
                           for a in node.names]
            else:
                continue
            edges |= {t for t in map(known, targets) if t and t != mod}
        graph[mod] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        found.append(sorted(comp))
    return found


def test_no_import_circle_in_the_package():
    graph = import_graph(module_names(ROOT / "src" / "mmcsim", "mmcsim"))
    assert len(graph) > 50
    assert cycles(graph) == []


def test_no_import_circle_in_the_benchmarks():
    graph = import_graph(module_names(ROOT / "benchmarks", None))
    assert "icount" in graph and "icount_setup" in graph["icount"]
    assert cycles(graph) == []


def test_a_planted_circle_is_found(tmp_path):
    """A local import back from a submodule, and a ``TYPE_CHECKING`` one, are circles."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg.sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text("def f():\n    from .. import c\n")
    (pkg / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                              "    from pkg.a import x\n")
    (pkg / "d.py").write_text("import pkg.a\n")
    graph = import_graph(module_names(pkg, "pkg"))
    assert graph["pkg.sub.b"] == {"pkg.c"} and graph["pkg.d"] == {"pkg.a"}
    assert cycles(graph) == [["pkg.a", "pkg.c", "pkg.sub.b"]]
    (pkg / "c.py").write_text("x = 1\n")
    assert cycles(import_graph(module_names(pkg, "pkg"))) == []

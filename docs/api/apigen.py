"""Generate the API reference pages of mmcsim (one page per module) at build time.

Called by ``docs/conf.py`` on ``builder-inited``; writes ``docs/api/generated/<module>.rst``
(not committed; rewritten only when their text changes, so incremental builds stay fast).

Every public module (no dotted part starts with ``_``; ``mmcsim.__main__`` excepted) gets one
page: its docstring, a summary table, then the functions (compiled numba functions included:
their dispatchers carry the Python function's docstring and signature), classes (with their
public methods and properties) and constants it *defines*. Names a module only re-exports (the
package namespaces ``mmcsim.refcalc``, ``mmcsim.plant``, ... and the lazy top level
``mmcsim.run``, ...) are listed in a table that links to the defining module, and recorded in
:data:`ALIASES` so that cross-references written with the short public path
(``:func:`mmcsim.refcalc.method_matrix```) resolve to the documented object.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
from pathlib import Path
from types import ModuleType

#: Public path -> documented (defining) path, filled by :func:`generate`.
ALIASES: dict[str, str] = {}

#: Order of the top-level API index (the rest follows alphabetically).
PACKAGE_ORDER = ["mmcsim", "mmcsim.api", "mmcsim.refcalc", "mmcsim.methods", "mmcsim.plant",
                 "mmcsim.control",
                 "mmcsim.faults", "mmcsim.sim", "mmcsim.studies", "mmcsim.results",
                 "mmcsim.plots", "mmcsim.io", "mmcsim.sweep", "mmcsim.config", "mmcsim.cli",
                 "mmcsim.validation", "mmcsim.records"]

#: Constants whose value repr is longer than this are shown without their value.
MAX_VALUE_REPR = 90


def public_modules(package: str = "mmcsim") -> list[str]:
    """Dotted names of the public modules of ``package``, the package first.

    Parameters
    ----------
    package : str
        Top-level package.

    Returns
    -------
    list of str
    """
    pkg = importlib.import_module(package)
    names = [package]
    for info in pkgutil.walk_packages(pkg.__path__, prefix=package + "."):
        if not any(p.startswith("_") for p in info.name.split(".")[1:]):
            names.append(info.name)
    return names


def _is_numba(obj) -> bool:
    return hasattr(obj, "py_func") and type(obj).__module__.startswith("numba")


def _home(obj) -> str | None:
    target = obj.py_func if _is_numba(obj) else obj
    return getattr(target, "__module__", None)


def _import_froms(mod: ModuleType) -> dict[str, str]:
    """``name -> "module.name"`` of the module's top-level ``from X import name`` statements."""
    try:
        tree = ast.parse(inspect.getsource(mod))
    except (OSError, TypeError):
        return {}
    out = {}
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                out[a.asname or a.name] = f"{node.module}.{a.name}"
    return out


def _assigned(mod: ModuleType) -> list[str]:
    """Public names bound by top-level assignments of the module, in source order."""
    try:
        tree = ast.parse(inspect.getsource(mod))
    except (OSError, TypeError):
        return []
    names = []
    for node in tree.body:
        targets = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, ast.AnnAssign) and node.value is not None:
            targets = [node.target]
        for t in targets:
            for n in ast.walk(t):
                if isinstance(n, ast.Name) and not n.id.startswith("_") and n.id != "__all__":
                    names.append(n.id)
    return list(dict.fromkeys(names))


def _classify(mod: ModuleType):
    """Split a module's public names into what it defines and what it re-exports."""
    has_all = hasattr(mod, "__all__")
    lazy = getattr(mod, "_API", {}) if mod.__name__ == "mmcsim" else {}
    froms = _import_froms(mod)
    assigned = set(_assigned(mod))
    names = list(mod.__all__) if has_all else [n for n in vars(mod) if not n.startswith("_")]
    functions, classes, data, reexports = [], [], [], []
    for name in names:
        if name in lazy:
            obj = getattr(importlib.import_module(lazy[name]), name)
            reexports.append((name, _canonical(obj, f"{lazy[name]}.{name}")))
            continue
        if name == "__version__":
            continue
        obj = getattr(mod, name, None)
        if inspect.ismodule(obj):
            continue
        home = _home(obj) if (inspect.isfunction(obj) or inspect.isclass(obj)
                              or _is_numba(obj)) else None
        if home is not None:
            if home == mod.__name__:
                (classes if inspect.isclass(obj) else functions).append(name)
            elif has_all and home.startswith("mmcsim"):
                reexports.append((name, _canonical(obj, froms.get(name))))
            continue
        # data: defined here if assigned here; re-exported if imported from another module
        if name in froms and name not in assigned:
            if has_all:
                reexports.append((name, _resolve_data(froms[name])))
        elif name in assigned:
            data.append(name)
    return functions, classes, data, reexports


def _canonical(obj, fallback: str | None) -> str:
    target = obj.py_func if _is_numba(obj) else obj
    mod, qual = getattr(target, "__module__", None), getattr(target, "__qualname__", None)
    if mod and qual:
        return f"{mod}.{qual}"
    return fallback or repr(obj)


def _resolve_data(path: str) -> str:
    """Follow ``from X import name`` chains of a constant to the module that assigns it."""
    for _ in range(10):
        modname, name = path.rsplit(".", 1)
        try:
            mod = importlib.import_module(modname)
        except ImportError:
            return path
        nxt = _import_froms(mod).get(name)
        if nxt is None or name in _assigned(mod):
            return path
        path = nxt
    return path


def _value_option(obj) -> str:
    try:
        r = repr(obj)
    except Exception:  # pragma: no cover - a repr that fails is shown without value
        return "   :no-value:\n"
    return "   :no-value:\n" if len(r) > MAX_VALUE_REPR or "\n" in r else ""


def _relative(name: str, modname: str) -> str:
    """``name`` relative to the page's current module, as autosummary wants it.

    The summary lines then resolve short references in that module's context.
    """
    return name[len(modname) + 1:] if name.startswith(modname + ".") else name


def _table(entries: list[str]) -> str:
    body = "".join(f"   {e}\n" for e in entries)
    return f".. autosummary::\n   :nosignatures:\n\n{body}\n"


def module_page(modname: str, submodules: list[str]) -> str:
    """The reStructuredText of one module's page.

    Parameters
    ----------
    modname : str
        Dotted module name.
    submodules : list of str
        Its direct public submodules (a package's toctree).

    Returns
    -------
    str
    """
    mod = importlib.import_module(modname)
    functions, classes, data, reexports = _classify(mod)
    title = f"``{modname}``"
    out = [f"{title}\n{'=' * len(title)}\n\n",
           f".. automodule:: {modname}\n   :no-members:\n\n"]
    if reexports:
        for name, canon in reexports:
            ALIASES[f"{modname}.{name}"] = canon
        out.append(".. rubric:: Namespace\n\n")
        out.append(f"Importable as ``{modname}.<name>``; documented where they are "
                   "defined.\n\n")
        out.append(_table([f"~{_relative(canon, modname)}" for _, canon in reexports]))
    if submodules:
        out.append(".. rubric:: Modules\n\n")
        out.append(_table([_relative(s, modname) for s in submodules]))
        out.append(".. toctree::\n   :hidden:\n\n"
                   + "".join(f"   {s}\n" for s in submodules) + "\n")
    if functions or classes:
        out.append(".. rubric:: Summary\n\n")
        out.append(_table(classes + functions))
    if classes:
        out.append("Classes\n-------\n\n")
        for n in classes:
            out.append(f".. autoclass:: {modname}.{n}\n   :members:\n   :show-inheritance:\n\n")
    if functions:
        out.append("Functions\n---------\n\n")
        for n in functions:
            out.append(f".. autofunction:: {modname}.{n}\n\n")
    if data:
        out.append("Constants\n---------\n\n")
        for n in data:
            out.append(f".. autodata:: {modname}.{n}\n{_value_option(getattr(mod, n))}\n")
    return "".join(out)


def _write(path: Path, text: str) -> None:
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)


def generate(out_dir: Path, package: str = "mmcsim") -> list[str]:
    """Write one page per public module into ``out_dir`` and the package index.

    Parameters
    ----------
    out_dir : Path
        Folder of the generated pages (created).
    package : str
        Top-level package.

    Returns
    -------
    list of str
        The module names documented.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    mods = public_modules(package)
    ALIASES.clear()
    for m in mods:
        children = [s for s in mods if s.rsplit(".", 1)[0] == m and s != m]
        if m == package:
            children = []  # the top-level page lists the API, the index lists the packages
        _write(out_dir / f"{m}.rst", module_page(m, children))
    top = [m for m in mods if m.count(".") <= 1]
    ordered = [m for m in PACKAGE_ORDER if m in top] + sorted(set(top) - set(PACKAGE_ORDER))
    # included by docs/api/index.rst (.inc: not a page of its own)
    _write(out_dir / "packages.inc", ".. toctree::\n   :maxdepth: 1\n\n"
           + "".join(f"   generated/{m}\n" for m in ordered))
    stale = {p.stem for p in out_dir.glob("*.rst")} - set(mods)
    for s in stale:
        (out_dir / f"{s}.rst").unlink()
    return mods

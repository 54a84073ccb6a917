"""Docstrings match signatures: every public function documents each parameter by its name.

A public callable of mmcsim is a function, a compiled numba function (checked through its
``py_func``), a class (its constructor's parameters, documented in the class docstring) or a
public method of a public class, found in every importable module whose dotted name has no part
starting with ``_`` (``mmcsim.__main__`` excepted: importing it runs the command line). A
module's public names are its ``__all__`` when it has one, otherwise the names without a leading
underscore that the module itself defines (imports are checked where they are defined).

The rules, in the numpydoc convention that the docs build renders (``docs/conf.py``):

1. the callable has a docstring;
2. every parameter of its signature (``self``/``cls`` excepted; ``*args``/``**kwargs`` may be
   written with or without the stars) appears in a ``Parameters`` or ``Other Parameters``
   section — a parameter left out is an error;
3. every name in those sections is a parameter of the signature — a misnamed, stale or
   invented parameter is an error, and so is a name documented twice.

A callable without parameters needs no ``Parameters`` section. ``ALLOWED`` lists the known
exceptions, each with the reason; the lead clears them. ``python tests/test_docstrings.py``
prints every finding (also the allowed ones).

The checker is tested on synthetic functions (a missing, a misnamed, a duplicated parameter, a
missing docstring, a numba function, a class), so the suite-wide test cannot pass vacuously.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re
import sys
from collections.abc import Iterator
from types import ModuleType

import pytest

#: Sections whose entries are parameters of the signature.
PARAM_SECTIONS = ("Parameters", "Other Parameters")
#: Every numpydoc section header (any of them ends a parameter section).
SECTIONS = ("Parameters", "Other Parameters", "Returns", "Yields", "Receives", "Raises",
            "Warns", "Warnings", "See Also", "Notes", "References", "Examples", "Attributes",
            "Methods", "Keyword Arguments", "Summary", "Extended Summary")

#: Known findings: "qualified name" -> reason. Empty: every public function documents its
#: parameters. test_allow_list_is_not_stale fails as soon as an entry passes or disappears.
ALLOWED: dict[str, str] = {}


# --------------------------------------------------------------------------- parsing

def documented_parameters(doc: str | None, sections: tuple[str, ...] = PARAM_SECTIONS
                          ) -> list[str]:
    """Names of the entries of the ``Parameters`` and ``Other Parameters`` sections.

    Parameters
    ----------
    doc : str or None
        A numpydoc docstring (raw ``__doc__``; indentation is removed here).
    sections : tuple of str
        The sections whose entries are returned.

    Returns
    -------
    list of str
        The names in order of appearance, stars stripped, ``a, b : float`` giving ``a`` and
        ``b``; empty when there is no such section.
    """
    if not doc:
        return []
    lines = inspect.cleandoc(doc).splitlines()
    names: list[str] = []
    section = None
    i = 0
    while i < len(lines):
        line = lines[i]
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if (line.strip() in SECTIONS and re.fullmatch(r"\s*-{3,}\s*", nxt)
                and len(line) - len(line.lstrip()) == 0):
            section = line.strip()
            i += 2
            continue
        if section in sections and line.strip() and not line[0].isspace():
            head = line.split(" : ", 1)[0].rstrip(":").strip()
            for name in head.split(","):
                name = name.strip().lstrip("*").strip()
                if name:
                    names.append(name)
        i += 1
    return names


def signature_parameters(obj) -> list[str] | None:
    """The parameter names that a docstring of ``obj`` must document.

    Parameters
    ----------
    obj : callable
        A function, a numba dispatcher (its ``py_func`` is inspected), a class (its
        constructor) or a method.

    Returns
    -------
    list of str or None
        Names without stars and without ``self``/``cls``; None when no signature is available.
    """
    target = getattr(obj, "py_func", obj)
    try:
        sig = inspect.signature(target)
    except (TypeError, ValueError):
        return None
    names = []
    for i, p in enumerate(sig.parameters.values()):
        if i == 0 and p.name in ("self", "cls"):
            continue
        names.append(p.name)
    return names


def check_callable(obj, doc: str | None = None, fields_as_parameters: bool = False
                   ) -> list[str]:
    """Problems of one callable's docstring against its signature.

    Parameters
    ----------
    obj : callable
        What is checked (see :func:`signature_parameters`).
    doc : str, optional
        The docstring to check; default ``obj.__doc__`` (for a numba dispatcher, that of its
        ``py_func`` when the dispatcher has none).
    fields_as_parameters : bool
        For a dataclass or named tuple, whose constructor takes exactly its fields: entries
        of an ``Attributes`` section document constructor parameters too (an attribute that
        is not a field must then be an attribute of the class, e.g. a property).

    Returns
    -------
    list of str
        One message per problem; empty when the docstring matches.
    """
    if doc is None:
        doc = getattr(obj, "__doc__", None) or getattr(getattr(obj, "py_func", None),
                                                       "__doc__", None)
    if not doc or not doc.strip():
        return ["no docstring"]
    params = signature_parameters(obj)
    if params is None:
        return []
    documented = documented_parameters(doc)
    attributes = documented_parameters(doc, ("Attributes",)) if fields_as_parameters else []
    problems = []
    missing = [p for p in params if p not in documented and p not in attributes]
    if missing:
        problems.append(f"parameter(s) not documented: {', '.join(missing)}")
    unknown = [d for d in documented if d not in params]
    unknown += [a for a in attributes if a not in params and not hasattr(obj, a)]
    if unknown:
        problems.append(f"documented name(s) not in the signature: {', '.join(unknown)} "
                        f"(signature: {', '.join(params) or 'none'})")
    both = documented + attributes
    dupes = sorted({d for d in both if both.count(d) > 1})
    if dupes:
        problems.append(f"documented more than once: {', '.join(dupes)}")
    return problems


def _class_problems(cls: type) -> list[str]:
    # the constructor's parameters are documented in the class docstring (numpydoc); a class
    # whose __init__ is inherited from outside mmcsim and takes nothing needs only a docstring
    doc = cls.__doc__
    if (cls.__init__ is object.__init__ and cls.__new__ is object.__new__) or getattr(
            cls, "_is_protocol", False):  # a typing.Protocol describes, it is not constructed
        return [] if doc and doc.strip() else ["no docstring"]
    if not (doc and doc.strip()):
        return ["no docstring"]
    init = cls.__dict__.get("__init__")
    if init is not None and init.__doc__ and documented_parameters(init.__doc__):
        return check_callable(cls, init.__doc__)  # documented on __init__ instead
    return check_callable(cls, doc, fields_as_parameters=_has_field_constructor(cls))


def _has_field_constructor(cls: type) -> bool:
    # dataclasses (generated __init__) and named tuples: constructor parameters == fields
    if dataclasses.is_dataclass(cls):
        fields = [f.name for f in dataclasses.fields(cls) if f.init]
        return signature_parameters(cls) == fields
    return issubclass(cls, tuple) and hasattr(cls, "_fields")


# --------------------------------------------------------------------------- discovery

def _is_numba(obj) -> bool:
    return hasattr(obj, "py_func") and type(obj).__module__.startswith("numba")


def public_modules(package: str = "mmcsim") -> list[ModuleType]:
    """Every importable module of ``package`` whose dotted name has no private part.

    Parameters
    ----------
    package : str
        Top-level package name.

    Returns
    -------
    list of module
    """
    pkg = importlib.import_module(package)
    mods = [pkg]
    for info in pkgutil.walk_packages(pkg.__path__, prefix=package + "."):
        parts = info.name.split(".")
        if any(p.startswith("_") for p in parts[1:]):
            continue
        mods.append(importlib.import_module(info.name))
    return mods


def _public_names(mod: ModuleType) -> list[str]:
    if hasattr(mod, "__all__"):
        return list(mod.__all__)
    return [n for n in vars(mod) if not n.startswith("_")]


def _defined_here(obj, mod: ModuleType) -> bool:
    target = getattr(obj, "py_func", obj)
    return getattr(target, "__module__", None) == mod.__name__


def public_callables(package: str = "mmcsim") -> Iterator[tuple[str, object, type | None]]:
    """Yield ``(qualified name, callable, owner class or None)`` for the public API.

    Parameters
    ----------
    package : str
        Top-level package name.

    Yields
    ------
    tuple
        Each public function, numba function, class and public method once, named by the
        module that defines it.
    """
    seen: set[int] = set()
    for mod in public_modules(package):
        has_all = hasattr(mod, "__all__")
        for name in _public_names(mod):
            if mod.__name__ == package and name in getattr(mod, "_API", {}):
                continue  # lazy top-level aliases: checked where they are defined
            obj = getattr(mod, name, None)
            if obj is None or id(obj) in seen:
                continue
            is_fn = inspect.isfunction(obj) or _is_numba(obj)
            if not (is_fn or inspect.isclass(obj)):
                continue
            if not has_all and not _defined_here(obj, mod):
                continue
            home = getattr(getattr(obj, "py_func", obj), "__module__", "") or ""
            if not home.startswith(package):
                continue
            seen.add(id(obj))
            qual = f"{home}.{getattr(obj, '__qualname__', name)}"
            yield qual, obj, None
            if inspect.isclass(obj):
                for mname, member in vars(obj).items():
                    if mname.startswith("_"):
                        continue
                    if isinstance(member, (staticmethod, classmethod)):
                        member = member.__func__
                    if inspect.isfunction(member) and id(member) not in seen:
                        seen.add(id(member))
                        yield f"{qual}.{mname}", member, obj


def all_problems(package: str = "mmcsim") -> dict[str, list[str]]:
    """Every public callable of ``package`` with a problem, and its problems.

    Parameters
    ----------
    package : str
        Top-level package name.

    Returns
    -------
    dict
        Qualified name -> list of messages.
    """
    out = {}
    for qual, obj, owner in public_callables(package):
        if inspect.isclass(obj):
            probs = _class_problems(obj)
        else:
            probs = check_callable(obj)
            if owner is not None and probs == ["no docstring"]:
                # a method that overrides a documented base method inherits its docstring
                base = next((getattr(b, qual.rsplit(".", 1)[1], None) for b in owner.__mro__[1:]
                             if qual.rsplit(".", 1)[1] in vars(b)), None)
                if base is not None and base.__doc__:
                    probs = check_callable(obj, base.__doc__)
        if probs:
            out[qual] = probs
    return out


# --------------------------------------------------------------------------- the test

def test_public_docstrings_match_signatures():
    problems = all_problems()
    bad = {k: v for k, v in problems.items() if k not in ALLOWED}
    assert not bad, "docstrings that do not match their signatures:\n" + "\n".join(
        f"  {k}: {'; '.join(v)}" for k, v in sorted(bad.items()))


def test_allow_list_is_not_stale():
    problems = all_problems()
    stale = sorted(k for k in ALLOWED if k not in problems)
    assert not stale, f"allowed entries that now pass (remove them from ALLOWED): {stale}"


def test_discovery_finds_the_public_api():
    names = {q for q, _, _ in public_callables()}
    # the top-level API, a numba kernel, a class, a method and a package-level function
    for q in ("mmcsim.api.run", "mmcsim.api.scenario", "mmcsim.api.load",
              "mmcsim.refcalc.vertical.ac_additive_reference",
              "mmcsim.results.result.Result", "mmcsim.results.result.Result.plot",
              "mmcsim.sim.simulate.simulate", "mmcsim.refcalc.sequences.abc_to_seq"):
        assert q in names, q
    assert len(names) > 150


# ---- the checker itself, on synthetic callables: each broken docstring must be reported

def _good(a, b=1, *args, c, **kwargs):
    """Do something.

    Parameters
    ----------
    a : float
        First.
    b : int, optional
        Second.
    *args : float
        More.
    c : str
        Keyword.
    **kwargs
        Options.

    Returns
    -------
    float
    """


def _missing(a, b):
    """Do something.

    Parameters
    ----------
    a : float
        First.

    Returns
    -------
    b : float
        A returned value named like the parameter does not count as documenting it.
    """


def _misnamed(x_ref, y):
    """Do something.

    Parameters
    ----------
    x_rfe : float
        Misspelt.
    y : float
        Second.
    """


def _duplicated(a, b):
    """Do something.

    Parameters
    ----------
    a, b : float
        Both.
    b : float
        Again.
    """


def _combined(a, b):
    """Do something.

    Parameters
    ----------
    a, b : float
        Both on one line.
    """


def _undocumented(a):
    return a


def _no_params():
    """Return nothing; needs no Parameters section."""


class _GoodClass:
    """A class.

    Parameters
    ----------
    gain : float
        The gain.
    """

    def __init__(self, gain):
        self.gain = gain


class _BadClass:
    """A class whose docstring forgot its constructor's parameter."""

    def __init__(self, gain):
        self.gain = gain


def test_checker_accepts_a_matching_docstring():
    assert check_callable(_good) == []
    assert check_callable(_combined) == []
    assert check_callable(_no_params) == []
    assert _class_problems(_GoodClass) == []
    assert documented_parameters(_good.__doc__) == ["a", "b", "args", "c", "kwargs"]


def test_checker_fails_on_an_omitted_parameter():
    assert check_callable(_missing) == ["parameter(s) not documented: b"]


def test_checker_fails_on_a_misnamed_parameter():
    probs = check_callable(_misnamed)
    assert any("not documented: x_ref" in p for p in probs)
    assert any("not in the signature: x_rfe" in p for p in probs)


def test_checker_fails_on_a_duplicate_and_a_missing_docstring():
    assert check_callable(_duplicated) == ["documented more than once: b"]
    assert check_callable(_undocumented) == ["no docstring"]
    assert _class_problems(_BadClass) == ["parameter(s) not documented: gain"]


def test_checker_reads_numba_functions_through_py_func():
    numba = pytest.importorskip("numba")
    good = numba.njit(_combined)  # lazy: nothing is compiled
    assert check_callable(good) == []
    broken = numba.njit(_missing)
    assert check_callable(broken) == ["parameter(s) not documented: b"]
    # a real compiled public function of mmcsim is seen with its Python signature
    from mmcsim.refcalc.vertical import vertical_power_phase
    assert signature_parameters(vertical_power_phase) == [
        "U_diff", "U_sum", "I_sum", "I_s", "U0dc", "I_sum_dc"]


def test_suite_check_fails_when_a_public_docstring_breaks(monkeypatch):
    # break a real public docstring: drop one parameter's entry and misname another
    from mmcsim import api
    doc = api.scenario.__doc__
    broken = doc.replace("    method : int, str, ReferenceMethod or callable, optional",
                         "    methd : int, optional")
    assert broken != doc
    monkeypatch.setattr(api.scenario, "__doc__", broken)
    problems = all_problems()
    assert "mmcsim.api.scenario" in problems
    assert any("not documented: method" in p for p in problems["mmcsim.api.scenario"])
    assert any("methd" in p for p in problems["mmcsim.api.scenario"])


if __name__ == "__main__":
    found = all_problems()
    for k, v in sorted(found.items()):
        tag = " [allowed]" if k in ALLOWED else ""
        print(f"{k}{tag}: {'; '.join(v)}")
    print(f"{len(found)} callables with problems", file=sys.stderr)

"""Finding a reference method by what the user wrote: a number, a name, an import path, an object.

A method is selected everywhere (``--method``, ``control.method`` in TOML, ``mmcsim.run(...,
method=...)``, sweep axes, ``mmcsim score``) by a *spec*:

- an integer 0..6 or its string ``"0"`` … ``"6"``: a built-in method;
- an import path ``"package.module:function"``: the object at that path (a
  :class:`~mmcsim.methods.interface.ReferenceMethod`, or a kernel function, which is then
  declared with the defaults of :func:`~mmcsim.methods.interface.reference_method`). The module
  must import in the process that runs the simulation (sweep workers and Dask workers
  included);
- a :class:`~mmcsim.methods.interface.ReferenceMethod` or a kernel function (Python only): it
  is registered in this process under its import path, which is what the configuration
  records.

:func:`method_spec` gives the canonical spec a configuration stores (an ``int`` for a built-in,
the import path otherwise); :func:`resolve_method` the method.
"""

from __future__ import annotations

import importlib
import re
from dataclasses import replace

from mmcsim.methods.interface import ReferenceMethod, method_key, method_label, reference_method
from mmcsim.methods.joint import JOINT_METHOD
from mmcsim.methods.paper import PAPER_METHODS
from mmcsim.methods.whole import WHOLE_METHOD

#: The built-in methods by number: the paper's 0-4, the joint allocation 5 and the whole
#: allocation 6.
BUILTIN = {m.builtin: m for m in (*PAPER_METHODS, JOINT_METHOD, WHOLE_METHOD)}
#: Methods given as objects in this process, by import path.
_REGISTERED: dict[str, ReferenceMethod] = {}

__all__ = ["BUILTIN", "builtin_methods", "method_key", "method_label", "method_spec",
           "resolve_method"]

_PATH = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*:[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*$")
_ALLOWED = ("an integer 0-6 (0-4 the paper's methods, 5 the joint allocation, 6 the whole "
            "allocation) or an import path 'package.module:function' of a reference method")


def _refuse(spec, why: str = "") -> ValueError:
    text = repr(spec)
    if len(text) > 200:
        text = text[:197] + "..."
    return ValueError(f"parameter 'method' = {text} is not allowed: must be {_ALLOWED}"
                      + (f" ({why})" if why else ""))


def builtin_methods() -> tuple[ReferenceMethod, ...]:
    """The built-in methods 0..6, in order.

    Returns
    -------
    tuple of ReferenceMethod
    """
    return tuple(BUILTIN[k] for k in sorted(BUILTIN))


def method_spec(spec) -> int | str:
    """The canonical spec of a method: its number for a built-in, else its import path.

    Objects (a :class:`ReferenceMethod` or a kernel function) are registered in this process
    under their import path. A string path is checked by importing it.

    Parameters
    ----------
    spec : int, str, ReferenceMethod or callable
        See the module docstring.

    Returns
    -------
    int or str

    Raises
    ------
    ValueError
        If the spec names no method.
    """
    m = resolve_method(spec)
    if m.builtin is not None:
        return m.builtin
    return m.name


def resolve_method(spec) -> ReferenceMethod:
    """The reference method a spec names.

    Parameters
    ----------
    spec : int, str, ReferenceMethod or callable
        See the module docstring.

    Returns
    -------
    ReferenceMethod

    Raises
    ------
    ValueError
        One line naming the spec and what is allowed: an unknown number, a malformed path, a
        module that does not import, an attribute that is missing or not a method.
    """
    if isinstance(spec, ReferenceMethod):
        if spec.builtin is None:
            _REGISTERED[spec.name] = spec
        return spec
    if isinstance(spec, bool):
        raise _refuse(spec)
    if isinstance(spec, int):
        if spec in BUILTIN:
            return BUILTIN[spec]
        raise _refuse(spec)
    if isinstance(spec, str):
        s = spec.strip()
        if s.isdigit() and len(s) <= 3:
            return resolve_method(int(s))
        if s in _REGISTERED:
            return _REGISTERED[s]
        if not _PATH.match(s):
            raise _refuse(spec)
        return _import(s)
    if callable(spec):
        try:
            m = reference_method(spec)
        except Exception as exc:  # noqa: BLE001 - any failure to declare it is the user's
            raise _refuse(spec, f"{type(exc).__name__}: {exc}") from None
        if m.name in _REGISTERED and _REGISTERED[m.name].kernel is m.kernel:
            return _REGISTERED[m.name]
        _REGISTERED[m.name] = m
        return m
    raise _refuse(spec)


def _import(path: str) -> ReferenceMethod:
    mod_name, attr = path.split(":", 1)
    try:
        obj = importlib.import_module(mod_name)
    except Exception as exc:  # noqa: BLE001 - report any import failure in one line
        raise _refuse(path, f"module {mod_name!r} does not import: {type(exc).__name__}: "
                            f"{_short(exc)}") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise _refuse(path, f"module {mod_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if isinstance(obj, ReferenceMethod):
        m = obj
        if m.name != path:
            # declared under another path (re-exported): record it under the one given
            m = replace(m, name=path, builtin=None)
    elif callable(obj):
        try:
            m = reference_method(obj)
        except Exception as exc:  # noqa: BLE001
            raise _refuse(path, f"{type(exc).__name__}: {_short(exc)}") from None
        if m.name != path:
            m = replace(m, name=path, builtin=None)
    else:
        raise _refuse(path, f"{attr!r} is a {type(obj).__name__}, not a function")
    _REGISTERED[path] = m
    return m


def _short(exc: BaseException) -> str:
    text = str(exc).strip().split("\n", 1)[0]
    return text if len(text) <= 160 else text[:157] + "..."

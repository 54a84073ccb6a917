"""Input validation shared by the fault definitions.

Every check raises :class:`ValueError` with a message naming the parameter, the value that was
given and what is allowed.
"""

from __future__ import annotations

import math
import numbers

from mmcsim._text import shown

PHASES: tuple[str, ...] = ("a", "b", "c")


def real_number(name: str, value: object) -> float:
    """Return ``value`` as a finite float or raise ``ValueError``.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : object
        The value to check (an int or float, not a bool or complex).

    Returns
    -------
    float
        The value as a float.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a finite real number, got {shown(value)}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{name} must be a finite real number, got {shown(value)}")
    return out


def complex_number(name: str, value: object) -> complex:
    """Return ``value`` as a finite complex number or raise ``ValueError``.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : object
        The value to check (int, float or complex, not a bool).

    Returns
    -------
    complex
        The value as a Python complex.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Complex):
        raise ValueError(f"{name} must be a finite complex number, got {shown(value)}")
    out = complex(value)
    if not (math.isfinite(out.real) and math.isfinite(out.imag)):
        raise ValueError(f"{name} must be a finite complex number, got {shown(value)}")
    return out


def phase(name: str, value: object) -> str:
    """Return a phase name normalised to ``'a'``, ``'b'`` or ``'c'``.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : object
        ``'a'``, ``'b'`` or ``'c'`` (case-insensitive).

    Returns
    -------
    str
        The lower-case phase name.
    """
    if isinstance(value, str) and value.lower() in PHASES:
        return value.lower()
    raise ValueError(f"{name} must be one of 'a', 'b', 'c', got {shown(value)}")


def sag_type(name: str, value: object, allowed: str) -> str:
    """Return a sag type letter normalised to upper case.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : object
        The type letter (case-insensitive).
    allowed : str
        The allowed letters, e.g. ``"ABCDEFG"``.

    Returns
    -------
    str
        The upper-case type letter.
    """
    if isinstance(value, str) and len(value) == 1 and value.upper() in allowed:
        return value.upper()
    choices = ", ".join(repr(c) for c in allowed)
    raise ValueError(f"{name} must be one of {choices}, got {shown(value)}")


def fault_times(t_start: object, t_clear: object) -> tuple[float, float]:
    """Validate a fault's start and clear instants.

    Parameters
    ----------
    t_start : object
        Fault inception in s: a finite number >= 0.
    t_clear : object
        Fault clearance in s: a finite number > ``t_start``.

    Returns
    -------
    (float, float)
        ``(t_start, t_clear)`` as floats.
    """
    ts = real_number("t_start", t_start)
    tc = real_number("t_clear", t_clear)
    if ts < 0.0:
        raise ValueError(f"t_start must be >= 0 s, got {shown(t_start)}")
    if not tc > ts:
        raise ValueError(f"t_clear must be greater than t_start = {shown(ts)} s, got "
                         f"{shown(t_clear)}")
    return ts, tc

"""How messages echo what the user gave: short, on one line, whatever its size.

Every error message names the key, echoes the value and says what is allowed. A value can be
anything a file holds: a 2,000,000-entry list, a 100,000-character key, a list nested 500
levels deep. :func:`shown` is the one way a message echoes a value: its ``repr`` cut to at
most :data:`ECHO_MAX_CHARS` characters (lists and strings shortened element by element, so
the start of the value stays readable), computed without building the whole ``repr`` of a
huge value. :func:`one_line` is the last guard of a message as a whole (the command line
prints every error through it).
"""

from __future__ import annotations

import reprlib
from typing import Any

#: Longest echo of a value in a message, in characters.
ECHO_MAX_CHARS = 80
#: Longest message line (:func:`one_line`), in characters: a path, the echoed values (at
#: most :data:`ECHO_MAX_CHARS` each, a list of names :data:`NAMES_MAX_CHARS`), the key and
#: what is allowed (the 45 keys of ``[control]`` take 450) fit in it.
LINE_MAX_CHARS = 1000
#: Longest echo of a list of names (:func:`shown_names`), in characters.
NAMES_MAX_CHARS = 160

_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxlist = _REPR.maxtuple = _REPR.maxset = _REPR.maxfrozenset = 8
_REPR.maxdict = 4
_REPR.maxstring = 60
_REPR.maxother = 60
_REPR.maxlong = 40


def shown(value: Any, limit: int = ECHO_MAX_CHARS) -> str:
    """The value as a message echoes it: a ``repr`` of at most ``limit`` characters.

    Booleans are written as in TOML (``true``, ``false``), numpy scalars as Python numbers.

    Parameters
    ----------
    value : object
        What the user gave.
    limit : int
        Longest echo, in characters.

    Returns
    -------
    str
        On one line; a shortened echo ends with ``...``.
    """
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return "true" if value else "false"
    if hasattr(value, "item") and getattr(value, "ndim", None) == 0:
        value = value.item()
    try:
        text = _REPR.repr(value)
    except (RecursionError, ValueError):  # e.g. an int of more digits than Python prints
        text = f"<{type(value).__name__}>"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def one_line(message: str, limit: int = LINE_MAX_CHARS) -> str:
    """The first line of a message, at most ``limit`` characters (its start and its end kept).

    Parameters
    ----------
    message : str
        The message.
    limit : int
        Longest line, in characters.

    Returns
    -------
    str
        The first line; a longer one keeps its first and last parts (what was given and what
        is allowed) around ``" ... "``.
    """
    first = str(message).splitlines()[0] if str(message) else ""
    if len(first) <= limit:
        return first
    tail = limit // 3
    return first[:limit - tail - 5] + " ... " + first[-tail:]


#: Longest echo of a path in a message, in characters.
PATH_MAX_CHARS = 120


def shown_path(path: Any, limit: int = PATH_MAX_CHARS) -> str:
    """A path as a message echoes it: quoted, its middle cut when it is longer than ``limit``.

    Parameters
    ----------
    path : path-like or str
        The path.
    limit : int
        Longest echo, in characters.

    Returns
    -------
    str
        ``'/start/of/the/path...end/of/it.toml'``: the start (where it lies) and the end (the
        file name) are kept.
    """
    text = repr(str(path))
    if len(text) <= limit:
        return text
    head = limit // 2
    return text[:head] + "..." + text[-(limit - head - 3):]


def shown_names(names: Any, limit: int = 8) -> str:
    """A list of names (allowed keys, available signals) as a message shows it.

    Parameters
    ----------
    names : iterable of str
        The names, in the order to show.
    limit : int
        How many to show before ``...``.

    Returns
    -------
    str
        ``['a', 'b', 'c']``, or ``['a', 'b', ... (63 in all)]`` for a long list (at most
        ``limit`` names and about :data:`NAMES_MAX_CHARS` characters).
    """
    names = [str(n) for n in names]
    shown_ = []
    for n in names[:limit]:
        shown_.append(shown(n, 40))
        if sum(len(x) + 2 for x in shown_) > NAMES_MAX_CHARS - 20:
            break
    if len(shown_) == len(names):
        return f"[{', '.join(shown_)}]"
    return f"[{', '.join(shown_)}, ... ({len(names)} in all)]"

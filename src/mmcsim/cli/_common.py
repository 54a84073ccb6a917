"""What the command modules share: the parser class, messages, exit codes, output targets."""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from mmcsim._text import one_line, shown, shown_path

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

#: The exit codes, as every command's ``--help`` states them.
EXIT_CODES_HELP = (
    "exit codes: 0 done (also when the converter tripped: that is a result), 1 the "
    "simulation stopped on a numerical or physical bound (its outputs are still written) or "
    "an unexpected failure, 2 bad usage, configuration or a resource limit (one line on "
    "stderr names it), 130 interrupted"
)

#: How a user lifts the resource limits on the command line (``mmcsim.studies.budget``).
LIFT = "pass --allow-large"

# a negative number, also in exponent form (-1e-3), is a value, not an option
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


class Formatter(argparse.RawDescriptionHelpFormatter):
    """Keep the line breaks of descriptions and epilogs (the examples)."""


class Parser(argparse.ArgumentParser):
    """``ArgumentParser`` with one-line errors and negative numbers such as ``-1e-3`` as values.

    Parameters
    ----------
    *args, **kwargs
        As for :class:`argparse.ArgumentParser`.
    """

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", Formatter)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str):  # noqa: D102 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def fail(msg: str, code: int = EXIT_USAGE) -> int:
    """Print ``mmcsim: error: <msg>`` (one line) on stderr and return ``code``.

    Parameters
    ----------
    msg : str
        The message (only its first line is printed, at most
        :data:`mmcsim._text.LINE_MAX_CHARS` characters).
    code : int
        The exit code to return.

    Returns
    -------
    int
    """
    first = one_line(msg) or "failed"
    print(f"mmcsim: error: {first}", file=sys.stderr, flush=True)
    return code


def warn(msg: str) -> None:
    """Print ``mmcsim: warning: <msg>`` on stderr.

    Parameters
    ----------
    msg : str
        The message.
    """
    print(f"mmcsim: warning: {msg}", file=sys.stderr, flush=True)


def note(msg: str) -> None:
    """Print ``mmcsim: <msg>`` on stderr (feedback that is neither output nor a problem).

    Parameters
    ----------
    msg : str
        The message.
    """
    print(f"mmcsim: {msg}", file=sys.stderr, flush=True)


def add_allow_large(p: argparse.ArgumentParser) -> None:
    """Add ``--allow-large`` (lift the limits of :mod:`mmcsim.studies.budget`).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The parser.
    """
    p.add_argument("--allow-large", action="store_true",
                   help="run even when the estimated memory, file size, time or grid points "
                        "exceed the limits of mmcsim.studies.budget.LIMITS (the estimate is "
                        "printed instead of refusing)")


def parse_methods(text: str, flag: str) -> tuple[int | str, ...]:
    """A comma-separated list of methods on the command line, e.g. ``--methods 0,4,pkg.mod:fn``.

    The one parser of every option that lists methods (``reproduce --methods``, ``map
    --methods``, ``score --against``).

    Parameters
    ----------
    text : str
        The option's value: built-in numbers and import paths ``package.module:function``,
        separated by commas (spaces around them and empty items are passed over).
    flag : str
        The option, for the message (``--methods``).

    Returns
    -------
    tuple of int or str
        The canonical specs (:func:`mmcsim.methods.method_spec`), in the given order.

    Raises
    ------
    ValueError
        For an empty list or an item that names no method.
    """
    from mmcsim.methods import method_spec

    items = [x.strip() for x in str(text).split(",") if x.strip()]
    if not items:
        raise ValueError(f"parameter '{flag}' = {shown(text)} is not allowed: name at least one "
                         "method")
    out = []
    for x in items:
        try:
            out.append(method_spec(x))
        except ValueError as exc:
            raise ValueError(f"parameter '{flag}' = {shown(text)} is not allowed: give a "
                             f"comma-separated list of 0-6 and import paths ({exc})") from None
    return tuple(out)


def parse_scenarios(text: str | None, allowed: tuple[str, ...]) -> list[str] | None:
    """A comma-separated subset of built-in scenarios, ``--scenarios ac_C,internal_C``.

    Parameters
    ----------
    text : str or None
        The option's value (None: not given).
    allowed : tuple of str
        The scenarios the command runs.

    Returns
    -------
    list of str or None
        The scenarios in the given order, None if the option was not given.

    Raises
    ------
    ValueError
        Naming the first scenario that is not allowed.
    """
    if not text:
        return None
    names = [x.strip() for x in text.split(",")]
    for x in names:
        if x not in allowed:
            raise ValueError(f"parameter '--scenarios' contains {shown(x)}: allowed are "
                             f"{', '.join(allowed)}")
    return names


def is_folder_arg(text: str) -> bool:
    """Whether ``--out`` names a folder: it ends with a separator or is an existing folder.

    Parameters
    ----------
    text : str
        The ``--out`` argument.

    Returns
    -------
    bool
    """
    from mmcsim.io.paths import user_path

    return text.endswith(("/", os.sep)) or user_path(text, "--out").is_dir()


def out_folder(out: str, what: str) -> Path:
    """``--out`` as a folder for several output files (checked; created when written).

    Parameters
    ----------
    out : str
        The ``--out`` argument.
    what : str
        Why it must be a folder, for the message.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        If it is an existing file, has a file extension, or cannot be written.
    """
    from mmcsim.io.paths import check_output_folder

    o = Path(out)
    if o.exists() and not o.is_dir():
        raise ValueError(f"parameter '--out' = {shown(out)} is not allowed: {what}, so --out must "
                         "be a folder, and this is an existing file")
    if not o.exists() and o.suffix and not out.endswith(("/", os.sep)):
        raise ValueError(f"parameter '--out' = {shown(out)} is not allowed: {what}, so --out must "
                         "be a folder (without a file extension)")
    return check_output_folder(o)


def out_file(out: str, force: bool) -> Path:
    """``--out`` as one output file: its folder must be writable; an existing file needs --force.

    Parameters
    ----------
    out : str
        The ``--out`` argument.
    force : bool
        ``--force`` was given.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        If the file exists (without ``force``) or its folder cannot be written.
    """
    from mmcsim.io.paths import check_output_folder, user_path

    p = user_path(out, "--out")
    check_output_folder(p.parent if str(p.parent) else Path("."))
    refuse_existing([p], force)
    return p


def refuse_existing(paths: list[Path], force: bool) -> None:
    """Refuse to overwrite files the user named, unless ``--force``.

    Parameters
    ----------
    paths : list of Path
        The files about to be written.
    force : bool
        ``--force`` was given.

    Raises
    ------
    ValueError
        Naming the first existing file.
    """
    if force:
        return
    for p in paths:
        if p.exists():
            raise ValueError(f"output file {shown_path(p)} exists: pass --force to overwrite it, "
                             "or choose another --out")


@contextmanager
def about(path: str | os.PathLike) -> Iterator[None]:
    """Make an error raised while one input file is processed name that file.

    A figure or an export reads what the file holds; a problem it meets there (a signal
    without its components, a dimension the figure needs) is a problem of that file, and
    the one-line message says which file when several are given.

    Parameters
    ----------
    path : path-like
        The input file.

    Yields
    ------
    None

    Raises
    ------
    ValueError
        ``<file>: <message>`` for a ``ValueError`` or ``KeyError`` raised inside (a message
        that names the file already, and a refusal of the resource limits, which names the
        export and its estimate, are passed on unchanged).
    """
    from mmcsim.io.budget import BudgetError

    try:
        yield
    except BudgetError:
        raise
    except (ValueError, KeyError) as exc:
        msg = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
        if str(path) in msg:
            raise
        raise ValueError(f"{path}: {msg}") from None


def result_labels(paths: list[Path]) -> list[str]:
    """Distinct file-name prefixes of several results: their folder names (or file stems).

    Parameters
    ----------
    paths : list of Path
        The result files.

    Returns
    -------
    list of str
        Safe file-name components (:func:`mmcsim.io.paths.name_component`).

    Raises
    ------
    ValueError
        If two results would get the same prefix.
    """
    from mmcsim.io.paths import name_component

    labels = [p.resolve().parent.name or p.stem for p in paths]
    if len(set(labels)) < len(labels):
        labels = [p.stem if p.resolve().parent.name == "" else
                  f"{p.resolve().parent.name}_{p.stem}" for p in paths]
    labels = [name_component(x) for x in labels]
    if len(set(labels)) < len(labels):
        dup = sorted({x for x in labels if labels.count(x) > 1})
        raise ValueError(f"results {dup} would write the same file names into the --out "
                         "folder: give them one at a time")
    return labels

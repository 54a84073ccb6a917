"""Command-line interface: ``mmcsim <command>`` (also ``python -m mmcsim``).

One module per command, imported directly: :mod:`~mmcsim.cli.run` (one scenario),
:mod:`~mmcsim.cli.list` (built-in scenarios, methods, models), :mod:`~mmcsim.cli.plot`
(figures from saved results), :mod:`~mmcsim.cli.export` (COMTRADE, CSV),
:mod:`~mmcsim.cli.compare` (reference methods 0-5 at one operating point),
:mod:`~mmcsim.cli.reproduce` (the paper's comparison), :mod:`~mmcsim.cli.sweep` and
:mod:`~mmcsim.cli.map` (parameter sweeps and survival maps), :mod:`~mmcsim.cli.score` (the
standard bench of a reference method). Each module defines ``NAME``,
``HELP``, ``DESCRIPTION``, ``EPILOG``, ``add_arguments(parser)`` and ``main(args) -> int``;
the library keeps the plain functions (``reproduce``, ``run_sweep``, ``make_maps``, ...).

Exit codes: 0 done (a tripped converter is a valid outcome); 1 the simulation stopped on a
numerical or physical bound (its outputs are still written) or an unexpected failure; 2 bad
usage, configuration or a resource limit (one line on stderr names the problem); 130
interrupted. No command shows a traceback (``MMCSIM_DEBUG=1`` shows it for an unexpected
failure).
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
import warnings
from collections.abc import Sequence

from mmcsim import __version__
from mmcsim.cli import compare as _compare
from mmcsim.cli import export as _export
from mmcsim.cli import list as _list
from mmcsim.cli import map as _map
from mmcsim.cli import plot as _plot
from mmcsim.cli import reproduce as _reproduce
from mmcsim.cli import run as _run
from mmcsim.cli import score as _score
from mmcsim.cli import sweep as _sweep
from mmcsim.cli._common import (
    EXIT_CODES_HELP,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    Parser,
    fail,
)
from mmcsim.cli.run import DEFAULT_CASE
from mmcsim.config import DEFAULT_REC_DT

# Note: importing the submodules ``list`` and ``map`` binds those names in this package's
# namespace (as attributes of the package); this module therefore never calls the builtins
# list() or map().

#: The commands, in the order of ``mmcsim --help``.
COMMANDS = (_run, _list, _plot, _export, _compare, _reproduce, _sweep, _map, _score)

__all__ = [
    "COMMANDS",
    "DEFAULT_CASE",
    "DEFAULT_REC_DT",
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_USAGE",
    "build_parser",
    "main",
]


def _requested_command(argv: Sequence[str]) -> str | None:
    for tok in argv:
        if not tok.startswith("-"):
            return tok
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """Build the argument parser with all commands.

    Parameters
    ----------
    argv : list of str, optional
        The command line: only the requested command's arguments are added (the others get
        their name and help), so ``mmcsim --help`` stays fast.

    Returns
    -------
    argparse.ArgumentParser
    """
    requested = _requested_command(argv or [])
    p = Parser(
        prog="mmcsim",
        description="Simulate half-bridge MMC HVDC converters under AC faults with the "
                    "energy-balancing current reference methods 0-5.",
        epilog="examples:\n  mmcsim run                      # default case, outputs in out/\n"
               "  mmcsim list\n  mmcsim run ac_D --method 2\n"
               "  mmcsim plot out/ac_C-m4-averaged/result.nc --kind energies\n"
               "  mmcsim export out/ac_C-m4-averaged/result.nc --format comtrade --rev 2013\n"
               "\nhelp of one command: mmcsim <command> --help\n\n" + EXIT_CODES_HELP,
    )
    p.add_argument("--version", action="version", version=f"mmcsim {__version__}")
    sub = p.add_subparsers(dest="command", metavar="<command>")
    for mod in COMMANDS:
        sp = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.DESCRIPTION,
                            epilog=mod.EPILOG)
        if requested == mod.NAME:
            mod.add_arguments(sp)
        sp.set_defaults(func=mod.main)
    return p


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"mmcsim: warning: {str(message).splitlines()[0] if str(message) else category}",
          file=sys.stderr)


#: OS errors that mean a path the user gave is unusable (refused input, exit code 2).
_REFUSED_PATHS = (errno.ENAMETOOLONG, errno.ELOOP)


def _os_error(exc: OSError) -> str:
    """``<Type>: <reason>: '<path>'``, the path shortened (a path can be thousands of bytes)."""
    from mmcsim._text import shown_path

    where = "".join(f": {shown_path(f)}" for f in (exc.filename, exc.filename2) if f)
    return f"{type(exc).__name__}: {exc.strerror or exc}{where}"


def run_command(func, args: argparse.Namespace) -> int:
    """Run a command's ``main`` and turn every failure into one line and an exit code.

    Parameters
    ----------
    func : callable
        The command's ``main(args)``.
    args : argparse.Namespace
        Its arguments.

    Returns
    -------
    int
        0, 1, 2 or 130 (see the module docstring).
    """
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            return int(func(args) or 0)
    except KeyboardInterrupt:
        return fail("interrupted (no half-written output files are left behind)",
                    EXIT_INTERRUPTED)
    except BrokenPipeError:  # the reader of stdout went away (mmcsim list | head): not an error
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return EXIT_OK
    except (ValueError, FileNotFoundError, IsADirectoryError, NotADirectoryError,
            PermissionError, FileExistsError) as exc:
        return fail(str(exc) or type(exc).__name__)
    except MemoryError:
        return fail("out of memory: the estimate was below the limits of "
                    "mmcsim.studies.budget, but the machine has less memory free; lower the "
                    "size of the run or export", EXIT_FAILED)
    except Exception as exc:  # noqa: BLE001 - every failure is one line, never a traceback
        from mmcsim.sim.engine import SimulationError

        if isinstance(exc, SimulationError):
            return fail(f"the simulation stopped: {exc}", EXIT_FAILED)
        if isinstance(exc, OSError):
            return fail(_os_error(exc), EXIT_USAGE if exc.errno in _REFUSED_PATHS else
                        EXIT_FAILED)
        if os.environ.get("MMCSIM_DEBUG"):
            raise
        return fail(f"internal error (a bug in mmcsim, please report it with the command "
                    f"line): {type(exc).__name__}: {exc}", EXIT_FAILED)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mmcsim`` command; returns the process exit code.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code.
    """
    argv = [*(sys.argv[1:] if argv is None else argv)]
    # a reference method given by import path (--method pkg.mod:fn) may live in the current
    # folder, as with ``python -m``; appended, so it never shadows an installed package
    cwd = os.getcwd()
    if cwd not in sys.path and "" not in sys.path:
        sys.path.append(cwd)
    try:
        parser = build_parser(argv)  # imports the command's modules: may take a second
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
        return int(exc.code or 0) if isinstance(exc.code, int) else EXIT_USAGE
    except KeyboardInterrupt:
        return fail("interrupted (nothing was written)", EXIT_INTERRUPTED)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_OK
    return run_command(args.func, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

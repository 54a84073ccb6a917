"""``mmcsim list``: built-in scenarios, methods, models and plot kinds, one line each."""

from __future__ import annotations

import argparse

from mmcsim.cli._common import EXIT_CODES_HELP, EXIT_OK

NAME = "list"
HELP = "list built-in scenarios, methods, models, plot kinds and recorded signals"
DESCRIPTION = "List what mmcsim knows, one line each."
EPILOG = ("examples:\n  mmcsim list\n  mmcsim list scenarios\n  mmcsim list signals\n\n"
          + EXIT_CODES_HELP)


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``mmcsim list``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The (sub)parser.

    Returns
    -------
    argparse.ArgumentParser
        The same parser.
    """
    p.add_argument("what", nargs="?", default="all",
                   choices=("all", "scenarios", "methods", "models", "plots", "signals"),
                   help="what to list (default all but the signals; 'signals': every signal "
                        "a run records, for --signals and [output] signals)")
    return p


def main(args: argparse.Namespace) -> int:
    """Run ``mmcsim list``.

    Parameters
    ----------
    args : argparse.Namespace
        ``what``.

    Returns
    -------
    int
        The exit code.
    """
    from mmcsim.studies.paper import PAPER_SCENARIOS, describe

    what = args.what
    if what in ("all", "scenarios"):
        print("scenarios (mmcsim run <name>):")
        w = max(len(n) for n in PAPER_SCENARIOS)
        for n in PAPER_SCENARIOS:
            print(f"  {n:<{w}}  {describe(n)}")
    if what in ("all", "methods"):
        from mmcsim.methods import builtin_methods

        print("methods (--method):")
        for m in builtin_methods():
            print(f"  {m.name}  {m.description.split(': ', 1)[-1]}")
        print("  package.module:function  your own method, by import path (docs/methods.md, "
              "'Write your own reference method'; examples/my_method.py)")
    if what in ("all", "models"):
        print("models (--model):")
        print("  averaged   one equivalent capacitor per arm (fast; default of mmcsim run)")
        print("  submodule  N submodules per arm with nearest-level modulation and sorting")
    if what in ("all", "plots"):
        from mmcsim.results import PLOT_KINDS

        print("plot kinds (mmcsim plot --kind):")
        print("  " + ", ".join((*PLOT_KINDS, "compare")))
    if what == "signals":
        from mmcsim.sim.signals import SIGNALS

        print("signals (--signals, [output] signals; dims after time, unit, description):")
        w = max(len(n) for n in SIGNALS)
        for name, v in sorted(SIGNALS.items()):
            dims = ",".join(v.dims or ()) or "-"
            print(f"  {name:<{w}}  {dims:<5}  {v.unit or '-':<4}  {v.description}")
    return EXIT_OK

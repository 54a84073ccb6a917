"""``mmcsim score``: the standard bench of a reference method beside Methods 4 and 5."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mmcsim.cli._common import EXIT_CODES_HELP, EXIT_OK, parse_methods, parse_scenarios

NAME = "score"
HELP = "put a reference method through the standard cases and maps (a scorecard)"
DESCRIPTION = (
    "Run a reference method (a built-in number or an import path package.module:function) "
    "through the paper's twelve fault cases and the dense survival map over U-/U+, beside "
    "Methods 4 and 5 (--against), with the map's do-no-harm count against vertical control "
    "off and the cost per reference update; write report.md, score.json and the figures.")
EPILOG = ("examples:\n  mmcsim score mypkg.methods:damped_ls\n"
          "  mmcsim score 5 --against 0,1,2,3,4 --out docs/scorecard\n"
          "  mmcsim score mypkg.methods:damped_ls --resolution coarse --scenarios ac_C,"
          "internal_C\n\n" + EXIT_CODES_HELP)


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``mmcsim score``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The (sub)parser.

    Returns
    -------
    argparse.ArgumentParser
        The same parser.
    """
    from mmcsim.cli.sweep import add_run_options

    p.add_argument("methods", nargs="+", metavar="METHOD",
                   help="methods to score: 0-6 or import paths package.module:function")
    p.add_argument("--against", default="4,5",
                   help="comma-separated methods to put beside them (default 4,5)")
    p.add_argument("--out", "-o", default=None, metavar="DIR",
                   help="output folder (default score_<method>)")
    p.add_argument("--model", choices=("averaged", "submodule"), default="averaged",
                   help="arm model of the paper's cases (default averaged; the map is "
                        "always arm-averaged)")
    p.add_argument("--resolution", choices=("coarse", "fine", "dense"), default="dense",
                   help="grid of the survival map (default dense: 1728 points per method)")
    p.add_argument("--scenarios", default=None,
                   help="comma-separated subset of the cases, e.g. ac_C,internal_C")
    p.add_argument("--no-figures", action="store_true", help="tables only")
    add_run_options(p)
    return p


def main(args: argparse.Namespace) -> int:
    """Run ``mmcsim score``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (:func:`add_arguments`).

    Returns
    -------
    int
        The exit code.
    """
    from mmcsim.cli.sweep import check_run_options
    from mmcsim.io.paths import check_output_folder, name_component
    from mmcsim.methods import method_label
    from mmcsim.studies.paper import PAPER_SCENARIOS
    from mmcsim.sweep.score import REPORT, SCORE_JSON, score

    check_run_options(args)
    if args.scheduler is not None:
        args.backend = "dask"
    methods = [spec for m in args.methods for spec in parse_methods(m, "METHOD")]
    against = list(parse_methods(args.against, "--against"))
    scen = parse_scenarios(args.scenarios, tuple(s for s in PAPER_SCENARIOS if s != "rated"))
    folder = args.out or name_component("score_" + "_".join(method_label(m) for m in methods))
    out = check_output_folder(folder)
    if (out / SCORE_JSON).exists() and not args.resume:
        raise ValueError(f"{out / SCORE_JSON} exists: choose another --out, or --resume to "
                         "finish it")
    t0 = time.perf_counter()
    res = score(methods, out, against=against, model=args.model, resolution=args.resolution,
                scenarios=scen, jobs=args.jobs, backend=args.backend,
                progress=False if args.quiet else None, figures=not args.no_figures,
                scheduler=args.scheduler, allow_large=args.allow_large, netcdf=args.netcdf)
    s = res["summary"]
    for m in res["scored"]:
        mp = res["map"]["methods"][m]
        print(f"{m}: paper cases {s[m]['ride_through']}/{s[m]['cases']} ridden through, "
              f"{s[m]['clean']} without drift; map {mp['ride_through']}/{res['map']['points']} "
              f"ridden through, {mp['clean']} clean, harm {mp['harm']}")
    print(f"mmcsim score: {time.perf_counter() - t0:.0f} s; report in "
          f"{Path(out) / REPORT}")
    return EXIT_OK

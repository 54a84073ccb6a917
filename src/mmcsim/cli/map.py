"""``mmcsim map``: fault-survival maps of a sweep (:func:`mmcsim.sweep.maps.make_maps`).

``mmcsim map DIR`` draws the maps of a finished (or partial) sweep; ``mmcsim map --preset
sequence|bollen [--resolution coarse|fine] --out DIR`` runs a built-in map study first (the
same run options as ``sweep``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mmcsim.cli._common import EXIT_CODES_HELP, EXIT_OK, parse_methods
from mmcsim.cli.sweep import add_run_options, check_run_options, execute

NAME = "map"
HELP = "fault-survival maps per method, with the reference calculation's conditioning"
DESCRIPTION = (
    "Draw the fault-survival maps of a sweep folder (results.csv and study.json, checked "
    "before drawing), or run a built-in map study first (--preset)."
)
EPILOG = ("example:\n  mmcsim map --preset sequence --out map_out\n  mmcsim map sweep_out\n"
          "  mmcsim map --preset sequence --methods 4,5,mypkg.methods:damped_ls\n"
          "  mmcsim map sweep_out --bound yes --jobs 2\n\n" + EXIT_CODES_HELP)


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``mmcsim map``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The (sub)parser.

    Returns
    -------
    argparse.ArgumentParser
        The same parser.
    """
    from mmcsim.sweep.study import PRESETS

    p.add_argument("folder", nargs="?", default=None,
                   help="output folder of a sweep (results.csv, study.json)")
    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="run a built-in map study first: 'sequence' (methods x "
                        "|U-|/|U+| x angle) or 'bollen' (methods x type C-G x V x phase)")
    p.add_argument("--resolution", choices=("coarse", "fine", "dense"), default="coarse",
                   help="grid of the preset (default coarse)")
    p.add_argument("--methods", "--method", dest="methods", default="0,1,2,3,4,5",
                   metavar="METHODS",
                   help="comma-separated methods of the preset: 0-6 and import paths "
                        "package.module:function (default 0,1,2,3,4,5)")
    p.add_argument("--out", "-o", default=None, metavar="DIR",
                   help="output folder of the preset sweep (default: map_<preset>_"
                        "<resolution>)")
    p.add_argument("--format", default="png", choices=("png", "pdf", "svg"),
                   help="figure format (default png)")
    p.add_argument("--bound", default="auto", choices=("auto", "yes", "no"),
                   help="the physical balance bound on the maps: 'auto' (default) draws it "
                        "when the folder has bound.csv, 'yes' computes the missing rows first "
                        "(10-20 s per distinct sag, --jobs workers), 'no' leaves it out")
    add_run_options(p)
    return p


def main(args: argparse.Namespace) -> int:
    """Run ``mmcsim map``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (:func:`add_arguments`).

    Returns
    -------
    int
        The exit code.
    """
    from mmcsim.io.paths import check_output_folder, name_component, user_path
    from mmcsim.sweep.maps import make_maps
    from mmcsim.sweep.runner import check_sweep_folder
    from mmcsim.sweep.study import preset_study

    check_run_options(args)
    methods = parse_methods(args.methods, "--methods")
    if args.preset is None and str(args.methods) != "0,1,2,3,4,5":
        raise ValueError("parameter '--methods' is allowed with --preset only (a sweep "
                         "folder's methods are in its study)")
    if args.preset is not None:
        study = preset_study(args.preset, args.resolution, methods=methods)
        given = args.out or args.folder
        folder = user_path(given, "--out") if given else Path(name_component(study.name))
        check_output_folder(folder)
        execute(study, folder, args)
    elif args.folder is not None:
        folder = user_path(args.folder, "folder")
    else:
        raise ValueError("give the output folder of a sweep, or --preset sequence|bollen")
    check_sweep_folder(folder)
    n_jobs = args.jobs if args.jobs else 1
    for f in make_maps(folder, fmt=args.format, bound=args.bound, n_jobs=n_jobs):
        print(f"wrote {f}")
    return EXIT_OK

"""Command-line functions of ``mmcsim sweep`` and ``mmcsim map``.

``mmcsim sweep study.toml [--out DIR] [--backend joblib|serial|dask] [--jobs N]
[--scheduler tcp://host:8786] [--resume] [--netcdf] [--quiet] [--maps] [--dry-run]``

``mmcsim map DIR`` draws the survival maps of a finished (or partial) sweep;
``mmcsim map --preset sequence|bollen [--resolution coarse|fine] --out DIR`` runs a built-in
map study first (the same run options as ``sweep``).

The main CLI (``mmcsim.cli``) registers them with :func:`add_sweep_arguments` /
:func:`sweep_main` and :func:`add_map_arguments` / :func:`map_main`.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from mmcsim.sweep.runner import BACKENDS, run_sweep
from mmcsim.sweep.study import PRESETS, Study, load_study, preset_study


def _add_run_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("running")
    g.add_argument("--backend", choices=BACKENDS, default="joblib",
                   help="where runs execute (default joblib: all local cores)")
    g.add_argument("--jobs", "-j", type=int, default=None, metavar="N",
                   help="joblib worker processes (default: all cores)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 (implies "
                        "--backend dask)")
    g.add_argument("--resume", action="store_true",
                   help="continue an interrupted sweep in the same --out folder, skipping "
                        "finished runs")
    g.add_argument("--netcdf", action="store_true",
                   help="also write every run's dataset to <out>/runs/<run_id>.nc")
    g.add_argument("--quiet", "-q", "--no-progress", dest="quiet", action="store_true",
                   help="no progress bar (it is shown only when stderr is a terminal; "
                        "--no-progress is an alias)")


def add_sweep_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``mmcsim sweep`` to a (sub)parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The parser to extend.

    Returns
    -------
    argparse.ArgumentParser
        The same parser.
    """
    parser.add_argument("study", type=Path, help="study file (TOML, see docs/sweeps.md)")
    parser.add_argument("--out", "-o", type=Path, default=None, metavar="DIR",
                        help="output folder (default: sweep_<study name>)")
    _add_run_options(parser)
    parser.add_argument("--maps", action="store_true",
                        help="draw the survival maps into the output folder at the end")
    parser.add_argument("--dry-run", action="store_true",
                        help="list the grid (size, first points, invalid points) and exit")
    return parser


def add_map_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``mmcsim map`` to a (sub)parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The parser to extend.

    Returns
    -------
    argparse.ArgumentParser
        The same parser.
    """
    parser.add_argument("folder", type=Path, nargs="?", default=None,
                        help="output folder of a sweep (results.csv, study.json)")
    parser.add_argument("--preset", choices=sorted(PRESETS), default=None,
                        help="run a built-in map study first: 'sequence' (methods x "
                             "|U-|/|U+| x angle) or 'bollen' (methods x type C-G x V x phase)")
    parser.add_argument("--resolution", choices=("coarse", "fine"), default="coarse",
                        help="grid of the preset (default coarse)")
    parser.add_argument("--out", "-o", type=Path, default=None, metavar="DIR",
                        help="output folder of the preset sweep (default: map_<preset>_"
                             "<resolution>)")
    parser.add_argument("--format", default="png", choices=("png", "pdf", "svg"),
                        help="figure format (default png)")
    _add_run_options(parser)
    return parser


def _run(study: Study, out: Path, args: argparse.Namespace) -> int:
    if getattr(args, "netcdf", False) and not study.save_netcdf:
        study = replace(study, save_netcdf=True)
    res = run_sweep(study, out, backend=args.backend, n_jobs=args.jobs,
                    scheduler=args.scheduler, resume=args.resume,
                    progress=False if args.quiet else None)
    rate = 60.0 * res.n_run / res.wall_s if res.wall_s > 0 else float("nan")
    print(f"{study.name}: {res.n_points} points, {res.n_run} run now, {res.n_skipped} already "
          f"finished, {res.n_failed} failed; {res.wall_s:.1f} s ({rate:.0f} runs/min) -> "
          f"{res.path}")
    return 0


def sweep_main(args: argparse.Namespace) -> int:
    """Run ``mmcsim sweep``; returns the exit code (0: the sweep completed).

    Failing runs do not change the exit code: they are rows with ``outcome = error`` in the
    table. Invalid study files raise ``ValueError`` (exit code 2 in ``mmcsim.cli``).
    """
    study = load_study(args.study)
    out = args.out or Path(f"sweep_{study.name}")
    if args.dry_run:
        pts = study.points()
        shape = dict(zip(study.axes, study.shape, strict=True))
        print(f"{study.name}: {study.size} points {shape}, "
              f"{len({p.run_id for p in pts})} distinct runs -> {out}")
        for p in pts[:5]:
            print(f"  {p.index:5d} {p.run_id} {p.values}")
        bad = [p for p in pts if p.error]
        for p in bad[:10]:
            print(f"  invalid {p.index}: {p.values}: {p.error}")
        if bad:
            print(f"  {len(bad)} invalid point(s): they will be recorded as failed runs")
        return 0
    code = _run(study, out, args)
    if args.maps:
        from mmcsim.sweep.maps import make_maps

        for f in make_maps(out):
            print(f"wrote {f}")
    return code


def map_main(args: argparse.Namespace) -> int:
    """Run ``mmcsim map``; returns the exit code."""
    from mmcsim.sweep.maps import make_maps

    if args.preset is not None:
        study = preset_study(args.preset, args.resolution)
        folder = args.out or args.folder or Path(study.name)
        _run(study, folder, args)
    elif args.folder is not None:
        folder = args.folder
    else:
        raise ValueError("give the output folder of a sweep, or --preset sequence|bollen")
    for f in make_maps(folder, fmt=args.format):
        print(f"wrote {f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point: ``python -m mmcsim.sweep.cli sweep|map ...``."""
    p = argparse.ArgumentParser(prog="python -m mmcsim.sweep.cli")
    sub = p.add_subparsers(dest="command", required=True)
    add_sweep_arguments(sub.add_parser("sweep", help="run a study file")).set_defaults(
        func=sweep_main)
    add_map_arguments(sub.add_parser("map", help="survival maps")).set_defaults(func=map_main)
    args = p.parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, FileNotFoundError) as exc:
        print(f"mmcsim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

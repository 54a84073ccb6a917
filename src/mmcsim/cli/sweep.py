"""``mmcsim sweep``: run a parameter sweep from a study file (:func:`mmcsim.sweep.run_sweep`).

``mmcsim sweep study.toml [--out DIR] [--backend joblib|serial|dask] [--jobs N]
[--scheduler tcp://host:8786] [--resume] [--netcdf] [--quiet] [--maps] [--dry-run]``
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import replace
from pathlib import Path
from typing import Any

from mmcsim.cli._common import EXIT_CODES_HELP, EXIT_OK, add_allow_large, note

NAME = "sweep"
HELP = "run a parameter sweep from a study file (local cores or a Dask cluster)"
DESCRIPTION = (
    "Run a parameter sweep from a study file (see docs/sweeps.md): every grid point is one "
    "run, streamed into <out>/results.csv; --resume continues an interrupted sweep. The study "
    "file, the output folder and the size of the sweep are checked before the first run."
)
EPILOG = ("example:\n  mmcsim sweep examples/sweep_small.toml --out sweep_out\n"
          "  mmcsim sweep examples/sweep_small.toml --dry-run\n\n" + EXIT_CODES_HELP)


def add_run_options(p: argparse.ArgumentParser) -> None:
    """Add the options that say where and how sweep runs execute (``sweep`` and ``map``).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The parser.
    """
    from mmcsim.sweep.runner import BACKENDS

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
    add_allow_large(g)


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``mmcsim sweep``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The (sub)parser.

    Returns
    -------
    argparse.ArgumentParser
        The same parser.
    """
    p.add_argument("study", help="study file (TOML, see docs/sweeps.md)")
    p.add_argument("--out", "-o", default=None, metavar="DIR",
                   help="output folder (default: sweep_<study name>)")
    add_run_options(p)
    p.add_argument("--maps", action="store_true",
                   help="draw the survival maps into the output folder at the end")
    p.add_argument("--dry-run", action="store_true",
                   help="list the grid (size, estimate, first points, invalid points) and exit")
    return p


def check_run_options(args: argparse.Namespace) -> None:
    """Refuse run options that cannot work (before the sweep starts).

    Parameters
    ----------
    args : argparse.Namespace
        ``jobs``.

    Raises
    ------
    ValueError
        For ``--jobs`` < 1.
    """
    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"parameter '--jobs' = {args.jobs} is not allowed: must be >= 1")


def execute(study: Any, out: Path, args: argparse.Namespace) -> int:
    """Run a study into a folder with the run options; print the one-line summary.

    Parameters
    ----------
    study : Study
        The sweep.
    out : Path
        Output folder (checked).
    args : argparse.Namespace
        The run options (:func:`add_run_options`).

    Returns
    -------
    int
        The exit code (0: the sweep completed; failing runs are rows of the table).
    """
    from mmcsim.sweep.runner import run_sweep

    if getattr(args, "netcdf", False) and not study.save_netcdf:
        study = replace(study, save_netcdf=True)
    res = run_sweep(study, out, backend=args.backend, n_jobs=args.jobs,
                    scheduler=args.scheduler, resume=args.resume,
                    progress=False if args.quiet else None, allow_large=args.allow_large)
    rate = 60.0 * res.n_run / res.wall_s if res.wall_s > 0 else float("nan")
    print(f"{study.name}: {res.n_points} points, {res.n_run} run now, {res.n_skipped} already "
          f"finished, {res.n_failed} failed; {res.wall_s:.1f} s ({rate:.0f} runs/min) -> "
          f"{res.path}")
    return EXIT_OK


def main(args: argparse.Namespace) -> int:
    """Run ``mmcsim sweep``.

    Failing runs do not change the exit code: they are rows with ``outcome = error`` in the
    table.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (:func:`add_arguments`).

    Returns
    -------
    int
        The exit code.
    """
    from mmcsim._machine import worker_count
    from mmcsim.io.paths import check_output_folder, name_component, user_path
    from mmcsim.studies.budget import estimate_sweep
    from mmcsim.sweep.runner import sweep_run_estimate
    from mmcsim.sweep.study import load_study

    check_run_options(args)
    study = load_study(user_path(args.study, "study"), allow_large=args.allow_large)
    out = (user_path(args.out, "--out") if args.out is not None
           else Path(f"sweep_{name_component(study.name)}"))
    check_output_folder(out)
    if args.dry_run:
        shape = dict(zip(study.axes, study.shape, strict=True))
        pts = study.points()
        run = sweep_run_estimate(pts)
        jobs = worker_count(args.jobs)
        est = estimate_sweep(study.size, run, 1 if args.backend != "joblib" else jobs)
        print(f"{study.name}: {study.size} points {shape}, "
              f"{len({p.run_id for p in pts})} distinct runs -> {out}")
        print(f"  estimate: {est.text()}")
        for p in itertools.islice(pts, 5):
            print(f"  {p.index:5d} {p.run_id} {p.values}")
        bad = [p for p in pts if p.error]
        for p in bad[:10]:
            print(f"  invalid {p.index}: {p.values}: {p.error}")
        if bad:
            print(f"  {len(bad)} invalid point(s): they will be recorded as failed runs")
        return EXIT_OK
    if not args.quiet:
        note(f"{study.name}: {study.size} points; see --dry-run for the estimate")
    code = execute(study, out, args)
    if args.maps:
        from mmcsim.sweep.maps import make_maps

        for f in make_maps(out):
            print(f"wrote {f}")
    return code

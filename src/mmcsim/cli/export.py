"""``mmcsim export``: COMTRADE or CSV from saved results, or their metric table.

All inputs are checked before anything is written: the options, ``--out``, every result
file, the signals, and the size of each export (:mod:`mmcsim.studies.budget`; the files are
streamed, so a large legitimate export needs little memory).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mmcsim._text import shown
from mmcsim.cli._common import (
    EXIT_CODES_HELP,
    EXIT_OK,
    LIFT,
    about,
    add_allow_large,
    is_folder_arg,
    out_file,
    out_folder,
    refuse_existing,
    result_labels,
)
from mmcsim.io import outputs as files

NAME = "export"
HELP = "export saved results as COMTRADE or CSV"
DESCRIPTION = (
    "Export chosen signals of saved results as COMTRADE (IEEE C37.111, 1999 or 2013, ASCII "
    "or binary) or CSV, or (--metrics) their metric table as CSV. Signals: names such as u_g, "
    "i_s, i_arm, i_dc, E_ul_f, U0dc; one component with i_arm:ua. --out is a file (CSV) or a "
    "file stem (COMTRADE) for one result, a folder for several (an existing folder or a name "
    "ending with '/' is always a folder). Existing files (also the default ones next to the "
    "result) are not overwritten without --force; exports above the size limits are refused "
    "with their estimate unless --allow-large. COMTRADE writes "
    + ", ".join(f"<stem>{s}" for s in files.COMTRADE_SUFFIXES) + "."
)
EPILOG = (
    "examples:\n"
    "  mmcsim export out/ac_C-m4-averaged/result.nc --format comtrade --rev 1999 --binary "
    "--signals u_g,i_s,i_dc --rate 4000\n"
    "  mmcsim export out/ac_C-m4-averaged/result.nc --format csv --signals E_ul_f,U0dc --out "
    "energies.csv\n  mmcsim export out/*/result.nc --format csv --metrics --out table.csv\n\n"
    + EXIT_CODES_HELP
)


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``mmcsim export``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The (sub)parser.

    Returns
    -------
    argparse.ArgumentParser
        The same parser.
    """
    p.add_argument("results", nargs="+", help=f"{files.RESULT} file(s)")
    p.add_argument("--format", choices=("comtrade", "csv"), default="comtrade")
    p.add_argument("--rev", type=int, choices=(1999, 2013), default=2013,
                   help="COMTRADE revision (default 2013)")
    kind = p.add_mutually_exclusive_group()
    kind.add_argument("--binary", action="store_true", help="COMTRADE 16-bit BINARY .dat")
    kind.add_argument("--binary32", action="store_true",
                      help="COMTRADE 32-bit BINARY32 .dat (2013 only)")
    p.add_argument("--signals", default=None,
                   help="comma-separated channels (default u_g,i_s,i_arm,i_dc)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="sample rate in Hz (default: the recording rate)")
    p.add_argument("--metrics", action="store_true",
                   help="CSV of the metric table of the given results instead of signals")
    p.add_argument("--out", default=None,
                   help="output file or COMTRADE stem for one result (default: next to the "
                        "result); a folder for several results, whose files are prefixed "
                        "with their result's folder name")
    p.add_argument("--force", action="store_true",
                   help="overwrite existing output files (without it an existing file is "
                        "refused, exit code 2)")
    add_allow_large(p)
    return p


def _stem_files(stem: Path) -> list[Path]:
    from mmcsim.io.comtrade import comtrade_paths

    return list(comtrade_paths(stem))


def main(args: argparse.Namespace) -> int:
    """Run ``mmcsim export``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (:func:`add_arguments`).

    Returns
    -------
    int
        The exit code.
    """
    import math

    from mmcsim.io.netcdf import load_result
    from mmcsim.io.paths import check_output_folder, inside, name_component

    if args.rate is not None and not (math.isfinite(args.rate) and args.rate > 0):
        raise ValueError(f"parameter '--rate' = {shown(args.rate)} is not allowed: must be a "
                         "number > 0 Hz")
    if args.format == "comtrade" and args.metrics:
        raise ValueError("parameter '--metrics' is not allowed with --format comtrade: "
                         "metric tables are CSV")
    if args.binary32 and args.rev != 2013:
        raise ValueError("parameter '--binary32' is not allowed with --rev 1999: 32-bit "
                         "binary files exist from the 2013 revision on")
    paths = [Path(p) for p in args.results]
    many = len(paths) > 1 and not args.metrics
    folder = None
    if args.out and (many or is_folder_arg(args.out)):
        folder = out_folder(args.out, f"{len(paths)} results are exported" if many
                            else "it is a folder")
    datasets = [load_result(p) for p in paths]
    labels = result_labels(paths) if folder is not None and many else None
    explicit = bool(args.out)

    if args.metrics:
        from mmcsim.io.csv import write_metrics_csv
        from mmcsim.io.dataset import config_of
        from mmcsim.results import Result
        from mmcsim.results.needs import check_signals

        for p, ds in zip(paths, datasets, strict=True):
            if not config_of(ds):
                raise ValueError(f"{p}: not an mmcsim result (no 'config_json' attribute): "
                                 "no metrics can be computed")
            check_signals(ds.data_vars, "metrics", str(p))
        if folder is not None:
            target = inside(folder, files.METRICS_TABLE)
            refuse_existing([target], args.force)
        elif args.out:
            target = out_file(args.out, args.force)
        else:
            target = paths[0].parent / files.METRICS_TABLE
            check_output_folder(target.parent, "the result's folder")
            refuse_existing([target], args.force)
        rows = []
        for p, ds in zip(paths, datasets, strict=True):
            r = Result(ds)
            cfg = r.config
            with about(p):
                rows.append({"file": str(p), "scenario": cfg.get("name", ""),
                             "method": cfg.get("control", {}).get("method", ""),
                             "model": cfg.get("sim", {}).get("model", ""), **r.metrics()})
        print(write_metrics_csv(rows, target))
        return EXIT_OK

    # targets, all checked before the first file is written
    targets: list[Path] = []
    for i, (p, ds) in enumerate(zip(paths, datasets, strict=True)):
        name = (name_component(ds.attrs.get("scenario", "") or p.stem)
                if args.format == "comtrade" else files.SIGNALS_CSV)
        if folder is not None:
            t = inside(folder, files.prefixed(labels[i] if labels else None, name))
        elif args.out:
            t = out_file(args.out, True)
        else:
            t = inside(p.parent, name)
        targets.append(t)
    written = [f for t in targets for f in (_stem_files(t) if args.format == "comtrade" else [t])]
    if not explicit:
        for t in {t.parent for t in targets}:
            check_output_folder(t, "the result's folder")
    refuse_existing(written, args.force)  # as mmcsim run: nothing is overwritten without --force

    from mmcsim.io.export import prepare_export

    data_format = "BINARY32" if args.binary32 else "BINARY" if args.binary else "ASCII"
    fmt = data_format if args.format == "comtrade" else "CSV"
    exports = []
    for p, ds in zip(paths, datasets, strict=True):  # every export checked before writing
        with about(p):
            exports.append(prepare_export(ds, args.signals, args.rate, fmt, args.allow_large,
                                          lift=LIFT))
    if args.format == "comtrade":
        from mmcsim.io.comtrade import write_comtrade

        for ex, stem in zip(exports, targets, strict=True):
            write_comtrade(ex, stem, rev=args.rev, data_format=data_format)
            for f in _stem_files(stem):  # .cfg, .dat and .hdr
                print(f)
        return EXIT_OK
    from mmcsim.io.csv import write_signals_csv

    for ex, target in zip(exports, targets, strict=True):
        print(write_signals_csv(ex, target))
    return EXIT_OK

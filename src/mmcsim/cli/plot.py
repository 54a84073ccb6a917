"""``mmcsim plot``: figures from saved results.

All inputs are checked before anything is drawn: the kinds, the format, ``--out``, every
result file and the signals each figure needs (:mod:`mmcsim.results.needs`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from mmcsim._text import shown
from mmcsim.cli._common import (
    EXIT_CODES_HELP,
    EXIT_OK,
    about,
    is_folder_arg,
    out_file,
    out_folder,
    refuse_existing,
    result_labels,
)
from mmcsim.io import outputs as files
from mmcsim.io.outputs import FIGURE_FORMATS

NAME = "plot"
HELP = f"draw figures from saved {files.RESULT} files"
DESCRIPTION = (
    "Draw figures from saved results. By default each figure is written next to its result "
    "file as <kind>.<format>; kind 'compare' overlays several results (e.g. one per method) in "
    "compare_vertical.<format> and compare_horizontal.<format>. --out is a file (with its "
    "extension) for one figure or the compare pair, else a folder (a name without extension, "
    "an existing folder, or a name ending with '/'). Existing files (also the default ones "
    "next to the result) are not overwritten without --force."
)
EPILOG = (
    "examples:\n  mmcsim plot out/ac_C-m4-averaged/result.nc\n"
    "  mmcsim plot out/ac_C-m4-averaged/result.nc --kind energies,udiff0 --format pdf\n"
    "  mmcsim plot out/ac_C-m*-averaged/result.nc --kind compare --out out/compare.png\n"
    "  mmcsim plot out/*/result.nc --kind summary,compare --out out/figures/\n\n"
    + EXIT_CODES_HELP
)


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``mmcsim plot``.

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
    p.add_argument("--kind", default="summary",
                   help="comma-separated plot kinds (mmcsim list plots); default summary")
    p.add_argument("--out", default=None,
                   help="output file for one figure (one result and one kind, or the compare "
                        "pair: <stem>.<ext> and <stem>_horizontal.<ext>); a folder for "
                        "several, where figures are named <kind>.<format> (<result "
                        "folder>_<kind>.<format> for several results)")
    p.add_argument("--format", default="png", help="file format: png, pdf, svg (default png)")
    p.add_argument("--force", action="store_true",
                   help="overwrite existing figure files (without it an existing file is "
                        "refused, exit code 2)")
    return p


def _identity(res: Any) -> tuple[str, str, str]:
    cfg = res.config
    name = str(cfg.get("name", res.attrs.get("scenario", "?")))
    method = str(cfg.get("control", {}).get("method", "?"))
    model = str(cfg.get("sim", {}).get("model", "?"))
    return name, method, model


def compare_labels(items: list[tuple[Path, Any]]) -> tuple[dict[str, Any], str]:
    """Legend labels and a title for the compare figure of several results.

    The labels say what differs between the results (scenario, method, model), the title
    what they share; results that do not differ in any of them are told apart by their
    folder name.

    Parameters
    ----------
    items : list of (Path, Result)
        The result files and results.

    Returns
    -------
    (dict, str)
        Label -> result (in the given order) and the title, e.g. ``"ac_C, averaged model"``.
    """
    from mmcsim.io.dataset import method_title

    ids = [_identity(r) for _, r in items]
    vary = [len({i[k] for i in ids}) > 1 for k in range(3)]
    if not any(vary):
        vary[1] = True  # the same run several times: label by method, then by folder
    labels: list[str] = []
    for name, method, model in ids:
        parts = []
        if vary[0]:
            parts.append(name)
        if vary[1]:
            parts.append(method_title(method))
        if vary[2]:
            parts.append(f"{model} model")
        labels.append(", ".join(parts))
    if len(set(labels)) < len(labels):
        folders = [p.resolve().parent.name or p.stem for p, _ in items]
        labels = [f"{lab} ({f})" for lab, f in zip(labels, folders, strict=True)]
    if len(set(labels)) < len(labels):
        labels = [f"{lab} #{i + 1}" for i, lab in enumerate(labels)]
    common = []
    if not vary[0]:
        common.append(ids[0][0])
    if not vary[1]:
        common.append(f"Method {ids[0][1]}")
    if not vary[2]:
        common.append(f"{ids[0][2]} model")
    title = ", ".join(common) or "different scenarios, methods and models"
    return dict(zip(labels, [r for _, r in items], strict=True)), title


def main(args: argparse.Namespace) -> int:
    """Run ``mmcsim plot``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (:func:`add_arguments`).

    Returns
    -------
    int
        The exit code.
    """
    from mmcsim.io.paths import check_output_folder, inside
    from mmcsim.results import PLOT_KINDS, Result
    from mmcsim.results.needs import check_signals

    allowed = [*PLOT_KINDS, "compare"]
    kinds = [k.strip() for k in args.kind.split(",") if k.strip()]
    if not kinds:
        raise ValueError(f"parameter '--kind' = {shown(args.kind)} is not allowed: name at least "
                         f"one plot kind of {allowed}")
    for k in kinds:
        if k not in allowed:
            raise ValueError(f"parameter '--kind' = {shown(k)} is not allowed: must be one of "
                             f"{allowed}")
    fmt = args.format.lstrip(".").lower()
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"parameter '--format' = {shown(args.format)} is not allowed: must be one "
                         f"of {list(FIGURE_FORMATS)}")
    single = [k for k in kinds if k != "compare"]
    n_single = len(args.results) * len(single)
    folder = file_target = None
    if args.out:
        if is_folder_arg(args.out) or not Path(args.out).suffix:
            folder = out_folder(args.out, "it is a folder")
        else:
            one_file = (n_single == 1 and "compare" not in kinds) or n_single == 0
            if not one_file:
                out_folder(args.out, f"{len(args.results)} result(s) x kinds {kinds} make "
                                     "several figures")
            if Path(args.out).suffix.lstrip(".").lower() not in FIGURE_FORMATS:
                raise ValueError(f"parameter '--out' = {shown(args.out)} is not allowed: a figure "
                                 f"file ends with one of {['.' + f for f in FIGURE_FORMATS]}")
            file_target = out_file(args.out, args.force)

    results = [(Path(p), Result.load(p)) for p in args.results]
    for p, r in results:
        for k in kinds:
            check_signals(r.signals, k, str(p))
    labels_of = result_labels([p for p, _ in results]) if (
        folder and single and len(results) > 1) else None

    plan: list[tuple[str, int | None, Path]] = []  # (kind or compare_<q>, result index, path)
    if "compare" in kinds:
        for q in files.COMPARE_QUANTITIES:
            if folder is not None:
                target = inside(folder, files.compare_name(q, fmt))
            elif file_target is not None:
                o = file_target
                target = o if q == "vertical" else o.with_name(f"{o.stem}_{q}{o.suffix}")
            else:
                target = results[0][0].parent / files.compare_name(q, fmt)
            plan.append((f"compare_{q}", None, target))
    for i, (p, _) in enumerate(results):
        for k in single:
            name = files.figure_name(k, fmt)
            if folder is not None:
                target = inside(folder, files.prefixed(labels_of[i] if labels_of else None,
                                                       name))
            elif file_target is not None:
                target = file_target
            else:
                target = p.parent / name
            plan.append((k, i, target))
    paths = [t for _, _, t in plan]
    dup = sorted({str(t) for t in paths if paths.count(t) > 1})
    if dup:
        raise ValueError(f"several figures would be written to {shown(dup[0])}: give the results "
                         "one at a time, or --out a folder")
    if folder is None and file_target is None:
        for t in {t.parent for t in paths}:
            check_output_folder(t, "the result's folder")
    refuse_existing(paths, args.force)  # as mmcsim run: nothing is overwritten without --force

    import matplotlib

    matplotlib.use("Agg")
    from mmcsim.plots import plot_method_comparison, save_figure

    labelled, title = compare_labels(results) if "compare" in kinds else ({}, "")
    for what, i, target in plan:
        if i is None:
            with about(", ".join(str(p) for p, _ in results)):
                h = plot_method_comparison(labelled, quantity=what.split("_", 1)[1])
            h.fig.suptitle(title, x=0.01, ha="left", fontsize=9)
            fig = h.fig
        else:
            with about(results[i][0]):
                fig = results[i][1].plot(what)
        save_figure(fig, target)
        print(target)
    return EXIT_OK

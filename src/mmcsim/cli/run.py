"""``mmcsim run``: simulate one scenario and write its result folder.

Everything is checked before the simulation starts: the scenario (file, ``--set``, options),
the chosen signals, the output folder, the operating point and the resources
(:mod:`mmcsim.studies.budget`). Then the run, then the files, each written atomically.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mmcsim._text import shown, shown_path
from mmcsim.cli._common import (
    EXIT_CODES_HELP,
    EXIT_FAILED,
    EXIT_OK,
    LIFT,
    add_allow_large,
    fail,
    note,
    warn,
)
from mmcsim.io import outputs as files

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr

    from mmcsim.config import ScenarioFile
    from mmcsim.studies.scenario import Scenario

#: Built-in case of a bare ``mmcsim run``: AC-grid singular sag C, Method 4, averaged model.
DEFAULT_CASE = "ac_C"

NAME = "run"
HELP = f"simulate one scenario and write {files.RESULT}, config, metrics, figure"
DESCRIPTION = (
    f"Simulate one scenario (a built-in name or a TOML scenario file). Writes {files.RESULT} "
    f"(netCDF), {files.CONFIG_TOML} and {files.CONFIG_JSON} (the resolved configuration), "
    f"{files.METRICS} and {files.SUMMARY_FIGURE} into the output folder, each atomically. "
    "Everything is checked before the simulation starts. An existing non-empty output folder "
    "is refused unless --force is given, which replaces the mmcsim outputs in it (also the "
    "figures and exports of mmcsim plot/export) and leaves other files alone. A tripped "
    "converter is a valid outcome (exit code 0)."
)
EPILOG = (
    f"examples:\n  mmcsim run                       # {DEFAULT_CASE}, Method 4, averaged model\n"
    "  mmcsim run internal_D --method 2 --model submodule --out out/intD_m2\n"
    "  mmcsim run my_case.toml --quiet\n"
    "  mmcsim run ac_C --set sim.t_end=1.0 --set control.v_sm_max=1.3\n"
    "  mmcsim run ac_C --set control.protection=false     # booleans: true or false\n"
    "  mmcsim run out/ac_C-m4-averaged/config.toml --set fault.t_clear=1.0 --out "
    "out/ac_C_clear1\n\n" + EXIT_CODES_HELP
)


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``mmcsim run``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The (sub)parser.

    Returns
    -------
    argparse.ArgumentParser
        The same parser.
    """
    from mmcsim.config import DEFAULT_REC_DT

    p.add_argument("scenario", nargs="?", default=DEFAULT_CASE,
                   help=f"built-in scenario (mmcsim list) or a .toml file (default "
                        f"{DEFAULT_CASE})")
    p.add_argument("--method", default=None, metavar="METHOD",
                   help="AC additive current reference method: 0-4 the paper's, 5 the joint "
                        "allocation, or the import path package.module:function of your own "
                        "(default 4 or the file's; mmcsim list methods)")
    p.add_argument("--model", choices=("averaged", "submodule"), default=None,
                   help="arm model (default: averaged, or the file's)")
    p.add_argument("--timing", choices=("short", "paper"), default=None,
                   help="fault timing: short = fault 0.5-2.0 s, end 3.0 s (default); paper = "
                        "2-5 s, end 7 s")
    p.add_argument("--rec-dt", type=float, default=None, metavar="SECONDS",
                   help=f"recording interval in s (default {DEFAULT_REC_DT:g}, or the file's)")
    p.add_argument("--set", action="append", default=None, metavar="SECTION.KEY=VALUE",
                   help="override one setting, e.g. --set fault.t_clear=1.2 (repeatable; "
                        "values are TOML: booleans true/false, strings may be unquoted)")
    p.add_argument("--signals", default=None,
                   help="keep only these signals in result.nc, e.g. u_g,i_s,E_ul_f,U0dc (the "
                        "signals of the metrics are always kept)")
    p.add_argument("--out", default=None,
                   help="output folder (default out/<scenario>-m<method>-<model>, the "
                        "function's name for your own method); an "
                        "existing non-empty folder needs --force")
    p.add_argument("--force", action="store_true",
                   help="write into an existing non-empty output folder (replaces its mmcsim "
                        "outputs)")
    add_allow_large(p)
    p.add_argument("--no-figure", action="store_true", help="skip summary.png")
    p.add_argument("--quiet", "-q", action="store_true",
                   help="no progress bar, estimate or compilation notice")
    return p


def resolve(args: argparse.Namespace) -> tuple[ScenarioFile, tuple[str, ...] | None, str]:
    """Resolve the positional (built-in name or TOML file) with the command-line overrides.

    Parameters
    ----------
    args : argparse.Namespace
        ``scenario``, ``method``, ``model``, ``timing``, ``rec_dt``, ``set``, ``signals``.

    Returns
    -------
    (ScenarioFile, tuple of str or None, str)
        The resolved file, the signals to keep (None: all) and where they were given.
    """
    from mmcsim.config import parse_set_overrides, read_toml, scenario_from_config
    from mmcsim.io.paths import user_path
    from mmcsim.studies.paper import PAPER_SCENARIOS

    target = args.scenario
    user_path(target, "scenario")
    if target in PAPER_SCENARIOS:
        d: dict = {"base": target}
        source = target
    else:
        p = Path(target)
        if p.suffix.lower() != ".toml" and not p.exists():
            raise ValueError(f"scenario {shown(target)} is neither a built-in scenario (mmcsim "
                             "list) nor a .toml file")
        d = read_toml(p, "scenario file")
        source = str(p)
    sets = parse_set_overrides(args.set)
    check_option_conflicts(args, sets)
    for key, sec in (("method", "control"), ("model", "sim")):
        val = getattr(args, key)
        if val is not None:
            d[key] = val
            if isinstance(d.get(sec), dict):
                d[sec].pop(key, None)
    if args.timing is not None:
        d["timing"] = args.timing
    if args.rec_dt is not None:
        if not isinstance(d.setdefault("sim", {}), dict):
            raise ValueError(f"{source}: parameter 'sim' is not a table")
        d["sim"]["rec_dt"] = args.rec_dt
    for sec, vals in sets.items():
        if not isinstance(vals, dict):
            d[sec] = vals
            continue
        if not isinstance(d.get(sec, {}), dict):
            raise ValueError(f"parameter '--set {sec}...' is not allowed: {shown(sec)} is not a "
                             "section")
        d.setdefault(sec, {}).update(vals)
    sf = scenario_from_config(d, source=source)
    signals = sf.signals
    origin = f"{source}: parameter 'output.signals'"
    if args.signals is not None:
        from mmcsim.io.signals import parse_signal_specs

        specs = parse_signal_specs(args.signals)
        if not specs:
            raise ValueError(f"parameter '--signals' = {shown(args.signals)} is not allowed: name "
                             "at least one signal, e.g. u_g,i_s")
        signals = tuple(s.split(":")[0].split("[")[0] for s in specs)
        origin = "parameter '--signals'"
    return sf, signals, origin


#: The options of ``mmcsim run`` that set a scenario key, and the keys ``--set`` can give them
#: under (a top-level key of a scenario file, or ``section.key``).
OPTION_KEYS = {"method": ("method", "control.method"), "model": ("model", "sim.model"),
               "timing": ("timing",), "rec_dt": ("sim.rec_dt",),
               "signals": ("output.signals",)}


def check_option_conflicts(args: argparse.Namespace, sets: dict) -> None:
    """Refuse an option and a ``--set`` that give the same key different values.

    Both are on the same command line, so neither can be meant to override the other (an
    option or ``--set`` does override the scenario file). The same value given twice is
    accepted.

    Parameters
    ----------
    args : argparse.Namespace
        ``method``, ``model``, ``timing``, ``rec_dt``, ``signals``.
    sets : dict
        The parsed ``--set`` items (:func:`mmcsim.config.parse_set_overrides`).

    Raises
    ------
    ValueError
        ``parameter '--rec-dt' = 0.001 contradicts '--set sim.rec_dt=0.002': give it once``.
    """
    from mmcsim._text import shown

    for opt, keys in OPTION_KEYS.items():
        val = getattr(args, opt, None)
        if val is None:
            continue
        for key in keys:
            sec, _, name = key.rpartition(".")
            table = sets.get(sec) if sec else sets
            if not isinstance(table, dict) or name not in table:
                continue
            given = table[name]
            same = given == val or str(given) == str(val)
            if opt == "signals":
                from mmcsim.io.signals import parse_signal_specs

                same = parse_signal_specs(val) == parse_signal_specs(
                    given if isinstance(given, (str, list)) else str(given))
            if not same:
                flag = "--" + opt.replace("_", "-")
                raise ValueError(f"parameter '{flag}' = {shown(val)} contradicts '--set "
                                 f"{key}={shown(given)}': give it once")


def default_out(sc: Scenario) -> Path:
    """``out/<name>-<method label>-<model>``, the name made a safe file-name component.

    The method label is ``m4`` for a built-in, the function's name for any other.

    Parameters
    ----------
    sc : Scenario
        The scenario.

    Returns
    -------
    pathlib.Path
    """
    from mmcsim.io.paths import inside, name_component
    from mmcsim.methods import resolve_method

    label = resolve_method(sc.control.method).label
    return inside(Path("out"), name_component(f"{sc.name}-{label}-{sc.sim.model}"))


def stale_outputs(folder: Path) -> list[Path]:
    """Files in a folder that an earlier ``mmcsim run``, ``plot`` or ``export`` wrote there.

    ``--force`` removes them before the new result is written, so no figure or export of
    the previous run is left next to the new result. Other files are left alone.

    Parameters
    ----------
    folder : Path
        The output folder.

    Returns
    -------
    list of Path
    """
    from mmcsim.results import PLOT_KINDS

    if not folder.is_dir():
        return []
    present = [p for p in folder.iterdir() if p.is_file()]
    names = {p.name for p in present}
    return [p for p in present if files.is_output(p.name, names, PLOT_KINDS)]


def engine_needs_compiling(model: str = "averaged") -> bool | None:
    """Whether the engine will be compiled for ``model`` (no usable numba cache), None if unknown.

    The loop is compiled once per arm model (the plant's type differs: the arm-averaged plant
    carries no per-submodule arrays), so the question is whether a version for that plant is
    in memory or in the cache index.

    Parameters
    ----------
    model : {"averaged", "submodule"}
        The run's arm model.

    Returns
    -------
    bool or None
    """
    try:
        from numba import types

        from mmcsim.sim.kernel import run_loop

        def for_model(sig) -> bool:
            averaged = sig[1].types[2] == types.none  # the plant's ``sm`` field
            return averaged == (model == "averaged")

        if any(for_model(sig) for sig in run_loop.signatures):
            return False
        index = run_loop._cache._cache_file._load_index()
        return not any(for_model(key[0]) for key in index)
    except Exception:  # noqa: BLE001 - private numba API: say nothing rather than fail
        return None


def progress_bar(t_end: float, quiet: bool, stream: Any = None, force: bool = False,
                 delay: float = 2.0) -> tuple[Any, Callable[[float, float], None] | None]:
    """Make a tqdm bar over simulated time, shown after ``delay`` s of wall time on a terminal.

    The bar stays on its line when closed (``leave=True``), so whatever is printed next (the
    summary line) starts on a line of its own.

    Parameters
    ----------
    t_end : float
        Simulated time, s.
    quiet : bool
        No bar.
    stream : file, optional
        Where to draw (default stderr).
    force : bool
        Draw even when stdout and stderr are not terminals.
    delay : float
        Wall time before the bar appears, s.

    Returns
    -------
    (tqdm or None, callable or None)
        The bar and the ``progress(t_done, total)`` callback.
    """
    stream = stream or sys.stderr
    if quiet or not (force or (sys.stdout.isatty() and sys.stderr.isatty())):
        return None, None
    import shutil

    from tqdm import tqdm

    size = shutil.get_terminal_size()
    bar = tqdm(total=t_end, unit="s sim", delay=delay, leave=True, file=stream,
               ncols=min(100, size.columns), nrows=max(2, size.lines),
               bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s simulated [{elapsed}<{remaining}]")
    t_start = time.perf_counter()

    def cb(t_done: float, total: float) -> None:
        bar.n = min(float(t_done), float(total))
        if time.perf_counter() - t_start >= delay:  # short runs stay silent
            bar.refresh()

    return bar, cb


def main(args: argparse.Namespace) -> int:
    """Run ``mmcsim run``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (:func:`add_arguments`).

    Returns
    -------
    int
        The exit code.
    """
    from mmcsim.io.paths import check_output_folder, user_path
    from mmcsim.results.needs import kept_signals
    from mmcsim.sim.signals import check_signal_names
    from mmcsim.studies.budget import check_scenario
    from mmcsim.studies.scenario import check_operating_point, scenario_warnings

    sf, signals, origin = resolve(args)
    sc = sf.scenario
    keep_names = None
    if signals:
        check_signal_names(signals, origin)
        keep_names = kept_signals(signals)
    out = user_path(args.out, "--out") if args.out else default_out(sc)
    check_output_folder(out)
    if out.is_dir() and any(out.iterdir()) and not args.force:
        raise ValueError(f"output folder {shown_path(out)} exists and is not empty: pass --force "
                         "to overwrite its files or --out to choose another folder")
    allow_large = args.allow_large or sf.allow_large
    est = check_scenario(sc, allow_large=allow_large,
                         lift=f"{LIFT} (or [output] allow_large = true)")
    check_operating_point(sc)
    for w in scenario_warnings(sc):
        warn(w)
    if not args.quiet:
        if est.wall_s > 10 or allow_large:
            note(f"{sc.name}: {est.text()} (estimate)")
        if engine_needs_compiling(sc.sim.model):
            note("compiling the simulation engine (first run only, under a minute)...")

    bar, cb = progress_bar(sc.sim.t_end, args.quiet)
    t0 = time.perf_counter()
    try:
        ds = sc.run(progress=cb, allow_large=True).to_xarray()  # checked above
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    return write_outputs(sc, ds, out, keep_names, signals, sf.allow_large, args, wall)


def write_outputs(sc: Scenario, ds: xr.Dataset, out: Path,
                  keep_names: tuple[str, ...] | None, signals: tuple[str, ...] | None,
                  allow_large: bool, args: argparse.Namespace, wall: float) -> int:
    """Write the result folder of a finished run and print the summary line.

    Parameters
    ----------
    sc : Scenario
        The scenario.
    ds : xarray.Dataset
        Its result.
    out : Path
        The output folder (checked).
    keep_names : tuple of str or None
        The signals to keep in ``result.nc`` (None: all).
    signals : tuple of str or None
        The signals the user chose (written to ``config.toml``).
    allow_large : bool
        The scenario file's ``[output] allow_large``, written back to ``config.toml`` (a
        ``--allow-large`` on the command line is not: it applies to this run only).
    args : argparse.Namespace
        ``force`` and ``no_figure``.
    wall : float
        Wall time of the run, s.

    Returns
    -------
    int
        The exit code.
    """
    from mmcsim.config import write_config
    from mmcsim.io.csv import write_metrics_csv
    from mmcsim.results import Result

    res = Result(ds)
    metrics = res.metrics()
    keep = ds
    if keep_names:
        keep = ds[[s for s in keep_names if s in ds.data_vars]]
        keep.attrs = dict(ds.attrs)
    if args.force:
        for p in stale_outputs(out):
            p.unlink()
    out.mkdir(parents=True, exist_ok=True)
    write_config(sc, out, signals, allow_large=allow_large)
    Result(keep).save(out / files.RESULT)
    row = {"scenario": sc.name, "method": sc.control.method, "model": sc.sim.model, **metrics}
    write_metrics_csv(row, out / files.METRICS)
    if not args.no_figure:
        import matplotlib

        matplotlib.use("Agg")
        from mmcsim.plots import save_figure

        save_figure(res.plot("summary"), out / files.SUMMARY_FIGURE)
    sys.stderr.flush()
    print(f"{res.summary()} [{wall:.1f} s wall] -> {out}/", flush=True)
    if res.status not in ("completed", "tripped"):
        detail = str(ds.attrs.get("bound_violation", "")) or (
            f"{res.status} at t = {res.stop_time:.4f} s")
        return fail(f"the simulation stopped: {detail} (outputs written to {out}/)",
                    EXIT_FAILED)
    return EXIT_OK

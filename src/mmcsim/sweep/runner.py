"""Run a study: serial, joblib (local cores) or Dask distributed, behind one code path.

Every backend turns the pending grid points into a stream of result rows *in completion order*;
one consumer appends each row to ``results.csv`` (flush + fsync, so a killed sweep loses no
finished run), optionally writes the run's dataset atomically to ``runs/<run_id>.nc``, and
updates the progress bar. When the stream is exhausted the table is rewritten sorted by grid
index, atomically, so the final file is independent of the backend, the number of workers and
the completion order. ``resume=True`` reads the existing table and skips the finished run ids.

A failing run (invalid parameters, an exception in the engine) is recorded with
``outcome = "error"`` and its message in ``error``; a numerical blow-up is recorded with the
engine's status (``outcome = "blow-up"``). Neither stops the sweep.

Cells follow the project's CSV convention (``mmcsim.io.write_metrics_csv``, ``metrics.csv``):
booleans are ``true`` / ``false``, NaN (and None) is an empty cell; other floats are written by
``repr`` (round-trip exact). :func:`load_results` parses them back; on resume, the text cells of
a table written before this convention (``True`` / ``False`` / ``nan``) are normalised.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mmcsim._text import shown
from mmcsim.io._atomic import write_bytes_atomic, write_text_atomic
from mmcsim.results.metrics import FLAG_COLUMNS
from mmcsim.results.needs import METRIC_SIGNALS
from mmcsim.results.outcomes import ERROR, OUTCOMES, run_outcome
from mmcsim.studies.scenario import Scenario
from mmcsim.sweep.study import GridPoint, Study

if TYPE_CHECKING:  # pragma: no cover
    from mmcsim.studies.budget import Estimate

TABLE_NAME = "results.csv"
TIMING_NAME = "timing.csv"
BACKENDS = ("serial", "joblib", "dask")

_WARMED: set[str] = set()


# ----------------------------------------------------------------------------- worker side
def warm_up(model: str = "averaged") -> float:
    """Run a tiny simulation of ``model`` once per process (loads or compiles its loop).

    The loop is compiled once per arm model, so each model a worker runs is warmed apart; for
    the arm-averaged model also the batched loop (two runs side by side).

    Parameters
    ----------
    model : {"averaged", "submodule"}
        Arm model of the runs that follow.

    Returns
    -------
    float
        Wall time of the warm-up in s (0 if the process was already warm for ``model``).
    """
    if model in _WARMED:
        return 0.0
    t0 = time.perf_counter()
    from mmcsim.studies.scenario import scenario_from_dict

    # a 2 ms compile run of the process, not one of the user's: no budget check
    sc = scenario_from_dict({"sim": {"model": model, "t_end": 0.002, "rec_dt": 1e-3}})
    sc.run(allow_large=True)
    if model == "averaged":  # and the batched loop the sweep's averaged runs share
        from mmcsim.sim.simulate import simulate_batch

        simulate_batch([sc.simulate_kwargs(allow_large=True)] * 2)
    _WARMED.add(model)
    return time.perf_counter() - t0


def run_point(run_id: str, scenario: Scenario | dict | None, overrides: dict, error: str,
              metrics: tuple, want_netcdf: bool) -> dict:
    """Run one grid point (executed on the worker; never raises).

    Parameters
    ----------
    run_id : str
        The run id (returned unchanged).
    scenario : Scenario, dict or None
        The resolved scenario (or its dictionary), or None if the point did not validate.
    overrides : dict
        The point's overrides (only used to re-raise the validation error on the worker).
    error : str
        Validation error of the point ("" if valid).
    metrics : tuple of str
        Metric columns to return.
    want_netcdf : bool
        Also return the dataset as netCDF bytes (the client writes it).

    Returns
    -------
    dict
        ``run_id``, the metrics, ``outcome``, ``trip_delay_s``, ``error``, ``wall_s``,
        ``worker`` and optionally ``netcdf`` (bytes).
    """
    return run_points([(run_id, scenario, overrides, error, metrics, want_netcdf)])[0]


def run_points(tasks: list[tuple]) -> list[dict]:
    """Run grid points, those that can share a compiled loop side by side (never raises).

    The runs go through :func:`mmcsim.sim.simulate.simulate_batch`: runs of the arm-averaged
    model with the same engine settings, grid frequency and start step share one loop, up to
    :data:`mmcsim.sim.batch_kernel.LANES` at a time (the same results to the bit as one by
    one). ``wall_s`` of a row is its share of the batch's time.

    Parameters
    ----------
    tasks : list of tuple
        The arguments of :func:`run_point`, one tuple per point.

    Returns
    -------
    list of dict
        The rows of :func:`run_point`, in order.
    """
    from mmcsim.sim import prefix
    from mmcsim.sim.simulate import simulate_batch
    from mmcsim.studies.scenario import scenario_from_dict

    for model in sorted({_model_of(t[1]) for t in tasks}):
        if model in ("averaged", "submodule"):
            warm_up(model)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = [{"run_id": t[0]} for t in tasks]
    scs: list[Any] = [None] * len(tasks)
    calls, where = [], []
    for i, (_rid, scenario, _ov, error, _m, want_netcdf) in enumerate(tasks):
        try:
            if scenario is None:
                raise ValueError(error or "invalid scenario")
            sc = scenario if isinstance(scenario, Scenario) else scenario_from_dict(scenario)
            # the run's budget was checked by run_sweep before dispatch, with the caller's
            # limits and allow_large (a second check here would ignore both); a run whose
            # dataset is not saved builds only what its metrics read
            calls.append(sc.simulate_kwargs(allow_large=True, prefix=prefix.PROCESS,
                                            signals=None if want_netcdf else METRIC_SIGNALS))
            scs[i] = sc
            where.append(i)
        except Exception as exc:  # noqa: BLE001 - a failing run is recorded, not raised
            _failed(rows[i], tasks[i], exc)
    try:
        results = simulate_batch(calls)
    except Exception as exc:  # noqa: BLE001 - never raises: every run of the batch failed
        results = [exc] * len(calls)
    for i, res in zip(where, results, strict=True):
        try:
            if isinstance(res, Exception):
                raise res
            _fill_row(rows[i], scs[i], res, tasks[i][4], tasks[i][5])
        except Exception as exc:  # noqa: BLE001 - a failing run is recorded, not raised
            _failed(rows[i], tasks[i], exc)
    wall = (time.perf_counter() - t0) / max(len(tasks), 1)
    worker = f"{os.uname().nodename}:{os.getpid()}"
    for row in rows:
        row["wall_s"] = wall
        row["worker"] = worker
    return rows


def _model_of(scenario: Scenario | dict | None) -> str:
    if isinstance(scenario, Scenario):
        return scenario.sim.model
    return (scenario or {}).get("sim", {}).get("model", "averaged")


def _fill_row(row: dict, sc: Scenario, res: Any, metrics: tuple, want_netcdf: bool) -> None:
    """The metrics, outcome and trip delay of a run's result into its row."""
    from mmcsim.results.metrics import run_metrics

    ds = res.to_xarray()
    m = run_metrics(ds)
    row.update({k: m[k] for k in metrics})
    row["outcome"] = run_outcome(m)
    t_trip = m["trip_time_s"]
    row["trip_delay_s"] = float(f"{t_trip - sc.fault.t_start:.12g}") if (
        m["tripped"] and sc.fault.kind != "none") else math.nan
    row["error"] = ""
    if want_netcdf:
        row["netcdf"] = bytes(ds.to_netcdf(engine="h5netcdf"))


def _failed(row: dict, task: tuple, exc: BaseException) -> None:
    """A failed run's row: empty metrics, outcome ``error`` and the message."""
    msg = str(exc).splitlines()[0] if str(exc) else ""
    for k in list(row):
        if k != "run_id":
            del row[k]
    row.update({k: "" for k in task[4]})
    row.update(outcome=ERROR, trip_delay_s=math.nan,
               error=task[3] or f"{type(exc).__name__}: {msg}")


def _lost(task: tuple, exc: BaseException) -> list[dict]:
    """Rows of a batch (a task of :func:`run_points`) whose worker died."""
    return [_lost_run(t, exc) for t in task[0]]


def _lost_run(task: tuple, exc: BaseException) -> dict:
    """Row of a run whose worker died (the task itself never returned)."""
    msg = str(exc).splitlines()[0] if str(exc) else ""
    row: dict[str, Any] = {"run_id": task[0], **{k: "" for k in task[4]}}
    row.update(outcome=ERROR, trip_delay_s=math.nan, error=f"{type(exc).__name__}: {msg}",
               wall_s=math.nan, worker="")
    return row


def batch_tasks(tasks: list[tuple], workers: int = 1) -> list[list[tuple]]:
    """The tasks of a sweep in batches of runs that can share a compiled loop.

    Runs of the arm-averaged model whose engine settings
    (:func:`mmcsim.sim.batch.shared_settings`), grid frequency and fault start are equal go
    together, in the order of the sweep; every other run is a batch of its own
    (where the runs of a batch then start is decided on the worker,
    :func:`mmcsim.sim.batch.batch_key`). A batch holds
    :data:`mmcsim.sim.batch_kernel.LANES` runs at most, and fewer when the sweep is small:
    at least four batches per worker, so that every worker has work and the last batches
    finish together.

    Parameters
    ----------
    tasks : list of tuple
        Tasks of :func:`run_point`.
    workers : int
        Processes (or threads) that run the batches.

    Returns
    -------
    list of list of tuple
    """
    from mmcsim.sim.batch import shared_settings
    from mmcsim.sim.batch_kernel import LANES

    size = max(1, min(LANES, len(tasks) // (4 * max(workers, 1))))
    open_: dict[tuple, list[tuple]] = {}
    out: list[list[tuple]] = []
    for t in tasks:
        sc = t[1]
        if not isinstance(sc, Scenario) or sc.sim.model != "averaged":
            out.append([t])
            continue
        key = (shared_settings(sc.sim), sc.params.omega,
               sc.fault.kind != "none" and sc.fault.t_start)
        group = open_.setdefault(key, [])
        if not group:
            out.append(group)
        group.append(t)
        if len(group) == size:
            del open_[key]
    return out


def _task(p: GridPoint, study: Study) -> tuple:
    return (p.run_id, p.scenario if p.resolved is None else p.resolved, p.overrides, p.error,
            tuple(study.metrics), bool(study.save_netcdf))


# ----------------------------------------------------------------------------- backends
def _serial(tasks: list[tuple], func: Callable = run_point, **_: Any) -> Iterator[Any]:
    for t in tasks:
        yield func(*t)


def _joblib(tasks: list[tuple], n_jobs: int | None = None, func: Callable = run_point,
            **_: Any) -> Iterator[dict]:
    try:
        from joblib import Parallel, delayed, effective_n_jobs
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("the joblib backend needs joblib: pip install 'mmcsim[sweep]'") \
            from exc
    par = Parallel(n_jobs=n_jobs or -1, return_as="generator_unordered", batch_size=1,
                   pre_dispatch="2*n_jobs")
    # with one job joblib runs the tasks here, in this process, which must keep its Ctrl-C
    workers = effective_n_jobs(n_jobs or -1) > 1
    with _workers_ignore_sigint() if workers else nullcontext():
        results = par(delayed(_in_worker)(os.getpid(), func, *t) for t in tasks)
    yield from results


def _in_worker(parent: int, func: Callable, *args: Any) -> Any:
    """Run one task of :func:`_joblib`; in a worker process, with Ctrl-C ignored there too.

    The worker processes start with SIGINT ignored (:func:`_workers_ignore_sigint`); one that
    the pool starts again later (an idle worker that timed out) did not, and ignores it from
    its first task on. A task that runs in the sweep's own process (``parent``) leaves it.
    """
    if os.getpid() != parent:
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return func(*args)


@contextmanager
def _workers_ignore_sigint() -> Iterator[None]:
    """Start worker processes that ignore Ctrl-C (SIGINT); this process still gets it.

    A Ctrl-C in a terminal goes to the whole process group. Workers that received it would
    each print a traceback (often in the middle of their imports); instead this process
    stops the sweep (the finished rows are on disk) and shuts the pool down. An ignored
    SIGINT is inherited by the processes started meanwhile (a Python process keeps it
    ignored); the handler of this process is back as soon as they are started.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _dask(tasks: list[tuple], client: Any = None, scheduler: str | None = None,
          func: Callable = run_point, **_: Any) -> Iterator[Any]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("the dask backend needs dask.distributed: pip install "
                          "'mmcsim[dask]'") from exc
    own = client is None
    if own:
        client = Client(scheduler) if scheduler else Client(processes=True)
    token = os.urandom(4).hex()
    futures = []
    try:
        client.run(warm_up)
        futures = [client.submit(func, *t, key=f"mmcsim-run-{token}-{i}", pure=False)
                   for i, t in enumerate(tasks)]
        task_of = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        for fut in as_completed(futures):
            try:
                res = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: record, go on
                res = _lost(task_of[fut.key], exc)
            fut.release()
            yield res
    finally:
        for fut in futures:
            if not fut.done():
                fut.cancel()
        if own:
            client.close()


_BACKEND_FUNCS = {"serial": _serial, "joblib": _joblib, "dask": _dask}


# ----------------------------------------------------------------------------- table io
def format_value(v: Any) -> str:
    """Deterministic text of a table cell.

    ``true`` / ``false`` for booleans, an empty cell for NaN and None (the project's CSV
    convention), floats by ``repr``, complex as ``re+imj``, lists as JSON.

    Parameters
    ----------
    v : Any
        The value.

    Returns
    -------
    str
    """
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v + 0.0)
    if isinstance(v, complex):
        return f"{format_value(v.real)}{'+' if v.imag >= 0 else '-'}" \
               f"{format_value(abs(v.imag))}j"
    if isinstance(v, (list, tuple)):
        return json.dumps(list(v))
    if hasattr(v, "item"):  # numpy scalar
        return format_value(v.item())
    return str(v)


def _fsync_append(fh: io.TextIOBase, line: str) -> None:
    fh.write(line)
    fh.flush()
    os.fsync(fh.fileno())


def _csv_line(cells: list[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(cells)
    return buf.getvalue()


def read_table(path: str | Path, strict: bool = False) -> tuple[list[str], list[dict[str, str]]]:
    """Read a sweep table as text cells, dropping a torn last line (interrupted write).

    Parameters
    ----------
    path : str or Path
        ``results.csv``.
    strict : bool
        Refuse a complete line (one that ends with a newline) whose number of cells is not
        the header's, instead of dropping it (a resume drops it and runs the point again).

    Returns
    -------
    header : list of str
    rows : list of dict
        Complete rows only.

    Raises
    ------
    ValueError
        Repeated column names; with ``strict``, a line of the wrong length.
    """
    text = Path(path).read_text(encoding="utf-8")
    if not text:
        return [], []
    complete = text if text.endswith("\n") else text[: text.rfind("\n") + 1]
    rows = list(csv.reader(io.StringIO(complete)))
    if not rows:
        return [], []
    header = rows[0]
    if len(set(header)) != len(header):
        raise ValueError(f"{path}: repeated column names in the header {header[:8]}")
    if strict:
        for n, r in enumerate(rows[1:], start=2):
            if len(r) != len(header):
                raise ValueError(f"{path}: line {n} has {len(r)} cells, the header "
                                 f"{len(header)} (a damaged table: rerun with --resume)")
    out = [dict(zip(header, r, strict=True)) for r in rows[1:] if len(r) == len(header)]
    return header, out


#: Cells of tables written before the ``true`` / ``false`` / empty-NaN convention.
_LEGACY_CELLS = {"True": "true", "False": "false", "nan": ""}
#: Columns that stay text in :func:`load_results` (never parsed as numbers or booleans).
TEXT_COLUMNS = ("run_id", "status", "trip_cause", "outcome", "error")


def normalise_cell(cell: str) -> str:
    """Map a cell of an older table (``True``, ``False``, ``nan``) to the current convention.

    Parameters
    ----------
    cell : str
        A text cell.

    Returns
    -------
    str
    """
    return _LEGACY_CELLS.get(cell, cell)


def _parse_column(s):
    """Typed column from text cells: booleans, numbers (empty = NaN), else the text."""
    import numpy as np
    import pandas as pd

    filled = s[s != ""]
    if filled.empty:
        return s.replace("", np.nan).astype(float)
    vals = set(filled.unique())
    if vals <= {"true", "false", "True", "False"}:
        b = s.map({"true": True, "false": False, "True": True, "False": False})
        return b.astype(bool) if len(filled) == len(s) else b.astype("boolean")
    try:
        return pd.to_numeric(s.replace({"": np.nan, "nan": np.nan}))
    except (ValueError, TypeError):
        return s


#: Columns every sweep table has (``mmcsim.sweep.study.ID_COLUMNS`` and the outcome ones).
REQUIRED_COLUMNS = ("index", "run_id", "outcome", "trip_delay_s", "error")


def _grid_cells(axes: dict, index: int) -> dict[str, str] | None:
    """The axis cells of grid point ``index`` (axis order, first axis slowest), or None."""
    sizes = [len(v) for v in axes.values()]
    if index >= math.prod(sizes):
        return None
    out = {}
    for (key, vals), n in zip(reversed(list(axes.items())), reversed(sizes), strict=True):
        index, k = divmod(index, n)
        out[key] = format_value(vals[k])
    return out


def _check_rows(table: Path, header: list[str], rows: list[dict[str, str]],
                axes: dict) -> None:
    """Every row of a sweep table belongs to the study's grid, once, with readable cells."""
    from mmcsim._text import shown

    seen: set[int] = set()
    text_cols = set(TEXT_COLUMNS) | set(axes)
    for n, r in enumerate(rows, start=2):  # line numbers of the file (the header is line 1)
        where = f"{table}: line {n}"
        if not r["index"].isdigit():
            raise ValueError(f"{where}: index = {shown(r['index'])} is not allowed: the index "
                             "must be a non-negative integer (a damaged table: rerun with "
                             "--resume)")
        i = int(r["index"])
        if i in seen:
            raise ValueError(f"{where}: index {i} appears twice: every grid point has one "
                             "row (a damaged or concatenated table: rerun with --resume)")
        seen.add(i)
        cells = _grid_cells(axes, i)
        if cells is None:
            raise ValueError(f"{where}: index {i} is outside the study's grid of "
                             f"{math.prod(len(v) for v in axes.values())} points (study.json "
                             "belongs to another sweep)")
        empty = [a for a in axes if r[a] == ""]
        if empty:
            raise ValueError(f"{where} (index {i}) has no value for the axis/axes {empty} (a "
                             "damaged table: rerun the sweep with --resume)")
        for a, want in cells.items():
            if normalise_cell(r[a]) != want:
                raise ValueError(f"{where} (index {i}): {a} = {shown(r[a])} is not allowed: "
                                 f"grid point {i} has {a} = {shown(want)} (a damaged table, "
                                 "or study.json of another sweep)")
        if r["outcome"] not in OUTCOMES:
            raise ValueError(f"{where} (index {i}): outcome = {shown(r['outcome'])} is not "
                             f"allowed: must be one of {list(OUTCOMES)}")
        for c in header:
            if c in text_cols:
                continue
            cell = normalise_cell(r[c])
            if c in FLAG_COLUMNS:
                if cell not in ("", "true", "false"):
                    raise ValueError(f"{where} (index {i}): {c} = {shown(r[c])} is not "
                                     "allowed: must be true, false or empty (a damaged "
                                     "table)")
                continue
            if cell == "":
                continue
            try:
                float(cell)
            except ValueError:
                raise ValueError(f"{where} (index {i}): {c} = {shown(r[c])} is not allowed: "
                                 "must be a number or empty (a damaged table)") from None


def check_sweep_folder(out_dir: str | Path) -> tuple[dict, Path]:
    """Check a sweep's output folder before it is read: ``study.json`` and ``results.csv``.

    Parameters
    ----------
    out_dir : str or Path
        The folder.

    Returns
    -------
    (dict, Path)
        The study description and the table's path.

    Raises
    ------
    FileNotFoundError
        Without the folder, ``study.json`` or ``results.csv``.
    NotADirectoryError
        If the folder is a file.
    ValueError
        One line naming the file (and the line of the table) and what is wrong: not JSON, a
        table without its columns; a row whose index is not an integer, lies outside the
        study's grid or appears twice; an axis cell that is empty or not the grid point's
        value; an outcome other than :data:`mmcsim.results.outcomes.OUTCOMES`; a cell that is
        not a number, a boolean or empty where the column holds numbers.
    """
    from mmcsim.io.paths import input_file, input_folder

    out = input_folder(out_dir, "sweep folder")
    sj = out / "study.json"
    if not os.path.lexists(sj):
        raise FileNotFoundError(f"{sj} not found: is {out} the output folder of a sweep?")
    sj = input_file(sj, "study file")
    try:
        info = json.loads(sj.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        why = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)[:120]
        raise ValueError(f"{sj}: not valid JSON: {why}") from None
    if not (isinstance(info, dict) and isinstance(info.get("axes"), dict) and info["axes"]
            and all(isinstance(v, list) and v for v in info["axes"].values())
            and isinstance(info.get("base"), dict)):
        raise ValueError(f"{sj}: not a study description of mmcsim sweep (needs 'axes', each "
                         "a non-empty list of values, and 'base')")
    table = out / TABLE_NAME
    if not os.path.lexists(table):
        raise FileNotFoundError(f"{table} not found: the sweep has not written any run yet")
    table = input_file(table, "sweep table")
    try:
        header, rows = read_table(table, strict=True)
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"{table}: not a sweep table (CSV): {exc}") from None
    need = [c for c in (*REQUIRED_COLUMNS, *info["axes"]) if c not in header]
    if need:
        raise ValueError(f"{table}: not the table of this sweep: it lacks the column(s) {need} "
                         f"(its header is {header[:8]}{'...' if len(header) > 8 else ''})")
    _check_rows(table, header, rows, info["axes"])
    return info, table


def load_results(out_dir: str | Path):
    """Load a sweep table as a :class:`pandas.DataFrame` (typed, sorted by index).

    ``true`` / ``false`` columns become ``bool`` (the nullable ``boolean`` dtype if failed runs
    left cells empty), numeric columns numbers with NaN for empty cells; :data:`TEXT_COLUMNS`
    and any other non-numeric column stay text (empty cells as ``""``). Tables written before
    that convention (``True`` / ``False`` / ``nan``) load the same way.

    Parameters
    ----------
    out_dir : str or Path
        The sweep's output folder (or the path of ``results.csv``).

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    p = Path(out_dir)
    if p.is_dir():
        if (p / "study.json").is_file():
            check_sweep_folder(p)
        p = p / TABLE_NAME
    df = pd.read_csv(p, dtype=str, keep_default_na=False)
    if "index" not in df.columns:
        raise ValueError(f"{p}: not a sweep table: no 'index' column")
    for col in df.columns:
        if col not in TEXT_COLUMNS:
            df[col] = _parse_column(df[col])
    return df.sort_values("index", kind="stable").reset_index(drop=True)


# ----------------------------------------------------------------------------- driver
@dataclass
class SweepResult:
    """Outcome of :func:`run_sweep`.

    Attributes
    ----------
    path : Path
        The table (``<out_dir>/results.csv``).
    n_points, n_run, n_skipped, n_failed : int
        Grid points, runs executed now, runs skipped as already finished (resume), failures
        (``outcome == "error"``) among all rows.
    wall_s : float
        Wall time of this call.
    backend : str
        The backend used.
    """

    path: Path
    n_points: int
    n_run: int
    n_skipped: int
    n_failed: int
    wall_s: float
    backend: str

    def table(self):
        """Load the final table as a :class:`pandas.DataFrame`."""
        return load_results(self.path)


def check_methods(points: list[GridPoint]) -> None:
    """Compile and probe every reference method of a sweep once, before any run.

    A method that does not compile or fails its probe would fail every run of it; this stops
    the sweep before its output folder is made (:func:`mmcsim.sim.check_method`). Points
    whose scenario did not validate are left to their runs (they end as errors).

    Parameters
    ----------
    points : list of GridPoint
        The sweep's points.

    Raises
    ------
    ValueError
        A method that cannot be used, with its name.
    """
    from mmcsim.sim import check_method

    seen = set()
    for p in points:
        if p.scenario is None:
            continue
        spec = p.scenario["control"]["method"]
        if spec not in seen:
            seen.add(spec)
            check_method(spec)


def run_sweep(
    study: Study,
    out_dir: str | Path,
    backend: str = "joblib",
    n_jobs: int | None = None,
    client: Any = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool | None = None,
    on_result: Callable[[dict, int], None] | None = None,
    allow_large: bool = False,
    limits: dict | None = None,
) -> SweepResult:
    """Run every point of a study and stream the results to ``out_dir``.

    Parameters
    ----------
    study : Study
        The sweep.
    out_dir : str or Path
        Output folder: ``results.csv`` (the table), ``timing.csv`` (wall time and worker per
        run), ``study.json``, and ``runs/<run_id>.nc`` if the study saves datasets.
    backend : {"joblib", "serial", "dask"}
        Where runs execute. ``client`` or ``scheduler`` imply ``"dask"``.
    n_jobs : int, optional
        joblib worker processes (default: all cores).
    client : dask.distributed.Client, optional
        An existing Dask client (not closed here).
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); a client is opened and closed here.
    resume : bool
        Keep the rows of an existing table and run only the missing run ids. Without it an
        existing table is an error (nothing is overwritten).
    progress : bool or None
        Show a tqdm bar on stderr (finished/total, failures, ETA). ``None`` (default): only
        when stderr is a terminal (as ``mmcsim run``); ``True`` forces it (e.g. in a notebook),
        ``False`` turns it off.
    on_result : callable, optional
        ``on_result(row, n_done)`` after each row is on disk (a test hook: raising here
        interrupts the sweep exactly as a crash would).
    allow_large : bool
        Lift the resource limits (:mod:`mmcsim.studies.budget`): the number of grid points,
        the memory of the runs that execute at the same time and the time of one run are
        checked before the output folder is created.
    limits : dict, optional
        Overrides of :data:`mmcsim.studies.budget.LIMITS`.

    Returns
    -------
    SweepResult

    Raises
    ------
    ValueError
        An unknown backend, an existing table without ``resume``, a table of another study,
        or a sweep above the resource limits (:class:`mmcsim.studies.budget.BudgetError`).
    """
    t0 = time.perf_counter()
    if client is not None or scheduler is not None:
        backend = "dask"
    if backend not in BACKENDS:
        raise ValueError(f"parameter 'backend' = {shown(backend)} is not allowed: must be one of "
                         f"{list(BACKENDS)}")
    if backend == "joblib" and importlib.util.find_spec("joblib") is None:
        warnings.warn("joblib is not installed (pip install 'mmcsim[sweep]'): running the "
                      "sweep serially", RuntimeWarning, stacklevel=2)
        backend = "serial"
    from mmcsim.studies.budget import check, estimate_sweep

    check(estimate_sweep(study.size), limits, allow_large, "pass --allow-large", False)
    points = study.points()
    from mmcsim._machine import worker_count

    workers = 1 if backend in ("serial", "dask") else worker_count(n_jobs)
    run_est = sweep_run_estimate(points)
    if run_est is not None:
        check(run_est, limits, allow_large, "pass --allow-large")
        check(estimate_sweep(study.size, run_est, workers), limits, allow_large,
              "pass --allow-large", check_time=False)
    check_methods(points)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = out / TABLE_NAME
    timing = out / TIMING_NAME
    header = list(study.columns)
    by_id: dict[str, list[GridPoint]] = {}
    for p in points:
        by_id.setdefault(p.run_id, []).append(p)

    done: dict[int, dict[str, str]] = {}
    if table.exists() and table.stat().st_size > 0:
        if not resume:
            raise ValueError(f"{table} exists: pass resume=True (--resume) to continue that "
                             "sweep, or choose another output folder")
        old_header, rows = read_table(table)
        if old_header != header:
            raise ValueError(f"{table} has columns {old_header}, this study writes {header}: "
                             "the study changed; use another output folder")
        valid = {p.run_id for p in points}
        for r in rows:
            if r["run_id"] in valid:
                r = {k: normalise_cell(v) for k, v in r.items()}
                for p in by_id[r["run_id"]]:
                    done[p.index] = {**r, "index": str(p.index),
                                     **{k: format_value(v) for k, v in p.values.items()}}
        # rewrite cleanly (drops a torn last line and rows of other grids)
        _write_sorted(table, header, done)
    else:
        write_bytes_atomic(table, _csv_line(header).encode())
    write_text_atomic(out / "study.json", json.dumps(study.to_dict(), indent=1, default=str))
    if study.save_netcdf:
        (out / "runs").mkdir(exist_ok=True)

    pending_ids = [rid for rid, ps in by_id.items() if any(p.index not in done for p in ps)]
    tasks = [_task(by_id[rid][0], study) for rid in pending_ids]
    n_skipped = len(points) - sum(len(by_id[r]) for r in pending_ids)

    bar = None
    if progress is None:
        progress = _stderr_is_tty()
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(points), initial=n_skipped, unit="run", desc=study.name,
                   dynamic_ncols=True, file=sys.stderr)
    n_failed = sum(1 for r in done.values() if r.get("outcome") == ERROR)
    n_run = 0
    new_timing = not timing.exists()
    if backend == "dask" and client is not None:
        workers = max(1, sum(client.nthreads().values()))
    batches = [(b,) for b in batch_tasks(tasks, workers)]
    stream = _BACKEND_FUNCS[backend](batches, n_jobs=n_jobs, client=client, scheduler=scheduler,
                                     func=run_points)
    try:
        with table.open("a", newline="") as fh, timing.open("a", newline="") as th:
            if new_timing:
                _fsync_append(th, _csv_line(["run_id", "wall_s", "worker"]))
            for res in (row for rows in stream for row in rows):
                nc = res.pop("netcdf", None)
                if nc is not None:
                    write_bytes_atomic(out / "runs" / f"{res['run_id']}.nc", nc)
                lines = []
                for p in by_id[res["run_id"]]:
                    row = {"index": str(p.index), "run_id": p.run_id,
                           **{k: format_value(v) for k, v in p.values.items()},
                           **{k: format_value(res.get(k)) for k in
                              (*study.metrics, "outcome", "trip_delay_s", "error")}}
                    done[p.index] = row
                    lines.append(_csv_line([row[c] for c in header]))
                _fsync_append(fh, "".join(lines))
                w = res["wall_s"]
                _fsync_append(th, _csv_line([res["run_id"], "" if math.isnan(w) else
                                             f"{w:.4f}", res["worker"]]))
                n_run += 1
                if res["outcome"] == ERROR:
                    n_failed += len(by_id[res["run_id"]])
                if bar is not None:
                    bar.update(len(by_id[res["run_id"]]))
                    bar.set_postfix(failed=n_failed, refresh=False)
                if on_result is not None:
                    on_result(res, n_run)
    finally:
        close = getattr(stream, "close", None)
        if close is not None:
            close()
        if bar is not None:
            bar.close()
    _write_sorted(table, header, done)
    return SweepResult(table, len(points), n_run, n_skipped, n_failed,
                       time.perf_counter() - t0, backend)


def sweep_run_estimate(points: list[GridPoint]) -> Estimate | None:
    """The largest run of a sweep's points (memory and time), or None without a valid point.

    Parameters
    ----------
    points : list of GridPoint
        The resolved points.

    Returns
    -------
    mmcsim.studies.budget.Estimate or None
    """
    from mmcsim.studies.budget import Estimate, estimate_run

    seen = set()
    worst = None
    for p in points:
        if p.scenario is None or p.run_id in seen:
            continue
        seen.add(p.run_id)
        sim, par = p.scenario["sim"], p.scenario["params"]
        key = (sim["t_end"], sim["dt"], sim["rec_dt"], sim["model"], par["N"])
        if key in seen:
            continue
        seen.add(key)
        e = estimate_run(*key, what=f"the largest run of the sweep ({sim['t_end']:g} s "
                                     f"simulated, {sim['model']} model)")
        if worst is None:
            worst = e
        else:
            worst = Estimate(e.what if e.wall_s > worst.wall_s else worst.what,
                             max(e.memory_bytes, worst.memory_bytes),
                             max(e.wall_s, worst.wall_s), max(e.file_bytes, worst.file_bytes),
                             hint=e.hint)
    return worst


def _stderr_is_tty() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stream
        return False


def _write_sorted(table: Path, header: list[str], done: dict[int, dict[str, str]]) -> None:
    lines = [_csv_line(header)]
    lines += [_csv_line([done[i][c] for c in header]) for i in sorted(done)]
    write_bytes_atomic(table, "".join(lines).encode())

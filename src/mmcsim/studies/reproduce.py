"""``mmcsim reproduce``: the paper's whole comparison in one command.

Runs every scenario of :mod:`mmcsim.studies.paper` for Methods 0-5 (the deviation cases for
Methods 4 and 5 only; Method 5 is not the paper's, and its column is no claim) in parallel over
the machine's cores, stores each run as netCDF, and writes into the output folder:

- ``comparison.csv`` / ``comparison.md``: one row per method x scenario with the metrics of
  :mod:`mmcsim.results.metrics` beside the paper's reported outcome and the agreement;
- the paper's figures, named after their LaTeX labels (``fig_energy_ACsing.png`` ...);
- ``report.md``: which claims the simulation confirms, with the figures.

The outcomes come from the simulation alone; the paper's are only read for the comparison.
The command line (``mmcsim reproduce``) lives in :mod:`mmcsim.cli.reproduce`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mmcsim import __version__
from mmcsim.io._atomic import write_text_atomic
from mmcsim.methods import method_key, method_label, method_spec
from mmcsim.results.metrics import METRIC_COLUMNS, run_metrics
from mmcsim.results.outcomes import DRIFTS, SURVIVES, TRIPS
from mmcsim.studies.outcomes import agreement
from mmcsim.studies.paper import TIMINGS, paper_scenario

#: The paper's methods: only these are compared with the paper's outcomes.
PAPER_METHOD_NUMBERS = (0, 1, 2, 3, 4)

if TYPE_CHECKING:  # pragma: no cover
    from mmcsim.studies.scenario import Scenario

#: Scenarios whose runs are recorded finely (waveform and spectrum figures).
FINE = {("internal_C", 4), ("internal_D_dev5", 4), ("internal_D_dev10", 4), ("ac_C", 4)}

TABLE_COLUMNS = (
    "method", "scenario", "model", "timing", *METRIC_COLUMNS, "trip_after_fault_s",
    "p_ac_100Hz_pu", "i_dc_50Hz_pu", "paper_outcome", "paper_note", "sim_outcome",
    "outcome_agrees", "trip_time_agrees", "wall_time_s",
)


def run_matrix(
    scenarios: list[str] | None = None, methods: tuple = (0, 1, 2, 3, 4)
) -> list[tuple[str, int | str]]:
    """The (scenario, method) pairs of the comparison.

    Parameters
    ----------
    scenarios : list of str, optional
        Scenario names (default: every paper scenario but ``rated``).
    methods : tuple of int or str
        Method specs (:mod:`mmcsim.methods`); the deviation cases run Method 4 (the paper's)
        and every method among ``methods`` that is not one of the paper's 0-4 (Method 5, a
        method of your own).

    Returns
    -------
    list of (str, int or str)
    """
    from mmcsim.studies.paper import PAPER_SCENARIOS

    names = scenarios or [s for s in PAPER_SCENARIOS if s != "rated"]
    pairs = []
    for s in names:
        if s.endswith(("dev5", "dev10")):
            ms = (4,) + tuple(m for m in methods if m not in PAPER_METHOD_NUMBERS)
        else:
            ms = tuple(methods)
        pairs.extend((s, m) for m in ms)
    return pairs


def _spectral(ds, t0: float, t1: float) -> tuple[float, float]:
    """100 Hz amplitude of the AC power (pu of S_n) and 50 Hz amplitude of i_dc (pu of I_dc,n)."""
    from mmcsim.results.metrics import harmonic_amplitudes

    w = ds.sel(time=slice(t0, t1))
    if w.time.size < 50:
        return math.nan, math.nan
    dt = float(np.median(np.diff(w.time.values)))
    if dt > 2e-4:
        return math.nan, math.nan
    from mmcsim.results import params_of

    cfg = params_of(ds)
    S_n, U_dc = cfg.S_n, cfg.U_dc
    p = np.sum(w["u_g"].values * w["i_s"].values, axis=1)
    a_p = harmonic_amplitudes(p, dt, cfg.f_n, 3)
    a_i = harmonic_amplitudes(w["i_dc"].values, dt, cfg.f_n, 3)
    return float(a_p[2] / S_n), float(a_i[1] / (S_n / U_dc))


def job_scenario(job: dict) -> Scenario:
    """The scenario of one job of the comparison (its overrides applied).

    Parameters
    ----------
    job : dict
        ``scenario``, ``method``, ``model``, ``timing``, ``rec_dt`` and ``overrides``.

    Returns
    -------
    Scenario
    """
    from mmcsim.studies.scenario import scenario_from_dict

    scn = paper_scenario(job["scenario"], job["method"], job["model"], job["timing"],
                         job["rec_dt"])
    if job.get("overrides"):
        scn = scenario_from_dict(job["overrides"], base=scn)
    return scn


def _run_one(job: dict) -> dict:
    """Worker: run one scenario, save it, return its table row (top level for pickling)."""
    from mmcsim.io.netcdf import save_result
    from mmcsim.io.paths import inside, name_component
    from mmcsim.sim import prefix

    scn = job_scenario(job)
    t0 = time.perf_counter()
    # checked by reproduce() before dispatch, with the caller's limits and allow_large
    ds = scn.run(allow_large=True, prefix=prefix.PROCESS).to_xarray()
    wall = time.perf_counter() - t0
    m = run_metrics(ds)
    ts, tc = scn.fault.t_start, scn.fault.t_clear
    p100, i50 = _spectral(ds, tc - 0.5, tc)
    row = {"method": job["method"], "scenario": job["scenario"], "model": job["model"],
           "timing": job["timing"], **m,
           "trip_after_fault_s": m["trip_time_s"] - ts if m["tripped"] else math.nan,
           "p_ac_100Hz_pu": p100, "i_dc_50Hz_pu": i50, "wall_time_s": wall,
           **agreement(m, job["scenario"], job["method"], ts)}
    path = inside(job["run_dir"], name_component(f"{job['scenario']}_{method_label(job['method'])}")
                  + ".nc")
    save_result(ds, path, compress=False)
    row["file"] = str(path)
    return row


def _warm_up(model: str) -> None:
    # compile (or load from the disk cache) the engine of the runs' arm model once per worker
    from mmcsim.studies.paper import paper_scenario as ps

    s = ps("rated", 4, model)
    s.with_(sim={"t_end": 0.002}).run()


def reproduce(
    out: str | Path,
    model: str = "submodule",
    timing: str = "short",
    scenarios: list[str] | None = None,
    methods: tuple = (0, 1, 2, 3, 4, 5),
    jobs: int | None = None,
    progress: bool = True,
    figures: bool = True,
    overrides: dict | None = None,
    allow_large: bool = False,
    limits: dict | None = None,
) -> list[dict]:
    """Run the comparison and write the table, figures and report into ``out``.

    Parameters
    ----------
    out : path
        Output folder (created).
    model : {"submodule", "averaged"}
        Arm model.
    timing : {"short", "paper"}
        Fault timing (:data:`mmcsim.studies.paper.TIMINGS`).
    scenarios : list of str, optional
        Subset of scenarios (default: all but ``rated``).
    methods : tuple of int or str
        Methods to run: the paper's 0-4, and Method 5 or any other method (an import path,
        :mod:`mmcsim.methods`) as an extra column, not a paper claim: the paper reports
        nothing for it, so it does not enter the agreement count.
    jobs : int, optional
        Worker processes (default: the machine's cores).
    progress : bool
        Show a progress bar.
    figures : bool
        Draw the figures and the report.
    overrides : dict, optional
        Section overrides applied to every scenario (``{"control": {"I_sum_max": 0.5}}``).
    allow_large : bool
        Lift the resource limits (:mod:`mmcsim.studies.budget`).
    limits : dict, optional
        Overrides of :data:`mmcsim.studies.budget.LIMITS`.

    Returns
    -------
    list of dict
        The table rows.

    Raises
    ------
    ValueError
        Before any run and before the output folder is created: an invalid override for
        any of the scenarios, or runs above the resource limits
        (:class:`mmcsim.studies.budget.BudgetError`).
    """
    from tqdm import tqdm

    from mmcsim.sim import check_method
    from mmcsim.studies.budget import Estimate, check, estimate_scenario

    out = Path(out)
    methods = tuple(method_spec(m) for m in methods)
    for m in methods:  # compiled and probed here, before any run
        check_method(m)
    pairs = run_matrix(scenarios, methods)
    run_dir = out / "runs"
    base_dt = 1e-3
    job_list = [{"scenario": s, "method": m, "model": model, "timing": timing,
                 "rec_dt": 1e-4 if (s, m) in FINE else base_dt, "run_dir": str(run_dir),
                 "overrides": overrides or {}}
                for s, m in pairs]
    from mmcsim._machine import worker_count

    jobs = worker_count(jobs)
    # every scenario is built (validated) and estimated before anything is written
    from mmcsim.studies.scenario import check_operating_point

    ests = []
    for j in job_list:
        try:
            scn = job_scenario(j)
            check_operating_point(scn)
            ests.append(estimate_scenario(scn))
        except ValueError as exc:
            raise ValueError(f"--set for {j['scenario']} (Method {j['method']}): {exc}") \
                from None
    n_par = min(jobs, len(ests)) or 1
    mem = sorted((e.memory_bytes for e in ests), reverse=True)[:n_par]
    check(Estimate(f"the comparison ({len(ests)} runs on {n_par} workers)",
                   memory_bytes=sum(mem), file_bytes=max((e.file_bytes for e in ests),
                                                         default=0.0),
                   wall_s=sum(e.wall_s for e in ests) / n_par,
                   hint="choose fewer --scenarios or --methods, or smaller overrides"),
          limits, allow_large, "pass --allow-large")
    run_dir.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    bar = tqdm(total=len(job_list), desc="reproduce", unit="run",
               disable=not progress or not sys.stderr.isatty())
    if jobs == 1:
        for j in job_list:
            rows.append(_run_one(j))
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=jobs, initializer=_warm_up,
                                 initargs=(model,)) as ex:
            futs = [ex.submit(_run_one, j) for j in job_list]
            for f in as_completed(futs):
                rows.append(f.result())
                bar.set_postfix_str(f"{rows[-1]['scenario']} "
                                    f"{method_label(rows[-1]['method'])}")
                bar.update()
    bar.close()
    order = {p: i for i, p in enumerate(pairs)}
    rows.sort(key=lambda r: order[(r["scenario"], r["method"])])
    write_table(rows, out)
    if figures:
        from mmcsim.studies.figures import draw_all

        figs = draw_all(rows, out, timing)
        write_report(rows, out, figs, model, timing, overrides)
    return rows


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def write_table(rows: list[dict], out: Path) -> None:
    """Write ``comparison.csv`` and ``comparison.md`` atomically.

    Parameters
    ----------
    rows : list of dict
        The table rows.
    out : Path
        The output folder.
    """
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(TABLE_COLUMNS)
    for r in rows:
        w.writerow([_fmt(r.get(c)) for c in TABLE_COLUMNS])
    write_text_atomic(out / "comparison.csv", buf.getvalue(), newline="")
    cols = ("scenario", "method", "sim_outcome", "paper_outcome", "outcome_agrees",
            "trip_after_fault_s", "trip_cause", "peak_E_ul_rel", "peak_E_ab_rel",
            "peak_E_ac_rel", "drift_at_clear_rel", "U0_saturated_s", "recovery_time_s",
            "v_sm_max_pu", "v_sm_min_pu")
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |")
    write_text_atomic(out / "comparison.md", "\n".join(lines) + "\n")


def write_report(rows: list[dict], out: Path, figs: dict, model: str, timing: str,
                 overrides: dict | None = None) -> None:
    """Write ``report.md``: agreement per claim, the table, the figures.

    Parameters
    ----------
    rows : list of dict
        The table rows.
    out : Path
        The output folder.
    figs : dict
        Figure label -> path.
    model, timing : str
        What was run.
    overrides : dict, optional
        The overrides applied to every scenario.
    """
    n = sum(r["outcome_agrees"] is not None for r in rows)
    agree = sum(bool(r["outcome_agrees"]) for r in rows)
    ts, tc, te = TIMINGS[timing]
    lines = [
        "# Report of mmcsim reproduce",
        "",
        f"mmcsim {__version__}; model `{model}`; fault at {ts} s, cleared at {tc} s, run to "
        f"{te} s. Outcome categories: {TRIPS} / {DRIFTS} (sustained vertical energy drift at "
        f"clearance) / {SURVIVES}. The explanations of the disagreements are in "
        "`docs/reproduction.md`.",
        "",
        f"Overrides applied to every scenario: `{json.dumps(overrides or {})}`.",
        "",
        f"**Outcome agreement with the paper: {agree} of {n} cells.**",
        "",
        "## Outcomes (simulated / paper)",
        "",
    ]
    scen = []
    for r in rows:
        if r["scenario"] not in scen:
            scen.append(r["scenario"])
    meths = sorted({r["method"] for r in rows}, key=method_key)
    head = "| scenario | " + " | ".join(
        (f"M{m}" if str(m).isdigit() else f"`{m}`")
        + ("" if m in PAPER_METHOD_NUMBERS else " (not a paper claim)") for m in meths) + " |"
    lines += [head, "|---|" + "---|" * len(meths)]
    cell = {(r["scenario"], r["method"]): r for r in rows}
    for s in scen:
        cs = []
        for m in meths:
            r = cell.get((s, m))
            if r is None:
                cs.append("")
                continue
            mark = {True: "✓", False: "✗", None: ""}[r["outcome_agrees"]]
            extra = ""
            if r["sim_outcome"] == TRIPS:
                extra = f" ({r['trip_after_fault_s']:.3f} s)"
            cs.append(f"{r['sim_outcome']}{extra} / {r['paper_outcome'] or '-'} {mark}")
        lines.append(f"| {s} | " + " | ".join(cs) + " |")
    lines += ["", "## Figures", ""]
    for label, path in figs.items():
        lines += [f"### {label}", "", f"![{label}]({Path(path).name})", ""]
    lines += ["## Full table", "", (out / "comparison.md").read_text()]
    write_text_atomic(out / "report.md", "\n".join(lines))

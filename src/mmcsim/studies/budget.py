"""Resource estimates and the one resource check, made before anything is allocated.

Every command estimates what it is about to do and compares the estimate with
:data:`LIMITS` *before* it allocates, simulates or writes:

- a run (:func:`estimate_run`, :func:`estimate_scenario`): the record array the engine
  allocates is ``n_records x n_columns x 8`` bytes (``n_records = t_end / rec_dt + 1``,
  ``n_columns`` the plant and controller signals, about 125); building the dataset, the
  metrics and the summary figure add about as much again, hence the peak
  :data:`PEAK_FACTOR` x the record array, plus the per-submodule state (``6 N`` voltages,
  capacitances and sorting indices, with their copies). The result file is at most the
  dataset's size (it is compressed). The wall time is the simulated time divided by the
  model's real-time factor in :data:`COST` (measured in ``docs/benchmarks.md``), scaled with
  the plant step and, for the per-submodule model, with N;
- an export (:func:`estimate_export`): samples x channels, the file size per format and the
  time to format the values;
- a sweep (:func:`estimate_sweep`): the number of grid points, computed from the axis lengths
  before any point is built, and one run's estimate per worker.

:func:`check` refuses an estimate above a limit with :class:`BudgetError` (a ``ValueError``:
exit code 2 on the command line), giving the estimate, the limit and how to lift it:
``--allow-large`` on the command line, ``[output] allow_large = true`` in a scenario file,
``allow_large=True`` (or a ``limits`` mapping) in Python. Large exports are streamed, so
their memory stays small whatever the size; only their file size and time are limited.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from mmcsim.io.budget import (
    _GB,
    EXPORT_S_PER_VALUE,
    LIMITS,
    BudgetError,
    Estimate,
    check,
    estimate_export,
    export_samples,
)
from mmcsim.sim.signals import RECORD_ROW

if TYPE_CHECKING:  # pragma: no cover
    from mmcsim.studies.scenario import Scenario

#: Measured cost of the engine (``docs/benchmarks.md``, the newest section: the reference
#: machine, closed loop, 7 s at the paper's ratings): real-time factor (simulated seconds per
#: wall second) at the reference plant step :data:`REFERENCE` ``dt`` and, for the
#: per-submodule model, at ``N = REFERENCE["N"]`` (averaged 67.3x, per submodule 26.2x);
#: ``n_share`` is the part of a step's cost that grows linearly with N (a line through the
#: measured 0.458, 0.497, 0.582, 0.772, 1.327 us per step at N = 50, 100, 200, 433, 1000:
#: 0.40 us + 0.92 ns x N, so half of the 0.80 us at N = 433). Update this one table when the
#: engine gets faster.
COST = {
    "averaged": {"realtime": 67.0, "n_share": 0.0},
    "submodule": {"realtime": 26.0, "n_share": 0.5},
}
#: Plant step and submodule count at which :data:`COST` was measured.
REFERENCE = {"dt": 20e-6, "N": 433}
#: First run in a fresh environment: numba compiles the engine once (then cached), s.
COMPILE_S = 20.0
#: Writing the result file (zlib level 4): seconds per GB of dataset.
WRITE_S_PER_GB = 20.0
#: Peak memory of a run in units of its record array (record array, dataset, figure).
PEAK_FACTOR = 2.5
#: Bytes of per-submodule state per submodule and arm (voltage, capacitance and sorting
#: index, each with a working copy, and the drawn tolerances).
SUBMODULE_STATE_BYTES = 64
def n_columns() -> int:
    """Columns of the engine's record array (:data:`mmcsim.sim.signals.RECORD_ROW`)."""
    return RECORD_ROW.size


def run_seconds(t_end: float, dt: float, model: str, N: int) -> float:
    """Estimated wall time of the engine loop for one run, s (:data:`COST`).

    Parameters
    ----------
    t_end : float
        Simulated time, s.
    dt : float
        Plant step, s.
    model : {"averaged", "submodule"}
        Arm model.
    N : int
        Submodules per arm.

    Returns
    -------
    float
    """
    c = COST.get(model, COST["submodule"])
    scale = (REFERENCE["dt"] / dt) * (1.0 + c["n_share"] * (N / REFERENCE["N"] - 1.0))
    return t_end / c["realtime"] * max(scale, 0.0)


def estimate_run(t_end: float, dt: float, rec_dt: float, model: str, N: int,
                 what: str = "the run") -> Estimate:
    """Estimate memory, result-file size and wall time of one run.

    Parameters
    ----------
    t_end, dt, rec_dt : float
        Simulated time, plant step and recording interval, s.
    model : {"averaged", "submodule"}
        Arm model.
    N : int
        Submodules per arm.
    what : str
        Name for the messages.

    Returns
    -------
    Estimate
    """
    rec_every = max(1, round(rec_dt / dt))
    n_steps = round(t_end / dt)
    n_rec = n_steps // rec_every + 1
    rec_bytes = float(n_rec) * n_columns() * 8.0
    state = 6.0 * N * SUBMODULE_STATE_BYTES if model == "submodule" else 0.0
    data_bytes = rec_bytes * 1.1  # the dataset adds the derived energies and v_mean
    wall = run_seconds(t_end, dt, model, N) + data_bytes / _GB * WRITE_S_PER_GB
    return Estimate(what, memory_bytes=PEAK_FACTOR * rec_bytes + state, wall_s=wall,
                    file_bytes=data_bytes,
                    hint="shorten sim.t_end, raise sim.rec_dt" + (
                        " or lower params.N" if model == "submodule" else ""))


def estimate_scenario(sc: Scenario) -> Estimate:
    """:func:`estimate_run` of a :class:`~mmcsim.studies.scenario.Scenario`.

    Parameters
    ----------
    sc : Scenario
        The scenario.

    Returns
    -------
    Estimate
    """
    s = sc.sim
    return estimate_run(s.t_end, s.dt, s.rec_dt, s.model, sc.params.N,
                        what=f"the run {sc.name!r} ({s.t_end:g} s simulated, {s.model} model)")


def estimate_sweep(n_points: int, run: Estimate | None = None, n_jobs: int = 1) -> Estimate:
    """Estimate a sweep: its points, one run per worker in memory, the total time.

    Parameters
    ----------
    n_points : int
        Grid points.
    run : Estimate, optional
        One run (e.g. of the base scenario).
    n_jobs : int
        Workers running at the same time.

    Returns
    -------
    Estimate
        ``wall_s`` is the whole sweep's (information only: :func:`check` limits the time of
        one run, ``run``, not of a resumable sweep).
    """
    jobs = max(1, int(n_jobs))
    mem = run.memory_bytes * jobs if run is not None else 0.0
    wall = run.wall_s * n_points / jobs if run is not None else 0.0
    return Estimate(f"the sweep ({n_points:,} points)", memory_bytes=mem, wall_s=wall,
                    points=int(n_points), hint="sweep fewer axis values")


__all__ = ["COST", "EXPORT_S_PER_VALUE", "LIMITS", "BudgetError", "Estimate", "check",
           "check_scenario", "estimate_export", "estimate_run", "estimate_scenario",
           "estimate_sweep", "export_samples", "n_columns", "run_seconds"]


def check_scenario(sc: Scenario, allow_large: bool = False,
                   limits: Mapping[str, float] | None = None,
                   lift: str = "pass allow_large=True") -> Estimate:
    """Estimate one run of a scenario and :func:`check` it (for ``Scenario.run`` and the CLI).

    Parameters
    ----------
    sc : Scenario
        The scenario.
    allow_large : bool
        Skip the check (the estimate is still returned).
    limits : mapping, optional
        Overrides of :data:`LIMITS`.
    lift : str
        How the caller's user lifts the limits (``"pass --allow-large"`` on the command line).

    Returns
    -------
    Estimate

    Raises
    ------
    BudgetError
        If the run exceeds a limit.
    """
    est = estimate_scenario(sc)
    check(est, limits, allow_large, lift)
    return est

"""Python front end of the compiled engine: configuration, initial state, raw output.

The engine runs the plant at a fixed step ``dt`` (20 us default) and calls a discrete-time
controller every ``T_s`` (100 us default) with zero-order hold of its outputs and an optional
one-sample computation delay. Plant, modulator and controller run in one numba-compiled loop
(:func:`mmcsim.sim.kernel.run_loop`); Python only prepares the records and wraps the output.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from mmcsim import __version__
from mmcsim._text import require
from mmcsim.control.interface import Controller
from mmcsim.control.signals import TRIP_CAUSES
from mmcsim.io.budget import Estimate, check
from mmcsim.methods.compiled import describe_record, method_at, nonfinite_outputs
from mmcsim.plant.arms import MODELS
from mmcsim.plant.model import Plant, build_plant, is_submodule, submodule_recording
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.plant.steady import steady_state
from mmcsim.records import set_fields
from mmcsim.sim.kernel import (
    BOUND_VIOLATED,
    LOOP_CONFIG,
    LOOP_STATE,
    METHOD_FAILED,
    STATUS,
    TRIPPED,
    run_loop,
)
from mmcsim.sim.prefix import Snapshot
from mmcsim.sim.signals import RECORD_ROW

#: Most plant steps of any interval of a run (``t_end``, ``T_s``, ``rec_dt``, the balancing
#: period, each divided by ``dt``): the engine's time ``n * dt`` is exact in a float below
#: 2**53 steps. (The resource limits, :mod:`mmcsim.studies.budget`, refuse far shorter runs
#: unless lifted.)
MAX_STEPS = 2**53


@dataclass(frozen=True)
class SimConfig:
    """Engine settings.

    Parameters
    ----------
    model : {"averaged", "submodule"}
        Arm model: one equivalent capacitor per arm, or N submodules with nearest level
        control and sorting.
    dt : float
        Plant step in s.
    T_s : float
        Controller sampling period in s (an integer multiple of ``dt``).
    t_end : float
        Simulated duration in s.
    rec_dt : float
        Recording interval in s (an integer multiple of ``dt``).
    delay_samples : {0, 1}
        Computation delay of the controller in samples.
    balancing_period : float or None
        Period of the capacitor-voltage sorting (multiple of ``dt``); None = ``T_s``.
    sorting : bool
        Capacitor voltage balancing by sorting on/off (per-submodule model).
    i_abort : float or None
        Arm current magnitude (A) beyond which the run stops as a numerical/physical bound
        violation (default 20 pu peak). This is a solver guard, not the protection.
    v_abort_factor : float
        Capacitor-sum voltage beyond ``v_abort_factor * U_dc`` stops the run.
    """

    model: str = "averaged"
    dt: float = 20e-6
    T_s: float = 100e-6
    t_end: float = 0.2
    rec_dt: float = 100e-6
    delay_samples: int = 1
    balancing_period: float | None = None
    sorting: bool = True
    i_abort: float | None = None
    v_abort_factor: float = 3.0

    def __post_init__(self) -> None:
        require(self.model in MODELS, "model", self.model, f"one of {MODELS}")
        for name in ("dt", "T_s", "t_end", "rec_dt"):
            v = getattr(self, name)
            require(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, name, v,
                   "a finite number > 0 (s)")
        require(self.dt <= 200e-6, "dt", self.dt, "<= 200e-6 s")
        for name in ("T_s", "t_end", "rec_dt", "balancing_period"):
            v = getattr(self, name)
            if v is None:
                continue
            require(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                   and v > 0, name, v, "a finite number > 0 (s)")
            require(v / self.dt <= MAX_STEPS, name, v,
                   f"at most {MAX_STEPS:.3g} steps of dt = {self.dt} s (the engine's time "
                   "n * dt stays exact below 2**53 steps)")
        for name in ("T_s", "rec_dt"):
            r = getattr(self, name) / self.dt
            require(abs(r - round(r)) < 1e-6 and round(r) >= 1, name, getattr(self, name),
                   f"an integer multiple of dt = {self.dt}")
        if self.balancing_period is not None:
            r = self.balancing_period / self.dt
            require(abs(r - round(r)) < 1e-6 and round(r) >= 1, "balancing_period",
                   self.balancing_period, f"None or an integer multiple of dt = {self.dt}")
        require(self.delay_samples in (0, 1), "delay_samples", self.delay_samples, "0 or 1")
        require(self.v_abort_factor > 1.0, "v_abort_factor", self.v_abort_factor, "> 1")
        if self.i_abort is not None:
            v = self.i_abort
            require(isinstance(v, (int, float)) and not isinstance(v, bool)
                    and math.isfinite(v) and v > 0, "i_abort", v, "None or a finite number "
                    "> 0 (A)")


@dataclass
class RunOutput:
    """Raw output of one engine run (before conversion to a result dataset).

    Attributes
    ----------
    rec : ndarray
        Record array of dtype :data:`mmcsim.sim.signals.RECORD_ROW`, the rows written.
    has_controller_signals : bool
        False for the open-loop reference generator (``rec["ctrl"]`` then holds zeros).
    status : int
        Engine status code (:data:`mmcsim.sim.kernel.STATUS`).
    status_text : str
        Its text.
    stop_time : float
        Time at which the run ended, s.
    trip_cause : str
        The protection's trip cause ("" unless tripped).
    last_state : ndarray, shape (13,)
        ``[t, i_arm (6), v_sum (6)]`` at the stop.
    wall_time : float
        Wall-clock duration of the compiled loop, s.
    attrs : dict
        Provenance: version, parameters, engine configuration, extremes.
    submodules : ndarray or None
        The per-submodule recording, shape (rows, 6, N), records of
        :data:`mmcsim.plant.signals.SUBMODULE_SIGNALS` at the rows of ``rec``; None unless
        the run asked for it (``record_submodules``).
    """

    rec: np.ndarray
    has_controller_signals: bool
    status: int
    status_text: str
    stop_time: float
    trip_cause: str
    last_state: np.ndarray
    wall_time: float
    attrs: dict = field(default_factory=dict)
    submodules: np.ndarray | None = None


class SimulationError(RuntimeError):
    """A numerical blow-up or a state outside physical bounds stopped the run."""


class MethodFailure(SimulationError):
    """The reference method returned a non-finite output during the run."""


def run_engine(
    params: MMCParams,
    cfg: SimConfig,
    grid_schedule: np.ndarray,
    ctrl: Controller,
    op: OperatingPoint | None = None,
    plant: Plant | None = None,
    attrs: dict | None = None,
    raise_on_bound: bool = True,
    progress=None,
    record_submodules: bool = False,
    state: tuple | None = None,
) -> RunOutput:
    """Run the compiled loop.

    Parameters
    ----------
    params : MMCParams
        Plant parameters.
    cfg : SimConfig
        Engine settings.
    grid_schedule : ndarray, shape (n, 7)
        Piecewise-constant grid sequence phasors (see :mod:`mmcsim.faults`).
    ctrl : Controller
        The controller (:func:`mmcsim.control.interface.paper_controller` or
        :func:`~mmcsim.control.interface.openloop_controller`); its state is advanced.
    op : OperatingPoint, optional
        Operating point for the steady-state start (default: the paper's rated point).
    plant : Plant, optional
        Plant to start from (:func:`mmcsim.plant.model.build_plant`); default the steady state
        of ``op``. It is advanced in place.
    attrs : dict, optional
        Extra attributes stored with the result.
    raise_on_bound : bool
        Raise :class:`SimulationError` when the state leaves its bounds.
    progress : callable, optional
        ``progress(t_done, t_end)`` is called after each of about 50 chunks of the run.
    record_submodules : bool
        Also record every submodule's insertion and capacitor voltage at every recorded row
        (per-submodule model only; 16 bytes per submodule and row, refused above the memory
        limit of :data:`mmcsim.io.budget.LIMITS` before the run).
    state : (ndarray, ndarray), optional
        Loop state and record array to continue from, with ``plant`` and ``ctrl`` at the same
        step (a copy of a :class:`mmcsim.sim.prefix.Snapshot`; not with ``record_submodules``);
        default: step 0.

    Returns
    -------
    RunOutput
    """
    op = op or OperatingPoint()
    if plant is None:
        plant = build_plant(params, cfg.model, cfg.sorting, ss=steady_state(params, op))
    lc, ls, rec = loop_records(params, cfg)
    if state is not None:
        require(not record_submodules, "record_submodules", record_submodules,
                "False when a run continues from a snapshot")
        ls, rec = state
    if record_submodules:
        require(is_submodule(plant), "record_submodules", record_submodules,
               "False for the arm-averaged model (it has no submodules)")
        n_sub = rec.shape[0] * 6 * params.N
        check(Estimate("the per-submodule recording", memory_bytes=16.0 * n_sub,
                       hint="raise sim.rec_dt, shorten sim.t_end or lower params.N"),
              lift="call it with a smaller run")
        plant = plant._replace(sub=submodule_recording(rec.shape[0], params.N))
    n_steps = int(lc[0]["n_steps"])
    ctrl_every = int(lc[0]["ctrl_every"])
    sched = np.ascontiguousarray(grid_schedule, dtype=np.float64)
    t0 = time.perf_counter()
    # chunks of whole controller periods, so that the ZOH state carries over exactly
    chunk = n_steps if progress is None else max(ctrl_every, (n_steps // 50) // ctrl_every
                                                    * ctrl_every)
    lsr = ls[0]
    while True:
        stop = min(n_steps, int(lsr["step"]) + chunk)
        run_loop(lc[0], plant, ctrl, sched, rec, lsr, stop)
        if progress is not None:
            progress(int(lsr["step"]) * cfg.dt, cfg.t_end)
        if int(lsr["code"]) != 0 or int(lsr["step"]) >= n_steps:
            break
    wall = time.perf_counter() - t0
    return run_output(params, cfg, op, plant, ctrl, lsr, rec, wall, attrs, raise_on_bound,
                      record_submodules)


def run_output(params: MMCParams, cfg: SimConfig, op: OperatingPoint, plant: Plant,
               ctrl: Controller, lsr: np.void, rec: np.ndarray, wall: float,
               attrs: dict | None, raise_on_bound: bool,
               record_submodules: bool = False) -> RunOutput:
    """The :class:`RunOutput` of a run whose loop has ended.

    Used by :func:`run_engine` and :func:`mmcsim.sim.batch.run_batch`.

    Parameters
    ----------
    params, cfg, op, plant, ctrl
        As for :func:`run_engine`, after the loop.
    lsr : numpy.void
        The run's :data:`~mmcsim.sim.kernel.LOOP_STATE` record.
    rec : ndarray
        Its record array.
    wall : float
        Wall time of its loop in s.
    attrs : dict or None
        Extra attributes.
    raise_on_bound, record_submodules : bool
        As for :func:`run_engine`.

    Returns
    -------
    RunOutput

    Raises
    ------
    SimulationError
        The state left its bounds and ``raise_on_bound`` is set.
    MethodFailure
        The reference method returned a non-finite output.
    """
    code = int(lsr["code"])
    pst = plant.st[0]
    last = np.concatenate(([float(lsr["t_stop"])], pst["i_arm"], pst["v_sum"]))
    cause = int(lsr["cause"])
    out = RunOutput(
        rec=rec[: int(lsr["ir"])],
        has_controller_signals=ctrl.kind != 0,
        status=code,
        status_text=STATUS.get(code, "unknown"),
        stop_time=float(lsr["t_stop"]),
        trip_cause=TRIP_CAUSES.get(cause, f"code {cause}") if code == TRIPPED else "",
        last_state=last,
        wall_time=wall,
        attrs={
            "mmcsim_version": __version__,
            "params": params.to_dict(),
            "sim_config": asdict(cfg),
            "extremes": {"v_sm_max_V": float(lsr["v_sm_max"]),
                         "v_sm_min_V": float(lsr["v_sm_min"]),
                         "i_arm_max_A": float(lsr["i_arm_max"])},
            "operating_point": {"P": op.P, "Q": op.Q, "U_g": [complex(op.U_g).real,
                                                              complex(op.U_g).imag]},
            **(attrs or {}),
        },
        submodules=plant.sub[: int(lsr["ir"])] if record_submodules else None,
    )
    if code == BOUND_VIOLATED:
        msg = (f"run stopped at t = {last[0]:.6f} s: state outside numerical/physical bounds; "
               f"arm currents [A] = {np.array2string(last[1:7], precision=1)}, "
               f"capacitor sums [V] = {np.array2string(last[7:13], precision=0)}")
        out.attrs["bound_violation"] = msg
        if raise_on_bound:
            raise SimulationError(msg)
    if code == METHOD_FAILED:
        m = method_at(ctrl.method)
        name = m.name if m is not None else "?"
        bad = nonfinite_outputs(ctrl.m_out[0], m.sets if m is not None else ())
        raise MethodFailure(
            f"reference method {name!r} returned a non-finite {', '.join(bad) or 'output'} "
            f"at t = {last[0]:.6f} s; its inputs: {describe_record(ctrl.m_in[0], 40)}")
    return out


def run_prefix(params: MMCParams, cfg: SimConfig, grid_schedule: np.ndarray, ctrl: Controller,
               plant: Plant, stop: int) -> Snapshot | None:
    """Run steps 0 to ``stop - 1`` of a run and return its state there.

    Parameters
    ----------
    params, cfg, grid_schedule, ctrl, plant
        As for :func:`run_engine` (``plant`` and ``ctrl`` are advanced in place and belong to
        the snapshot).
    stop : int
        Step at which the prefix ends (a multiple of the steps per controller period).

    Returns
    -------
    Snapshot or None
        None if the run stopped before ``stop`` (trip, bound, method failure): its own run
        from step 0 reports that.
    """
    lc, ls, rec = loop_records(params, cfg)
    sched = np.ascontiguousarray(grid_schedule, dtype=np.float64)
    run_loop(lc[0], plant, ctrl, sched, rec, ls[0], min(stop, int(lc[0]["n_steps"])))
    if int(ls[0]["code"]) != 0 or int(ls[0]["step"]) != stop:
        return None
    return Snapshot(plant, ctrl, ls, rec)


def loop_records(params: MMCParams, cfg: SimConfig) -> tuple:
    """The loop's configuration, its initial loop state and the empty record array of a run.

    Parameters
    ----------
    params : MMCParams
        Plant parameters.
    cfg : SimConfig
        Engine settings.

    Returns
    -------
    lc : ndarray
        One-element :data:`~mmcsim.sim.kernel.LOOP_CONFIG` record.
    ls : ndarray
        One-element :data:`~mmcsim.sim.kernel.LOOP_STATE` record (step 0).
    rec : ndarray
        Record array of dtype :data:`~mmcsim.sim.signals.RECORD_ROW`, one row per ``rec_dt``
        from t = 0 and one for the stop.
    """
    n_steps = int(round(cfg.t_end / cfg.dt))
    ctrl_every = int(round(cfg.T_s / cfg.dt))
    rec_every = int(round(cfg.rec_dt / cfg.dt))
    n_rec = n_steps // rec_every + 2  # every rec_dt from t = 0, and the stop
    rec = np.zeros(n_rec, dtype=RECORD_ROW.dtype)
    lc = LOOP_CONFIG.zeros()
    set_fields(lc, n_steps=n_steps, dt=cfg.dt, t0=0.0, ctrl_every=ctrl_every,
               bal_every=int(round((cfg.balancing_period or cfg.T_s) / cfg.dt)),
               rec_every=rec_every, delay=cfg.delay_samples, omega=params.omega,
               i_abort=cfg.i_abort if cfg.i_abort is not None
               else 20.0 * math.sqrt(2.0) * params.I_base,
               v_abort=cfg.v_abort_factor * params.U_dc)
    ls = LOOP_STATE.zeros()
    # extremes at the controller rate, independent of the recording rate
    set_fields(ls, v_sm_max=-np.inf, v_sm_min=np.inf, i_arm_max=0.0,
               v_max_hold=np.full(6, -np.inf), v_min_hold=np.full(6, np.inf))
    return lc, ls, rec



"""Python front end of the compiled engine: configuration, initial state, results.

The engine runs the plant at a fixed step ``dt`` (20 us default) and calls a discrete-time
controller every ``T_s`` (100 us default) with zero-order hold of its outputs and an optional
one-sample computation delay. Plant, modulator and controller run in one numba-compiled loop
(:func:`mmcsim.sim.kernel.run_loop`); Python only prepares arrays and wraps the results.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from mmcsim import __version__
from mmcsim.plant.circuit import network_inverse
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.plant.steady import SteadyState, steady_state
from mmcsim.sim.layout import N_REC_PLANT, STATUS, TRIP_CAUSES

MODELS = ("averaged", "submodule")


def _check(cond: bool, name: str, value, allowed: str) -> None:
    if not cond:
        raise ValueError(f"parameter {name!r} = {value!r} is not allowed: must be {allowed}")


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
        _check(self.model in MODELS, "model", self.model, f"one of {MODELS}")
        for name in ("dt", "T_s", "t_end", "rec_dt"):
            v = getattr(self, name)
            _check(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, name, v,
                   "a finite number > 0 (s)")
        _check(self.dt <= 200e-6, "dt", self.dt, "<= 200e-6 s")
        for name in ("T_s", "rec_dt"):
            r = getattr(self, name) / self.dt
            _check(abs(r - round(r)) < 1e-6 and round(r) >= 1, name, getattr(self, name),
                   f"an integer multiple of dt = {self.dt}")
        if self.balancing_period is not None:
            r = self.balancing_period / self.dt
            _check(abs(r - round(r)) < 1e-6 and round(r) >= 1, "balancing_period",
                   self.balancing_period, f"None or an integer multiple of dt = {self.dt}")
        _check(self.delay_samples in (0, 1), "delay_samples", self.delay_samples, "0 or 1")
        _check(self.v_abort_factor > 1.0, "v_abort_factor", self.v_abort_factor, "> 1")


@dataclass
class RunOutput:
    """Raw output of one engine run (before conversion to xarray)."""

    rec: np.ndarray
    rec_names: list[str]
    status: int
    status_text: str
    stop_time: float
    trip_cause: str
    last_state: np.ndarray
    wall_time: float
    attrs: dict = field(default_factory=dict)


class SimulationError(RuntimeError):
    """A numerical blow-up or a state outside physical bounds stopped the run."""


def initial_plant_state(params: MMCParams, ss: SteadyState, model: str):
    """Arm currents, capacitor sums and per-submodule voltages/capacitances at t = 0."""
    i6 = ss.i_arm0.copy()
    vsum6 = ss.vsum0.copy()
    if model == "submodule":
        Csm = params.submodule_capacitances()
        # equal share of the arm energy: v_i = vsum/N (exact for equal C)
        vsm = np.repeat((vsum6 / params.N)[:, None], params.N, axis=1).copy()
        vsum6 = vsm.sum(axis=1)
    else:
        Csm = np.full((6, 1), params.C_SM)
        vsm = np.zeros((6, 1))
    order = np.tile(np.arange(vsm.shape[1], dtype=np.int64), (6, 1))
    return i6, vsum6, vsm, Csm, order


def run_engine(
    params: MMCParams,
    cfg: SimConfig,
    grid_schedule: np.ndarray,
    ctrl_kind: int,
    cstate: np.ndarray,
    cpar: np.ndarray,
    n_out: int,
    ctrl_rec_names: list[str],
    op: OperatingPoint | None = None,
    initial: tuple | None = None,
    attrs: dict | None = None,
    raise_on_bound: bool = True,
    progress=None,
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
    ctrl_kind : int
        0 open loop (:mod:`mmcsim.control.openloop`), 1 the paper's controller.
    cstate, cpar : ndarray
        Controller state (modified in place) and parameters.
    n_out : int
        Length of the controller output vector (8 + recorded controller signals).
    ctrl_rec_names : list of str
        Names of the recorded controller signals ``out[8:]``.
    op : OperatingPoint, optional
        Operating point for the steady-state start (default: the paper's rated point).
    initial : tuple, optional
        ``(i6, vsum6, vsm, Csm, order)`` to start from instead of the steady state.
    attrs : dict, optional
        Extra attributes stored with the result.
    raise_on_bound : bool
        Raise :class:`SimulationError` when the state leaves its bounds.
    progress : callable, optional
        ``progress(t_done, t_end)`` is called after each of about 50 chunks of the run.

    Returns
    -------
    RunOutput
    """
    from mmcsim.sim.kernel import run_loop

    op = op or OperatingPoint()
    if initial is None:
        ss = steady_state(params, op)
        initial = initial_plant_state(params, ss, cfg.model)
    i6, vsum6, vsm, Csm, order = (np.array(a, copy=True) for a in initial)
    R6, L6 = params.arm_RL()
    Minv = network_inverse(L6, params.L_s, params.L_dc, params.neutral == "earthed")
    n_steps = int(round(cfg.t_end / cfg.dt))
    ctrl_every = int(round(cfg.T_s / cfg.dt))
    rec_every = int(round(cfg.rec_dt / cfg.dt))
    bal_every = int(round((cfg.balancing_period or cfg.T_s) / cfg.dt))
    n_rec = n_steps // rec_every + 1
    n_cols = N_REC_PLANT + len(ctrl_rec_names)
    rec = np.full((n_rec, n_cols), np.nan)
    i_abort = cfg.i_abort if cfg.i_abort is not None else 20.0 * math.sqrt(2.0) * params.I_base
    status = np.zeros(4, dtype=np.int64)
    last = np.zeros(13)
    zoh = np.zeros(2 * n_out + 1)
    ext = np.array([-np.inf, np.inf, 0.0])  # extremes at the controller rate, see run_loop
    args_plant = (Minv, R6, params.R_s, params.R_dc, params.U_dc, params.omega, params.C_arm,
                  params.N, np.ascontiguousarray(grid_schedule, dtype=np.float64), i6, vsum6,
                  vsm, Csm, order, ctrl_kind, cstate, cpar, n_out, rec, i_abort,
                  cfg.v_abort_factor * params.U_dc, status, last, zoh)
    head = (cfg.dt, 0.0, ctrl_every, bal_every, rec_every, cfg.delay_samples,
            0 if cfg.model == "averaged" else 1, cfg.sorting)
    t0 = time.perf_counter()
    # chunks of whole controller periods, so that the ZOH state carries over exactly
    chunk = n_steps if progress is None else max(ctrl_every, (n_steps // 50) // ctrl_every
                                                    * ctrl_every)
    step, ir = 0, 0
    while True:
        stop = min(n_steps, step + chunk)
        run_loop(stop, *head, *args_plant, step, ir, ext)
        step, ir = int(status[1]), int(status[2])
        if progress is not None:
            progress(step * cfg.dt, cfg.t_end)
        if status[0] != 0 or step >= n_steps:
            break
    wall = time.perf_counter() - t0
    code = int(status[0])
    out = RunOutput(
        rec=rec[: int(status[2])],
        rec_names=plant_rec_names() + list(ctrl_rec_names),
        status=code,
        status_text=STATUS.get(code, "unknown"),
        stop_time=float(last[0]),
        trip_cause=TRIP_CAUSES.get(int(status[3]), f"code {int(status[3])}") if code == 2 else "",
        last_state=last,
        wall_time=wall,
        attrs={
            "mmcsim_version": __version__,
            "params": params.to_dict(),
            "sim_config": asdict(cfg),
            "extremes": {"v_sm_max_V": float(ext[0]), "v_sm_min_V": float(ext[1]),
                         "i_arm_max_A": float(ext[2])},
            "operating_point": {"P": op.P, "Q": op.Q, "U_g": [complex(op.U_g).real,
                                                              complex(op.U_g).imag]},
            **(attrs or {}),
        },
    )
    if code == 3:
        msg = (f"run stopped at t = {last[0]:.6f} s: state outside numerical/physical bounds; "
               f"arm currents [A] = {np.array2string(last[1:7], precision=1)}, "
               f"capacitor sums [V] = {np.array2string(last[7:13], precision=0)}")
        out.attrs["bound_violation"] = msg
        if raise_on_bound:
            raise SimulationError(msg)
    return out


def plant_rec_names() -> list[str]:
    """Column names of the plant part of the record array, in order."""
    from mmcsim.sim.layout import REC_PLANT

    names: list[str] = [""] * N_REC_PLANT
    for name, (s, n) in REC_PLANT.items():
        for j in range(n):
            names[s + j] = name if n == 1 else f"{name}[{j}]"
    return names


def with_overrides(cfg: SimConfig, **kw) -> SimConfig:
    """Return a copy of ``cfg`` with fields replaced (validated)."""
    return replace(cfg, **kw)

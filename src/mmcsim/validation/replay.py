"""A closed-loop per-submodule run replayed in ngspice, and the comparison.

:func:`replay` runs a :class:`ReplayCase` (a paper scenario at a reduced N, its fault moved
early, per-submodule recording on), writes the converter with the recorded switching as
netlists of :data:`SpiceOptions.segment_steps <mmcsim.validation.netlist.SpiceOptions>` steps
each (:func:`mmcsim.validation.netlist.write_netlist`), runs ngspice on them one after the
other (each segment starts from the state ngspice reached at the end of the previous one),
and compares at every plant step:

- every submodule's capacitor voltage, the six arm currents, the two DC pole currents and
  the three grid currents: ``max abs(mmcsim - ngspice) / max abs(mmcsim)`` per group;
- the balancing law, on ngspice's voltages and currents: at every balancing instant a
  charging arm (i >= 0) has inserted its n lowest-voltage submodules and a discharging arm
  its n highest (the largest violation, relative to the peak submodule voltage). The
  replay itself cannot see a wrong sorting decision (ngspice inserts what mmcsim inserted);
  this check can.

``docs/validation.md`` ("Per-submodule plant against ngspice") has the bound, the figures and
how to run it again (``scripts/spice_validation.py``).
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from mmcsim.plant.params import TABLE_III, MMCParams
from mmcsim.studies.paper import paper_scenario
from mmcsim.studies.scenario import Scenario
from mmcsim.validation.netlist import (
    OUTPUT_RAW,
    CircuitState,
    SpiceOptions,
    capacitor_voltages,
    circuit_currents,
    state_at,
    write_netlist,
)
from mmcsim.validation.ngspice import NgspiceError, ngspice_version, run_ngspice

#: Submodules per arm of the paper's converter (Table II), whose arm capacitance
#: C_SM / N a reduced-N case keeps.
N_PAPER = MMCParams().N
#: On-state resistance of one of the paper's submodules in the R_on case, ohm (the value of
#: the other per-submodule checks, ``docs/validation.md`` §2b); a reduced-N case keeps the
#: arm's N R_on.
R_ON_PAPER = 1e-3


@dataclass(frozen=True)
class ReplayCase:
    """A closed-loop per-submodule run to replay: a paper scenario at a reduced N.

    The reduced converter keeps the paper's arm capacitance (C_SM = 9.5 mF N / 433), so its
    energy, ripple and arm resonance are the paper's; with ``on_state`` the arm keeps the
    conduction resistance of the paper's 433 submodules (R_on = 433 x 1 mOhm / N).

    Parameters
    ----------
    name : str
        Label.
    scenario : str
        Paper scenario (``mmcsim.studies.paper``).
    method : int
        Reference method.
    N : int
        Submodules per arm.
    t_end : float
        Run length, s.
    t_fault : float
        Fault inception, s (the fault lasts beyond ``t_end``).
    C_tol : float
        Capacitance tolerance (relative standard deviation).
    on_state : bool
        Submodule on-state resistance (see above); off: ideal switches (R_on = 0).
    arm_z_dev : str or None
        Table III set (``"dev5"``, ``"dev10"``) or None (nominal arms).
    seed : int
        Seed of the capacitance draw.
    neutral : {"isolated", "earthed"}
        AC neutral.
    R_dc, L_dc : float
        Series resistance (ohm) and inductance (H) of each DC pole.
    """

    name: str = "nominal"
    scenario: str = "ac_C"
    method: int = 4
    N: int = 20
    t_end: float = 0.3
    t_fault: float = 0.1
    C_tol: float = 0.0
    on_state: bool = False
    arm_z_dev: str | None = None
    seed: int = 0
    neutral: str = "isolated"
    R_dc: float = 0.0
    L_dc: float = 0.0

    def params(self) -> MMCParams:
        """The case's converter parameters."""
        dev = TABLE_III[self.arm_z_dev] if self.arm_z_dev else (0.0,) * 6
        return MMCParams(N=self.N, C_SM=MMCParams().C_SM * self.N / N_PAPER,
                         R_on=R_ON_PAPER * N_PAPER / self.N if self.on_state else 0.0,
                         C_tol=self.C_tol, seed=self.seed, arm_z_dev=dev,
                         neutral=self.neutral, R_dc=self.R_dc, L_dc=self.L_dc)

    def to_scenario(self) -> Scenario:
        """The closed-loop scenario (every plant step recorded)."""
        sc = paper_scenario(self.scenario, method=self.method, model="submodule")
        dt = sc.sim.dt
        return sc.with_(params=self.params(), sim={"t_end": self.t_end, "rec_dt": dt},
                        fault={"t_start": self.t_fault, "t_clear": max(2.0, 2 * self.t_end)})


#: The acceptance cases: nominal parameters; C_tol = 0.1, R_on > 0 and Table III +-10 %.
NOMINAL = ReplayCase()
DEVIATIONS = ReplayCase(name="C_tol 0.1, R_on, dev10", C_tol=0.1, on_state=True,
                        arm_z_dev="dev10")
#: The rest of the netlist: an earthed neutral and DC poles with R and L.
EARTHED_DC_RL = ReplayCase(name="earthed, R_dc 0.5 ohm, L_dc 5 mH", neutral="earthed",
                           R_dc=0.5, L_dc=5e-3)


def error_bound(params: MMCParams, dt: float, t_end: float, opts: SpiceOptions,
                i_peak: float, v_peak: float, n_switchings: int) -> dict:
    """The a-priori bound of the difference mmcsim - ngspice, relative to a signal's peak.

    Every term is a worst case (``docs/validation.md`` derives them); their sum is the bound
    the comparison is held to, for the capacitor voltages and for the currents alike.
    Between two switching instants both integrate the same linear circuit, whose natural
    frequencies are at most ``w = max_j sqrt(S_j / L_j)`` (S_j the arm's elastance with
    every submodule inserted; the reactors and DC poles only add inductance); at the
    switching instants both restart (mmcsim's steps end there, ngspice's breakpoints are
    there and its switches change right after them).

    Parameters
    ----------
    params : MMCParams
        The run's parameters.
    dt, t_end : float
        Plant step and run length, s.
    opts : SpiceOptions
        ngspice settings.
    i_peak, v_peak : float
        Peak arm current (A) and peak submodule voltage (V) of the run.
    n_switchings : int
        Switching instants (steps at which some submodule changes state).

    Returns
    -------
    dict of str to float
        ``omega_max`` (rad/s); the terms ``rk4`` (mmcsim, (w dt)^5 / 120 per step),
        ``bdf2`` (ngspice, (2/9) (w h)^3 per step of h = max_step), ``restart`` (one
        backward Euler step of at most h / 10 after every switching instant,
        (w h / 10)^2 / 2 each), ``leakage`` (r_off: T / (r_off C_min) and
        v_peak / (r_off i_peak)), ``sampling`` ((w h)^2 / 8, linear interpolation between
        ngspice's points); and their sum, ``total``.
    """
    C = params.submodule_capacitances()
    _, L6 = params.arm_RL()
    S_max = (1.0 / C).sum(axis=1)
    w = float(np.sqrt(S_max / L6).max())
    h = opts.max_step
    n = t_end / dt
    terms = {
        "rk4": n * (w * dt) ** 5 / 120.0,
        "bdf2": (t_end / h) * (2.0 / 9.0) * (w * h) ** 3,
        "restart": n_switchings * 0.5 * (w * 0.1 * h) ** 2,
        "leakage": t_end / (opts.r_off * float(C.min())) + v_peak / (opts.r_off * i_peak),
        "sampling": (w * h) ** 2 / 8.0,
    }
    terms["total"] = sum(terms.values())
    terms["omega_max"] = w
    return terms


@dataclass
class Replay:
    """The comparison of a run with its ngspice replay.

    Attributes
    ----------
    case : ReplayCase
        What was run.
    options : SpiceOptions
        ngspice settings.
    errors : dict of str to float
        ``max abs(mmcsim - ngspice) / max abs(mmcsim)`` over the run: ``v_sm`` (every capacitor),
        ``i_arm`` (six arms), ``i_dc`` (both poles), ``i_s`` (grid).
    worst : dict of str to tuple
        Where each group's largest difference is: (time s, component).
    bound : dict of str to float
        The a-priori bound and its terms (:func:`error_bound`), computed before comparing.
    sorting_violation : float
        Largest violation of the balancing law at a balancing instant on ngspice's
        voltages, relative to the peak submodule voltage (<= 0: none; ties count 0).
    t : ndarray
        Compared instants, s.
    mmcsim, spice : dict of str to ndarray
        The compared signals (``v_sm`` (n, 6, N), ``i_arm``, ``i_dc``, ``i_s``).
    info : dict
        Wall times, ngspice version and time points, the run's status.
    """

    case: ReplayCase
    options: SpiceOptions
    errors: dict
    worst: dict
    bound: dict
    sorting_violation: float
    t: np.ndarray
    mmcsim: dict = field(repr=False)
    spice: dict = field(repr=False)
    info: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """Plain-type summary (case, options, errors, violation, info) for JSON."""
        return {"case": asdict(self.case), "options": asdict(self.options),
                "errors": self.errors, "worst": {k: list(v) for k, v in self.worst.items()},
                "bound": self.bound,
                "sorting_violation": self.sorting_violation, "info": self.info}


def relative_errors(ref: dict, other: dict, t: np.ndarray) -> tuple[dict, dict]:
    """The largest ``abs(ref - other) / max abs(ref)`` of each group, and where it is.

    Parameters
    ----------
    ref, other : dict of str to ndarray
        Signals by group, time first (same shapes).
    t : ndarray
        Their instants, s.

    Returns
    -------
    errors : dict of str to float
    worst : dict of str to (float, tuple)
        Time and component index of each group's largest difference.
    """
    errors, worst = {}, {}
    for name, a in ref.items():
        d = np.abs(np.asarray(other[name]) - a)
        at = np.unravel_index(int(np.argmax(d)), d.shape)
        errors[name] = float(d.max() / np.abs(a).max())
        worst[name] = (float(t[at[0]]), tuple(int(x) for x in at[1:]))
    return errors, worst


def sorting_violation(v: np.ndarray, i_arm: np.ndarray, inserted: np.ndarray,
                      instants: np.ndarray, i_min: float) -> float:
    """Largest violation of the sorting law: the n lowest in when charging, else the n highest.

    Parameters
    ----------
    v : ndarray, shape (n, 6, N)
        Capacitor voltages at the start of each step, V.
    i_arm : ndarray, shape (n, 6)
        Arm currents at the start of each step, A.
    inserted : ndarray, shape (n, 6, N)
        Insertion over each step.
    instants : ndarray of int
        Balancing instants (steps).
    i_min : float
        Arms with ``abs(i)`` below this are skipped (the sign of a current within the comparison's
        accuracy of zero is not known), A.

    Returns
    -------
    float
        max over instants and arms of (highest inserted - lowest bypassed) for a charging
        arm, (highest bypassed - lowest inserted) for a discharging one, V; 0 if no arm had
        both inserted and bypassed submodules.
    """
    worst = 0.0
    for k in instants:
        for j in range(6):
            on = inserted[k, j] != 0
            if on.all() or not on.any() or abs(i_arm[k, j]) < i_min:
                continue
            vin, vout = v[k, j, on], v[k, j, ~on]
            gap = vin.max() - vout.min() if i_arm[k, j] >= 0.0 else vout.max() - vin.min()
            worst = max(worst, float(gap))
    return worst


def replay(case: ReplayCase = NOMINAL, opts: SpiceOptions | None = None,
           folder: str | Path | None = None, keep: bool = False) -> Replay:
    """Run a case in mmcsim, replay it in ngspice and compare.

    Parameters
    ----------
    case : ReplayCase
        The run.
    opts : SpiceOptions, optional
        ngspice settings.
    folder : path-like, optional
        Folder for the netlists and ngspice's output (default: a temporary folder).
    keep : bool
        Keep the netlists, logs and raw files of the segments (else only the last).

    Returns
    -------
    Replay

    Raises
    ------
    NgspiceError
        If ngspice is missing or fails.
    mmcsim.sim.engine.SimulationError
        If the mmcsim run left its numerical bounds.
    """
    opts = opts or SpiceOptions()
    sc = case.to_scenario()
    p = sc.params
    dt = sc.sim.dt
    t0 = time.perf_counter()
    res = sc.run(raise_on_bound=True, record_submodules=True)
    wall_mmcsim = time.perf_counter() - t0
    ds = res.to_xarray()  # a run that tripped is compared up to its stop
    ins = np.asarray(ds["inserted"].values)
    n_steps = ins.shape[0] - 1  # the last row is the state at the end (nothing held after)
    mm = {"v_sm": np.asarray(ds["v_sm"].values), "i_arm": np.asarray(ds["i_arm"].values),
          "i_s": np.asarray(ds["i_s"].values)}
    mm["i_dc"] = np.stack([mm["i_arm"][:, 0:3].sum(axis=1), mm["i_arm"][:, 3:6].sum(axis=1)],
                          axis=1)
    grid = sc.grid().voltage_table()
    i_peak = float(np.abs(mm["i_arm"]).max())
    v_peak = float(np.abs(mm["v_sm"]).max())
    n_sw = int(np.any(ins[1:n_steps] != ins[: n_steps - 1], axis=(1, 2)).sum())
    bound = error_bound(p, dt, n_steps * dt, opts, i_peak, v_peak, n_sw)
    state = CircuitState.from_arms(mm["v_sm"][0], mm["i_arm"][0])
    spice = {"v_sm": [mm["v_sm"][:1]], "i_arm": [mm["i_arm"][:1]], "i_s": [mm["i_s"][:1]],
             "i_dc": [mm["i_dc"][:1]]}
    tmp = None
    if folder is None:
        tmp = tempfile.TemporaryDirectory(prefix="mmcsim-spice-")
        folder = tmp.name
    folder = Path(folder)
    wall_spice, points = 0.0, 0
    try:
        for k0 in range(0, n_steps, opts.segment_steps):
            k1 = min(n_steps, k0 + opts.segment_steps)
            net = write_netlist(p, grid, dt, ins[k0:k1], state, t0=k0 * dt, opts=opts,
                                title=f"mmcsim {case.name}: steps {k0}-{k1}")
            sub = folder / (f"seg{k0:06d}" if keep else "seg")
            sub.mkdir(parents=True, exist_ok=True)
            vec, info = run_ngspice(net, sub, OUTPUT_RAW)
            wall_spice += info["wall_s"]
            points += max(info["points"], 0)
            n = vec["time"].size
            if n != k1 - k0 + 1 or abs(vec["time"][-1] - (k1 - k0) * dt) > 1e-9 * dt:
                raise NgspiceError(f"segment {k0}-{k1}: {n} output points up to "
                                   f"{vec['time'][-1]!r} s, expected {k1 - k0 + 1} up to "
                                   f"{(k1 - k0) * dt!r} s")
            cur = circuit_currents(vec)
            spice["v_sm"].append(capacitor_voltages(vec, p.N)[1:])
            for name in ("i_arm", "i_s", "i_dc"):
                spice[name].append(cur[name][1:])
            state = state_at(vec, p.N, n - 1)
    finally:
        if tmp is not None:
            tmp.cleanup()
    sp = {name: np.concatenate(parts) for name, parts in spice.items()}
    mm = {name: a[: n_steps + 1] for name, a in mm.items()}
    t = np.asarray(ds["time"].values)[: n_steps + 1]
    errors, worst = relative_errors(mm, sp, t)
    bal = int(round((sc.sim.balancing_period or sc.sim.T_s) / dt))
    instants = np.arange(0, n_steps, bal)
    viol = sorting_violation(sp["v_sm"], sp["i_arm"], ins, instants, bound["total"] * i_peak)
    info = {"mmcsim_wall_s": wall_mmcsim, "ngspice_wall_s": wall_spice,
            "ngspice_points": points, "ngspice_version": ngspice_version(),
            "segments": math.ceil(n_steps / opts.segment_steps), "n_steps": n_steps,
            "switching_instants": n_sw, "v_sm_peak_V": v_peak, "i_arm_peak_A": i_peak,
            "v_sm_ripple_V": float(np.ptp(mm["v_sm"], axis=0).max()),
            "status": res.status, "stop_time_s": res.stop_time, "trip_cause": res.trip_cause}
    return Replay(case, opts, errors, worst, bound, viol / v_peak, t, mm, sp, info)

r"""The converter of a per-submodule run as a SPICE netlist, its switching replayed.

:func:`write_netlist` writes the circuit of ``docs/theory.md`` §9 element by element from the
run's parameters (not from mmcsim's network equations):

- six arms of N half-bridge submodules: each a capacitor (its own capacitance, the run's
  tolerance draw) behind an upper switch, and a lower switch across the submodule's
  terminals (the bypass path). Both are ngspice voltage-controlled switches with the
  on-state resistance ``R_on`` and an off-state resistance ``r_off``; one gate source per
  submodule drives the pair in opposition, so one of them conducts at any time;
- per arm its series resistance and inductance ``(1 + dev) R_arm``, ``(1 + dev) L_arm`` (the
  Table III deviation of that arm) and a zero-volt source that measures its current;
- the DC poles: ``U_dc/2`` sources from the midpoint (node 0), each behind ``R_dc``, ``L_dc``;
- per phase the reactor ``R_s``, ``L_s`` and the grid voltage, a behavioural source holding
  each segment's phase phasor of the run's voltage schedule (the sag included) on
  ``[t_from, next t_from)``; the sources' star point is the AC neutral, tied to the midpoint
  (``neutral = "earthed"``) or connected to nothing else (``"isolated"``).

**Switching.** The gates replay the recorded insertion of the run
(:data:`mmcsim.plant.signals.SUBMODULE_SIGNALS`, ``inserted``): mmcsim holds each
submodule's state over a plant step, so a gate is piecewise linear, with a ramp from the old
to the new state starting at every step boundary ``k dt`` where the state changes. The
switches are ngspice's ``sw`` with a negative hysteresis whose band covers the gate range
but ``_BAND`` (1e-9) at each end: a switch leaves its state as soon as its gate leaves the
end it sat at, so both switches of a submodule change at the first time point after the
boundary, which is a breakpoint (a PWL corner): ngspice has a time point on it, restarts
its integration there, and integrates the step after it with the new state, as if the
switches changed exactly at ``k dt``. The state at the boundary (sampled for the comparison)
is the one before the switching. The ramp itself (``ramp``, half a plant step) only keeps
ngspice's first step after the breakpoint from being tiny (its matrix is then
ill-conditioned: a capacitor's C/h against an off switch's 1e-9 S).

**What differs from an ideal circuit, and why.** (1) With ``R_on = 0`` (an ideal switch in
mmcsim) the switches use ``r_on_ideal`` and each arm's series resistor is lowered by
``N r_on_ideal``: one switch of every submodule conducts at any time, so the arm's resistance
is that of the run. (2) ``r_off`` leaks a bypassed capacitor's charge (time constant
``r_off C``) and bypasses an inserted one by ``v / r_off``. ``docs/validation.md`` bounds
both.

**Segments.** ngspice evaluates a PWL source by a search from its first corner, so a long
replay is split into segments (:func:`write_netlist` writes one): each starts from a
:class:`CircuitState` (the run's at t = 0, then the previous segment's end as ngspice
computed it) and runs in local time from 0 (``.tran ... uic``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mmcsim.plant.params import MMCParams
from mmcsim.plant.signals import ARM_NAMES, PHASE_NAMES
from mmcsim.refcalc.sequences import seq_to_abc

#: Gate distance from 0 or 1 at which a switch leaves its state (the width of the ends of
#: its negative hysteresis band; see the module docstring).
_BAND = 1e-9
#: File the netlist's control block writes (in ngspice's working folder).
OUTPUT_RAW = "output.raw"
#: Corners per line of a PWL source.
_PWL_PER_LINE = 8


@dataclass(frozen=True)
class SpiceOptions:
    """Settings of the netlist's switches and of ngspice's integration.

    Parameters
    ----------
    max_step : float
        Largest time step of ngspice's integration, s (``.tran`` TMAX); at most the run's
        plant step.
    method : {"gear", "trap"}
        Integration method: ``gear`` (BDF2, ngspice's default ``maxord`` 2); ngspice
        restarts with backward Euler at every breakpoint (every switching instant). ``trap``
        is accepted but did not finish a 0.3 s replay in 20 min (``docs/validation.md``).
    reltol, abstol, vntol : float
        ngspice's relative tolerance, current tolerance (A) and voltage tolerance (V).
    trtol : float
        ngspice's factor on its truncation-error estimate. The default 1e4 switches that
        step control off: the step is ``max_step`` (shorter only after a breakpoint), and the
        accuracy follows from it (``docs/validation.md``).
    r_off : float
        Off-state resistance of a switch, ohm.
    r_on_ideal : float
        On-state resistance used when the run's ``R_on`` is 0, ohm.
    ramp : float
        Duration of a gate ramp, s (below the plant step; the switches change at its start).
    segment_steps : int
        Plant steps per ngspice run (segment) of a replay.
    """

    max_step: float = 2e-6
    method: str = "gear"
    reltol: float = 1e-6
    abstol: float = 1e-9
    vntol: float = 1e-6
    trtol: float = 1e4
    r_off: float = 1e9
    r_on_ideal: float = 1e-3
    ramp: float = 1e-5
    segment_steps: int = 250

    def __post_init__(self) -> None:
        for name in ("max_step", "reltol", "abstol", "vntol", "trtol", "r_off", "r_on_ideal",
                     "ramp"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v)
                                           and v > 0):
                raise ValueError(f"parameter {name!r} = {v!r} is not allowed: must be a "
                                 "finite number > 0")
        if self.method not in ("gear", "trap"):
            raise ValueError(f"parameter 'method' = {self.method!r} is not allowed: must be "
                             "'gear' or 'trap'")
        s = self.segment_steps
        if isinstance(s, bool) or not isinstance(s, int) or s < 1:
            raise ValueError(f"parameter 'segment_steps' = {s!r} is not allowed: must be an "
                             "integer >= 1")


@dataclass(frozen=True)
class CircuitState:
    """The energy-storage state a netlist starts from: capacitor voltages, inductor currents.

    Attributes
    ----------
    v_sm : ndarray, shape (6, N)
        Capacitor voltage of every submodule, V (arm, submodule index).
    i_arm : ndarray, shape (6,)
        Arm inductor currents, A (upper a, b, c, lower a, b, c; upper: from the DC+ pole to
        the AC terminal, lower: from the AC terminal to the DC- pole).
    i_s : ndarray, shape (3,)
        Phase reactor currents, A (from the AC terminal to the grid).
    i_dc : ndarray, shape (2,)
        DC pole inductor currents, A (from the + source to the upper arms; from the lower
        arms to the - source).
    """

    v_sm: np.ndarray
    i_arm: np.ndarray
    i_s: np.ndarray
    i_dc: np.ndarray

    @classmethod
    def from_arms(cls, v_sm: np.ndarray, i_arm: np.ndarray) -> CircuitState:
        """The state of a run's record: reactor and pole currents by Kirchhoff's current law.

        Parameters
        ----------
        v_sm : ndarray, shape (6, N)
            Capacitor voltages, V.
        i_arm : ndarray, shape (6,)
            Arm currents, A.

        Returns
        -------
        CircuitState
        """
        i = np.asarray(i_arm, dtype=float)
        return cls(np.asarray(v_sm, dtype=float), i.copy(), i[0:3] - i[3:6],
                   np.array([i[0:3].sum(), i[3:6].sum()]))


def _f(x: float) -> str:
    """A float as SPICE reads it back to the last bit."""
    return repr(float(x))


def arm_nodes(j: int, N: int) -> list[str]:
    """Chain nodes of an arm: the top of submodule 0 ... the bottom of submodule N-1.

    Parameters
    ----------
    j : int
        Arm (0-5: upper a, b, c, lower a, b, c).
    N : int
        Submodules per arm.

    Returns
    -------
    list of str
        N + 1 node names; node i is the top of submodule i and the bottom of i - 1.
    """
    return [f"s_{ARM_NAMES[j]}_{i}" for i in range(N + 1)]


def capacitor_nodes(j: int, i: int) -> tuple[str, str]:
    """The positive and negative node of a submodule's capacitor.

    Parameters
    ----------
    j : int
        Arm (0-5).
    i : int
        Submodule index in the arm.

    Returns
    -------
    (str, str)
        The capacitor's positive node and its negative node (the submodule's bottom).
    """
    a = ARM_NAMES[j]
    return f"c_{a}_{i}", f"s_{a}_{i + 1}"


def gate_corners(states: np.ndarray, dt: float, ramp: float) -> list[tuple[float, int]]:
    """Corners of the gate drive of one submodule from its held states.

    Parameters
    ----------
    states : ndarray of int, shape (n_steps,)
        1 if inserted over step k (from ``k dt`` to ``(k + 1) dt``), else 0.
    dt : float
        Plant step, s.
    ramp : float
        Duration of a ramp, s (below ``dt``).

    Returns
    -------
    list of (float, int)
        ``(t, gate)``: the gate is ``states[0]`` from t = 0 and ramps from ``k dt`` to
        ``k dt + ramp`` at every k where the state changes.
    """
    s = np.asarray(states, dtype=np.int64)
    out = [(0.0, int(s[0]))]
    for k in np.flatnonzero(s[1:] != s[:-1]) + 1:
        t = k * dt
        out.append((t, int(s[k - 1])))
        out.append((t + ramp, int(s[k])))
    return out


def _pwl(name: str, node: str, corners: list[tuple[float, int]]) -> list[str]:
    items = [f"{_f(t)} {v}" for t, v in corners]
    lines = [f"{name} {node} 0 PWL("]
    for i in range(0, len(items), _PWL_PER_LINE):
        lines.append("+ " + " ".join(items[i:i + _PWL_PER_LINE]))
    lines.append("+ )")
    return lines


def grid_expression(table: np.ndarray, k: int, omega: float, t0: float) -> str:
    """The ngspice expression of grid phase ``k`` in local time (a segment from ``t0``).

    Parameters
    ----------
    table : ndarray, shape (n, 7)
        The voltage schedule (:meth:`mmcsim.faults.GridSchedule.voltage_table`): per segment
        ``t_from`` and the sequence phasors (V RMS).
    k : int
        Phase 0, 1, 2 (a, b, c).
    omega : float
        Grid angular frequency, rad/s.
    t0 : float
        Absolute time of the segment's local time 0, s.

    Returns
    -------
    str
        ``sqrt(2) |U_k| cos(omega time + phase)`` of each schedule segment, chosen by
        ``time`` (nested ``?:``), with ``phase = arg U_k + omega t0``.
    """
    terms = []
    for i in range(table.shape[0]):
        X = seq_to_abc(complex(table[i, 1], table[i, 2]), complex(table[i, 3], table[i, 4]),
                       complex(table[i, 5], table[i, 6]))[k]
        ph = math.remainder(math.atan2(X.imag, X.real) + omega * t0, 2.0 * math.pi)
        terms.append((float(table[i, 0]) - t0,
                      f"{_f(math.sqrt(2.0) * abs(X))}*cos({_f(omega)}*time+{_f(ph)})"))
    expr = terms[-1][1]
    for i in range(len(terms) - 2, -1, -1):
        t_next = terms[i + 1][0]
        if t_next <= 0.0:  # the segment ended before this netlist starts
            continue
        expr = f"(time < {_f(t_next)} ? {terms[i][1]} : {expr})"
    return expr


def write_netlist(params: MMCParams, grid_table: np.ndarray, dt: float, inserted: np.ndarray,
                  state: CircuitState, t0: float = 0.0, opts: SpiceOptions | None = None,
                  title: str = "mmcsim converter") -> str:
    """The SPICE netlist of a per-submodule run over some steps, its switching replayed.

    Parameters
    ----------
    params : MMCParams
        The run's parameters (arm deviations, ``R_on``, capacitance draw, DC poles, neutral).
    grid_table : ndarray, shape (n, 7)
        The run's grid voltage schedule (:meth:`mmcsim.faults.GridSchedule.voltage_table`).
    dt : float
        Plant step of the run, s.
    inserted : ndarray of int, shape (n_steps, 6, N)
        Insertion of every submodule held over each step.
    state : CircuitState
        Capacitor voltages and inductor currents at the first step.
    t0 : float
        Absolute time of the first step, s (the netlist runs in local time from 0).
    opts : SpiceOptions, optional
        Switch and integration settings.
    title : str
        First line of the netlist.

    Returns
    -------
    str
        The netlist: ngspice runs it in batch mode (``.tran`` over the ``n_steps`` steps from
        ``state``, ``uic``) and writes the saved vectors, linearly interpolated onto the
        plant steps, into :data:`OUTPUT_RAW`.

    Raises
    ------
    ValueError
        If the arrays do not match ``params.N``, ``opts.max_step > dt``, ``opts.ramp >= dt``
        or ``N opts.r_on_ideal`` exceeds the arm resistance.
    """
    opts = opts or SpiceOptions()
    N = params.N
    ins = np.asarray(inserted)
    n_steps = ins.shape[0]
    if ins.ndim != 3 or ins.shape[1:] != (6, N) or np.shape(state.v_sm) != (6, N):
        raise ValueError(f"inserted {ins.shape} and v_sm {np.shape(state.v_sm)} do not match "
                         f"N = {N}: must be (n_steps, 6, N) and (6, N)")
    if opts.max_step > dt * (1 + 1e-12):
        raise ValueError(f"parameter 'max_step' = {opts.max_step!r} is not allowed: must be "
                         f"<= the run's plant step {dt!r} s")
    if opts.ramp >= dt:
        raise ValueError(f"parameter 'ramp' = {opts.ramp!r} is not allowed: must be below the "
                         f"run's plant step {dt!r} s")
    C = params.submodule_capacitances()
    f = 1.0 + np.asarray(params.arm_z_dev, dtype=float)
    ideal = params.R_on == 0.0
    R_sw = opts.r_on_ideal if ideal else params.R_on
    R_series = f * params.R_arm - (N * opts.r_on_ideal if ideal else 0.0)
    if np.any(R_series <= 0.0):
        raise ValueError(f"parameter 'r_on_ideal' = {opts.r_on_ideal!r} is not allowed: "
                         f"N * r_on_ideal must be below the arm resistance {params.R_arm!r}")
    L_arm = f * params.L_arm
    t_end = n_steps * dt
    L = [f"* {title}",
         f"* N = {N} submodules per arm; {n_steps} plant steps of {dt!r} s from t = {t0!r} s"]
    # negative hysteresis over the gate range but _BAND at each end: a switch changes as soon
    # as its gate leaves the end it sat at (module docstring)
    vh = _f(-(0.5 - _BAND))
    for name, vt in (("sw_ins", 0.5), ("sw_byp", -0.5)):
        L.append(f".model {name} sw vt={vt} vh={vh} ron={_f(R_sw)} roff={_f(opts.r_off)}")
    # DC poles: U_dc/2 from the midpoint (node 0), each behind R_dc and L_dc; the pole
    # current flows from the + source to the upper arms and from the lower arms to the -
    L.append(f"V_dcp dcp 0 DC {_f(0.5 * params.U_dc)}")
    L.append(f"V_dcm 0 dcm DC {_f(0.5 * params.U_dc)}")
    elems = [(kind, val) for kind, val in (("R", params.R_dc), ("L", params.L_dc)) if val > 0]
    pole = {"p": "dcp", "m": "dcm"}
    if elems:
        pole = {"p": "p", "m": "m"}
        for pl, first, last, ipl in (("p", "dcp", "p", state.i_dc[0]),
                                     ("m", "m", "dcm", state.i_dc[1])):
            n0 = first
            for idx, (kind, val) in enumerate(elems):
                n1 = last if idx == len(elems) - 1 else f"dc{pl}_{idx}"
                ic = f" IC={_f(ipl)}" if kind == "L" else ""
                L.append(f"{kind}_dc{pl} {n0} {n1} {_f(val)}{ic}")
                n0 = n1
    # arms
    gates = []
    for j in range(6):
        a = ARM_NAMES[j]
        x = f"x_{PHASE_NAMES[j % 3]}"
        top, bottom = (pole["p"], x) if j < 3 else (x, pole["m"])
        s = arm_nodes(j, N)
        L.append(f"* arm {a}")
        L.append(f"V_i_{a} {top} {s[0]} DC 0")
        for i in range(N):
            cp, cn = capacitor_nodes(j, i)
            g = f"g_{a}_{i}"
            L.append(f"S_ins_{a}_{i} {s[i]} {cp} {g} 0 sw_ins")
            L.append(f"S_byp_{a}_{i} {s[i]} {s[i + 1]} 0 {g} sw_byp")
            L.append(f"C_{a}_{i} {cp} {cn} {_f(C[j, i])} IC={_f(state.v_sm[j, i])}")
            gates += _pwl(f"V_g_{a}_{i}", g, gate_corners(ins[:, j, i], dt, opts.ramp))
        L.append(f"R_{a} {s[N]} r_{a} {_f(R_series[j])}")
        L.append(f"L_{a} r_{a} {bottom} {_f(L_arm[j])} IC={_f(state.i_arm[j])}")
    # phase reactors and grid
    neutral = "0" if params.neutral == "earthed" else "n"
    for k, ph in enumerate(PHASE_NAMES):
        L.append(f"V_is_{ph} x_{ph} y_{ph} DC 0")
        L.append(f"R_s_{ph} y_{ph} z_{ph} {_f(params.R_s)}")
        L.append(f"L_s_{ph} z_{ph} w_{ph} {_f(params.L_s)} IC={_f(state.i_s[k])}")
        L.append(f"B_g_{ph} w_{ph} {neutral} V = "
                 f"{grid_expression(grid_table, k, params.omega, t0)}")
    # breakpoints where the grid schedule changes (a PWL source's corners are breakpoints)
    seg = [float(t) - t0 for t in grid_table[1:, 0] if 0.0 < float(t) - t0 < t_end]
    L += _pwl("V_brk", "brk", [(0.0, 0)] + [(t, 0) for t in seg] + [(t_end, 0)])
    L.append("R_brk brk 0 1")
    L += gates
    # output: the chain and capacitor nodes, the ammeters and DC sources
    save = []
    for j in range(6):
        save += [f"v({n})" for n in arm_nodes(j, N)]
        save += [f"v({capacitor_nodes(j, i)[0]})" for i in range(N)]
        save.append(f"i(v_i_{ARM_NAMES[j]})")
    save += [f"i(v_is_{ph})" for ph in PHASE_NAMES] + ["i(v_dcp)", "i(v_dcm)"]
    for i in range(0, len(save), 10):
        L.append(".save " + " ".join(save[i:i + 10]))
    L.append(f".options method={opts.method} reltol={_f(opts.reltol)} "
             f"abstol={_f(opts.abstol)} vntol={_f(opts.vntol)} trtol={_f(opts.trtol)}")
    L.append(f".tran {_f(dt)} {_f(t_end)} 0 {_f(opts.max_step)} uic")
    # the saved vectors, interpolated linearly onto the plant steps, into OUTPUT_RAW
    L += [".control", "set filetype=binary", "run", "linearize", f"write {OUTPUT_RAW}",
          "quit", ".endc", ".end"]
    return "\n".join(L) + "\n"


def capacitor_voltages(vec: dict[str, np.ndarray], N: int) -> np.ndarray:
    """Every capacitor voltage of an ngspice output, shape (points, 6, N), V.

    Parameters
    ----------
    vec : dict of str to ndarray
        ngspice's vectors (:func:`mmcsim.validation.ngspice.read_raw`).
    N : int
        Submodules per arm.

    Returns
    -------
    ndarray
    """
    n = vec["time"].size
    out = np.empty((n, 6, N))
    for j in range(6):
        for i in range(N):
            cp, cn = capacitor_nodes(j, i)
            out[:, j, i] = vec[f"v({cp})"] - vec[f"v({cn})"]
    return out


def circuit_currents(vec: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The measured currents of an ngspice output, in mmcsim's directions.

    Parameters
    ----------
    vec : dict of str to ndarray
        ngspice's vectors.

    Returns
    -------
    dict
        ``i_arm`` (points, 6), ``i_s`` (points, 3), ``i_dc`` (points, 2): the + pole's
        current into the upper arms and the lower arms' current into the - pole (a source's
        branch current flows into its + terminal).
    """
    return {
        "i_arm": np.stack([vec[f"i(v_i_{a})"] for a in ARM_NAMES], axis=1),
        "i_s": np.stack([vec[f"i(v_is_{ph})"] for ph in PHASE_NAMES], axis=1),
        "i_dc": np.stack([-vec["i(v_dcp)"], -vec["i(v_dcm)"]], axis=1),
    }


def state_at(vec: dict[str, np.ndarray], N: int, row: int) -> CircuitState:
    """The circuit state of an ngspice output at one of its points (to continue from).

    Parameters
    ----------
    vec : dict of str to ndarray
        ngspice's vectors.
    N : int
        Submodules per arm.
    row : int
        Point.

    Returns
    -------
    CircuitState
    """
    cur = circuit_currents(vec)
    v = np.empty((6, N))
    for j in range(6):
        for i in range(N):
            cp, cn = capacitor_nodes(j, i)
            v[j, i] = vec[f"v({cp})"][row] - vec[f"v({cn})"][row]
    return CircuitState(v, cur["i_arm"][row].copy(), cur["i_s"][row].copy(),
                        cur["i_dc"][row].copy())

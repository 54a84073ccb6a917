"""The plant as one object for the engine: network + arms, behind four calls.

The engine (:mod:`mmcsim.sim.kernel`) sees the converter only through

- :func:`plant_measure` — what the controller samples (:data:`~mmcsim.plant.signals.MEASUREMENTS`);
- :func:`plant_balance` — a balancing instant (sorting, :func:`mmcsim.plant.arms.arms_balance`);
- :func:`plant_insert` — the modulator: insertion held over the next step
  (:func:`mmcsim.plant.arms.arms_insert`);
- :func:`plant_step` — one step of the network with the insertion held, then the capacitor
  update; returns False if the state left its numerical bounds;
- :func:`plant_neutral` — the AC neutral potential, for a recorded row;
- :func:`plant_record` — every submodule's insertion and voltage, for a recorded row (when
  the run asks for the per-submodule recording).

Each takes the :class:`Plant` whole: the compiled loop then never takes arrays out of the
bundle itself, which would cost it an atomic reference-count update per array and call
(the plant's kernels are compiled without reference counting, :mod:`mmcsim.plant.arms`).

Its state is one record, :data:`PLANT_STATE` (network currents, per-arm insertion and
capacitor sums, integrator scratch), plus the per-submodule arrays
(:class:`~mmcsim.plant.arms.Submodules`), bundled with the network constants in
:class:`Plant`.

Compiled with ``_nrt=False`` like every plant kernel (no reference counting of arrays, see
:mod:`mmcsim.plant.arms`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from mmcsim.plant.arms import (
    ARM_STATE,
    MODELS,
    SUBMODULE,
    Submodules,
    _value_at,
    arms_balance,
    arms_charge,
    arms_insert,
    arms_measure,
    arms_reset,
    make_submodules,
)
from mmcsim.plant.circuit import NETWORK_STATE, network_record, network_step, neutral_potential
from mmcsim.plant.params import MMCParams
from mmcsim.plant.signals import SUBMODULE_SIGNALS
from mmcsim.plant.steady import SteadyState
from mmcsim.records import Record

#: The plant's state record: arm models and network (see :mod:`mmcsim.plant.arms`,
#: :mod:`mmcsim.plant.circuit`).
PLANT_STATE = Record("plant state", ARM_STATE + NETWORK_STATE,
                     doc="arm insertion and capacitor sums, arm currents, integrator scratch")


class Plant(NamedTuple):
    """Everything the compiled loop needs of the converter.

    Attributes
    ----------
    net : ndarray
        One-element :data:`mmcsim.plant.circuit.NETWORK` record (constants).
    st : ndarray
        One-element :data:`PLANT_STATE` record (modified by the run).
    sm : Submodules or None
        Per-submodule arrays; None for the arm-averaged model. The model is then part of the
        plant's type, so a run compiles only its own arm model: with ``sm is None`` the
        per-submodule branches are pruned before numba types them (the per-submodule arm
        kernels are a quarter of the closed loop's compile time).
    sub : ndarray, shape (rows, 6, N)
        The per-submodule recording, records of
        :data:`~mmcsim.plant.signals.SUBMODULE_SIGNALS` by recorded row, arm and submodule
        index (:func:`plant_record`); shape (0, 6, 1) when the run does not record it.
    """

    net: np.ndarray
    st: np.ndarray
    sm: Submodules | None
    sub: np.ndarray


def build_plant(params: MMCParams, model: str, sorting: bool = True,
                ss: SteadyState | None = None, initial: tuple | None = None) -> Plant:
    """The plant of a run, started from the phasor steady state or from a given state.

    Parameters
    ----------
    params : MMCParams
        Circuit parameters.
    model : {"averaged", "submodule"}
        Arm model.
    sorting : bool
        Capacitor-voltage sorting (per-submodule model).
    ss : SteadyState, optional
        Steady state to start from (arm currents, capacitor sums; equal submodule voltages).
    initial : tuple, optional
        ``(i6, vsum6, vsm, Csm)`` to start from instead of ``ss`` (``vsm``/``Csm`` of shape
        (6, N) for the per-submodule model, ignored otherwise).

    Returns
    -------
    Plant
    """
    if model not in MODELS:
        raise ValueError(f"parameter 'model' = {model!r} is not allowed: must be one of "
                         f"{MODELS}")
    R6, L6 = params.arm_RL()
    net = network_record(R6, L6, params.L_s, params.R_s, params.L_dc, params.R_dc,
                         params.U_dc, params.neutral == "earthed")
    if initial is None:
        if ss is None:
            raise ValueError("build_plant needs a steady state or an initial state")
        initial = initial_state(params, ss, model)
    i6, vsum6, vsm, Csm = (np.asarray(a, dtype=np.float64) for a in initial[:4])
    st = PLANT_STATE.zeros()
    r = st[0]
    r["model"] = MODELS.index(model)
    r["N"] = params.N
    r["C_arm"] = params.C_arm
    r["sorting"] = 1 if sorting else 0
    r["i_arm"][...] = i6
    r["v_sum"][...] = vsum6
    if model == "submodule":
        sm = make_submodules(vsm, Csm)
        arms_reset(r, sm)  # the sums of the per-submodule bookkeeping (v_sum re-summed)
    else:
        sm = None
    return Plant(net, st, sm, submodule_recording(0, 1))


def submodule_recording(rows: int, N: int) -> np.ndarray:
    """An empty per-submodule recording (:attr:`Plant.sub`) of ``rows`` recorded rows.

    Parameters
    ----------
    rows : int
        Recorded rows (0: no recording).
    N : int
        Submodules per arm.

    Returns
    -------
    ndarray, shape (rows, 6, N)
        Zeroed records of :data:`~mmcsim.plant.signals.SUBMODULE_SIGNALS`.
    """
    return np.zeros((rows, 6, N), dtype=SUBMODULE_SIGNALS.dtype)


def initial_state(params: MMCParams, ss: SteadyState, model: str) -> tuple:
    """Arm currents, capacitor sums and per-submodule voltages/capacitances at t = 0.

    Parameters
    ----------
    params : MMCParams
        Circuit parameters.
    ss : SteadyState
        Phasor steady state (``mmcsim.plant.steady.steady_state``).
    model : {"averaged", "submodule"}
        Arm model.

    Returns
    -------
    tuple
        ``(i6, vsum6, vsm, Csm)``; for the per-submodule model every submodule of an arm
        starts at vsum/N (an equal share of the arm energy, exact for equal C).
    """
    i6 = ss.i_arm0.copy()
    vsum6 = ss.vsum0.copy()
    if model == "submodule":
        Csm = params.submodule_capacitances()
        vsm = np.repeat((vsum6 / params.N)[:, None], params.N, axis=1).copy()
        vsum6 = vsm.sum(axis=1)
    else:
        Csm = np.full((6, 1), params.C_SM)
        vsm = np.zeros((6, 1))
    return i6, vsum6, vsm, Csm


@njit(cache=True, inline="always", _nrt=False)
def plant_measure(p, t, ug, meas):
    """Fill the measurement record the controller samples.

    Parameters
    ----------
    p : Plant
        The plant.
    t : float
        Time in s.
    ug : ndarray, shape (3,)
        Grid phase voltages in V.
    meas : record
        :data:`~mmcsim.plant.signals.MEASUREMENTS` record, written.
    """
    st = p.st[0]
    meas.t = t
    for k in range(3):
        meas.u_g[k] = ug[k]
        meas.i_s[k] = st.i_arm[k] - st.i_arm[3 + k]
    for j in range(6):
        meas.i_arm[j] = st.i_arm[j]
    arms_measure(st, p.sm, meas.v_sum, meas.v_max, meas.v_min, meas.E_arm)
    meas.i_dc = st.i_arm[0] + st.i_arm[1] + st.i_arm[2]
    meas.u_dc = p.net[0].U_dc


@njit(cache=True, _nrt=False)
def plant_balance(p):
    """A balancing instant (:func:`mmcsim.plant.arms.arms_balance`).

    Parameters
    ----------
    p : Plant
        The plant (its per-submodule arms re-sort; nothing happens for the averaged model).
    """
    arms_balance(p.st[0], p.sm)


@njit(cache=True, inline="always", _nrt=False)
def plant_insert(p, u_ref):
    """The insertion held over the next step, from the arm voltage references.

    Parameters
    ----------
    p : Plant
        The plant (its insertion is updated, :func:`mmcsim.plant.arms.arms_insert`).
    u_ref : ndarray, shape (6,)
        Arm voltage references in V (held controller output); the arm currents at the start
        of the step choose charging or discharging.
    """
    st = p.st[0]
    arms_insert(st, p.sm, u_ref, st.i_arm)


@njit(cache=True, _nrt=False)
def plant_neutral(p, ug):
    """Potential v_n of the AC neutral (:func:`mmcsim.plant.circuit.neutral_potential`).

    Parameters
    ----------
    p : Plant
        The plant (present currents and inserted voltages).
    ug : ndarray, shape (3,)
        Grid phase voltages in V.

    Returns
    -------
    float
        v_n in V.
    """
    return neutral_potential(p.net[0], p.st[0], ug)


@njit(cache=True, inline="always", _nrt=False)
def plant_record(p, row):
    """Write row ``row`` of the per-submodule recording, if it has that row.

    Every submodule's insertion held over the coming step and its capacitor voltage, by
    submodule index, O(N) per arm (:data:`~mmcsim.plant.signals.SUBMODULE_SIGNALS`). Nothing
    is done when :attr:`Plant.sub` has no such row (a run that does not record it).

    Parameters
    ----------
    p : Plant
        The plant (per-submodule model when it records).
    row : int
        Recorded row.
    """
    if row < p.sub.shape[0]:
        _record_submodules(p.st[0], p.sm, p.sub[row])


@njit(cache=True, _nrt=False)
def _record_submodules(st, sm, out):
    """:func:`plant_record` of one row ``out`` (nothing for the arm-averaged model)."""
    if sm is None:
        return
    x, od, S = sm.x, sm.order, sm.S
    for j in range(6):
        Q = st.Q[j]
        lo = st.lo[j]
        hi = st.hi[j]
        for q in range(st.N):
            r = out[j, od[j, q]]
            r.inserted = 1 if lo <= q < hi else 0
            r.v_sm = _value_at(x, od, S, j, Q, lo, hi, q)


@njit(cache=True, inline="always", _nrt=False)
def plant_step(p, ug0, ug1, ug2, dt, i_abort, v_abort):
    """One plant step: the network with the insertion held, then the capacitor update.

    Parameters
    ----------
    p : Plant
        The plant, advanced in place.
    ug0, ug1, ug2 : ndarray, shape (3,)
        Grid phase voltages at t, t + dt/2 and t + dt in V.
    dt : float
        Step in s.
    i_abort, v_abort : float
        Numerical/physical bounds: an arm current beyond ``i_abort`` (A) or a capacitor sum
        beyond ``v_abort`` (V, or below ``-1e-3 v_abort``) stops the run.

    Returns
    -------
    bool
        True while the state is finite and within the bounds.
    """
    st = p.st[0]
    network_step(p.net[0], st, ug0, ug1, ug2, dt)
    arms_charge(st, p.sm, st.q)
    ok = True
    for j in range(6):
        i = st.i_arm[j]
        v = st.v_sum[j]
        if not (math.isfinite(i) and math.isfinite(v)):
            ok = False
        elif abs(i) > i_abort or v > v_abort or v < -1e-3 * v_abort:
            ok = False
    return ok


def is_submodule(p: Plant) -> bool:
    """Whether the plant uses the per-submodule arm model.

    Parameters
    ----------
    p : Plant
        The plant.

    Returns
    -------
    bool
    """
    return int(p.st[0]["model"]) == SUBMODULE

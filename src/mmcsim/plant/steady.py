"""Phasor steady state of an operating point, used to start a run without a start-up transient.

With positive-sequence grid current only and no AC additive (circulating) current, each leg
k satisfies (``docs/theory.md``, "Steady-state start"):

- I_s = conj(S / (3 U_g)) (S injected into the grid, phasors RMS phase-to-neutral);
- U_diff = U_g + Z_eq I_s (paper eq. KVL);
- u_u = A - u_diff, u_l = A + u_diff with A = U_dc/2 - R_a I_sum^DC;
- I_sum^DC from the leg power balance <p_u> = A I_sum^DC - Re(U_diff conj(I_s))/2 = 0.

The arm energy ripple follows by integrating p_u = u_u i_u (and p_l) over one period; the
capacitor voltages at t = 0 are those of the ripple waveform around the nominal mean energy.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.refcalc.sequences import phase_phasor


@dataclass(frozen=True)
class SteadyState:
    """Steady-state phasors (SI, RMS) and initial plant state.

    Attributes
    ----------
    U_g, I_s, U_diff : complex
        Positive-sequence grid voltage, grid current and differential voltage (phase a).
    I_dc : float
        DC additive current per phase, A.
    A : float
        DC part of each arm voltage, U_dc/2 - R_a I_dc, V.
    i_arm0 : ndarray, shape (6,)
        Arm currents at t = 0.
    vsum0 : ndarray, shape (6,)
        Capacitor voltage sums at t = 0.
    E_mean : float
        Mean arm energy the ripple is built around, J.
    T : float
        Fundamental period, s.
    t_ripple : ndarray, shape (n,)
        Time grid over one period [0, T].
    E_ripple : ndarray, shape (6, n)
        Zero-mean arm energy ripple on ``t_ripple`` (J).
    """

    U_g: complex
    I_s: complex
    U_diff: complex
    I_dc: float
    A: float
    i_arm0: np.ndarray
    vsum0: np.ndarray
    E_mean: float
    T: float = 0.02
    t_ripple: np.ndarray = None  # type: ignore[assignment]
    E_ripple: np.ndarray = None  # type: ignore[assignment]

    def arm_energies(self, t: np.ndarray | float) -> np.ndarray:
        """Steady-state arm energies at time(s) ``t`` (periodic), in J.

        Parameters
        ----------
        t : float or ndarray
            Time(s) in s.

        Returns
        -------
        ndarray
            Shape ``(..., 6)``: the six arms (upper a, b, c, lower a, b, c) at each time.
        """
        tt = np.mod(np.asarray(t, dtype=float), self.T)
        return self.E_mean + np.stack(
            [np.interp(tt, self.t_ripple, self.E_ripple[j]) for j in range(6)], axis=-1)


def _op_text(op: OperatingPoint) -> str:
    u = complex(op.U_g)
    return f"P = {op.P:g} pu, Q = {op.Q:g} pu, |U_g| = {abs(u):.3g} pu"


def steady_state(params: MMCParams, op: OperatingPoint, t0: float = 0.0) -> SteadyState:
    """Compute the steady state of ``op`` for nominal (equal) arm impedances.

    Parameters
    ----------
    params : MMCParams
        Converter parameters.
    op : OperatingPoint
        Set-points (pu).
    t0 : float
        Time at which the initial state is evaluated (phasor reference at t = 0).

    Returns
    -------
    SteadyState
        Computed once per process for arguments of identical ``repr`` (the last 64) and
        shared: its arrays are read-only.

    Raises
    ------
    ValueError
        If the operating point is infeasible with these parameters: the leg power balance has
        no DC solution, or the arm energy ripple would exceed the stored energy (an arm would
        have to hold negative energy), e.g. at a very low ``op.U_g`` for the given power or a
        very large ``params.N`` for the given ``params.C_SM``.
    """
    # params and op are frozen; a sweep asks for the same few steady states thousands of
    # times (each run's check and its plant), so each is computed once per process. The key
    # is the arguments' repr: exact for floats (-0.0 and 0.0, 1 and 1.0 stay apart), so a hit
    # returns what the computation would. An infeasible point raises and is not stored.
    key = repr((params, op, t0))
    with _MEMO_LOCK:  # a Dask worker runs tasks in threads
        ss = _MEMO.get(key)
    if ss is None:
        ss = _checked(params, op, t0)
        with _MEMO_LOCK:
            if len(_MEMO) >= _MEMO_SIZE:
                _MEMO.pop(next(iter(_MEMO)), None)  # the oldest entry
            _MEMO[key] = ss
    return ss


_MEMO: dict[str, SteadyState] = {}
_MEMO_SIZE = 64
_MEMO_LOCK = threading.Lock()


def _checked(params: MMCParams, op: OperatingPoint, t0: float) -> SteadyState:
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        ss = _steady_state(params, op, t0)
    for x in (ss.i_arm0, ss.vsum0, ss.t_ripple, ss.E_ripple):
        x.flags.writeable = False  # shared by every caller (see steady_state)
    if not all(np.all(np.isfinite(x)) for x in (ss.i_arm0, ss.vsum0, ss.E_ripple, ss.I_dc,
                                                 ss.A)):
        raise ValueError(f"operating point {_op_text(op)} is infeasible with these parameters: "
                         "its steady state is not a finite number (the parameters' products "
                         "leave a float's range); choose parameters of a real converter")
    return ss


def _steady_state(params: MMCParams, op: OperatingPoint, t0: float) -> SteadyState:
    w = params.omega
    U_g = complex(op.U_g) * params.U_base
    S = (op.P + 1j * op.Q) * params.S_n
    I_s = np.conj(S / (3.0 * U_g))
    U_diff = U_g + params.Z_eq * I_s
    R_a = params.R_arm + params.N * params.R_on
    half = 0.5 * params.U_dc
    p = (U_diff * np.conj(I_s)).real / 2.0  # = A * I_dc
    if R_a > 0:
        disc = half * half - 4.0 * R_a * p
        if disc < 0:
            raise ValueError(f"operating point {_op_text(op)} is infeasible with these "
                             "parameters: the leg power balance has no DC solution (the arm "
                             "resistance takes more than the DC voltage can deliver); lower "
                             "|P + jQ| or params.R_on / params.z_arm_pu")
        I_dc = (half - math.sqrt(disc)) / (2.0 * R_a)
    else:
        I_dc = p / half
    A = half - R_a * I_dc

    # Arm energy ripple over one period, sampled finely and integrated by the trapezoid rule.
    n = 4000
    T = 2.0 * math.pi / w
    t = np.linspace(0.0, T, n + 1)
    E_mean = params.E_arm_nom
    i_arm0 = np.zeros(6)
    vsum0 = np.zeros(6)
    E_rip = np.zeros((6, n + 1))
    for k in range(3):
        D = phase_phasor(U_diff, 0j, k)
        Ik = phase_phasor(I_s, 0j, k)
        d = math.sqrt(2.0) * (D * np.exp(1j * w * t)).real
        s = math.sqrt(2.0) * (Ik * np.exp(1j * w * t)).real
        for arm, sign in ((k, -1.0), (3 + k, 1.0)):
            u = A + sign * d
            i = I_dc - sign * s / 2.0
            pw = u * i
            E = np.concatenate(([0.0], np.cumsum(0.5 * (pw[1:] + pw[:-1]) * np.diff(t))))
            E -= np.trapezoid(E, t) / T  # zero-mean ripple
            if not E_mean + float(np.min(E)) > 0.0:
                raise ValueError(
                    f"operating point {_op_text(op)} is infeasible with these parameters: "
                    f"the arm energy would swing by {(np.max(E) - np.min(E)) / 1e6:.3g} MJ "
                    f"around the nominal arm energy E_arm,n = 1/2 (C_SM/N) U_dc^2 = "
                    f"{E_mean / 1e6:.3g} MJ, so an arm would have to store negative energy; "
                    "lower |P + jQ|, raise op.U_g or params.C_SM, or lower params.N")
            E_rip[arm] = E
            Et0 = np.interp(t0 % T, t, E)
            vsum0[arm] = math.sqrt(2.0 * (E_mean + Et0) / params.C_arm)
            i_arm0[arm] = I_dc - sign * math.sqrt(2.0) * (Ik * np.exp(1j * w * t0)).real / 2.0
    return SteadyState(U_g=U_g, I_s=I_s, U_diff=U_diff, I_dc=I_dc, A=A, i_arm0=i_arm0,
                       vsum0=vsum0, E_mean=E_mean, T=T, t_ripple=t, E_ripple=E_rip)

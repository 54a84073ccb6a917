r"""Piecewise-constant grid-voltage schedules for the compiled engine.

A :class:`GridSchedule` turns a list of sags into two float64 arrays:

- the **voltage table**, shape ``(n_segments, 7)``, columns
  ``[t_from_s, Re U+, Im U+, Re U-, Im U-, Re U0, Im U0]``: sequence phasors of the grid
  voltage in volts RMS phase-to-neutral (pu times ``u_base_phase``); the first row has
  ``t_from = 0`` and the balanced pre-fault voltage; rows are sorted by strictly increasing
  ``t_from``; a row applies from its ``t_from`` until the next row's;
- the **FRT table**, shape ``(n_segments, 3)``, columns ``[t_from_s, Re I_s+, Im I_s+]`` (pu),
  same ``t_from`` column; NaN means "no prescribed set-point, use the normal P/Q references".

The numba-compiled readers :func:`segment_index`, :func:`grid_sequence_at`,
:func:`grid_voltage_abc` and :func:`frt_current_at` are the one implementation shared by the
engine and the tests.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from mmcsim.faults import _validate as _v
from mmcsim.faults.sags import BalancedPreFault, Sag
from mmcsim.refcalc.sequences import phasor_to_inst_rot, seq_to_abc

__all__ = [
    "U_BASE_PHASE",
    "OMEGA_NOMINAL",
    "VOLTAGE_COLUMNS",
    "FRT_COLUMNS",
    "GridSchedule",
    "segment_index",
    "grid_sequence_at",
    "grid_voltage_abc",
    "grid_voltage_abc_rot",
    "frt_current_at",
]

#: Base phase-to-neutral RMS voltage of the 325 kV grid (V).
U_BASE_PHASE: float = 325e3 / math.sqrt(3.0)
#: Nominal angular frequency, 50 Hz (rad/s).
OMEGA_NOMINAL: float = 2.0 * math.pi * 50.0
#: Column names of the voltage table.
VOLTAGE_COLUMNS: tuple[str, ...] = (
    "t_from_s",
    "re_u_pos",
    "im_u_pos",
    "re_u_neg",
    "im_u_neg",
    "re_u_zero",
    "im_u_zero",
)
#: Column names of the FRT current set-point table.
FRT_COLUMNS: tuple[str, ...] = ("t_from_s", "re_i_s_pos_pu", "im_i_s_pos_pu")


@dataclass(frozen=True)
class GridSchedule:
    """Grid voltage as a sequence of non-overlapping sags on a balanced pre-fault grid.

    Parameters
    ----------
    sags : Sag or iterable of Sag
        The faults. Each applies on ``[t_start, t_clear)``; between faults the grid is at the
        balanced pre-fault voltage. Faults must not overlap (one may start when another
        clears) and must start after t = 0.
    u_base_phase : float
        Base phase-to-neutral RMS voltage in V (default 325 kV / sqrt 3).
    pre_fault : BalancedPreFault
        The grid outside the faults (default: balanced, ``U+ = 1`` pu at 0 degrees).

    Raises
    ------
    ValueError
        On overlapping faults, a fault starting at t <= 0, an object that is not a sag, or a
        non-positive or non-finite base voltage.
    """

    sags: tuple[Sag, ...] = ()
    u_base_phase: float = U_BASE_PHASE
    pre_fault: BalancedPreFault = field(default_factory=BalancedPreFault)

    def __post_init__(self) -> None:
        sags = self.sags
        if isinstance(sags, Sag):
            sags = (sags,)
        elif isinstance(sags, Iterable):
            sags = tuple(sags)
        else:
            raise ValueError(f"sags must be a sag or an iterable of sags, got {sags!r}")
        for i, s in enumerate(sags):
            if not isinstance(s, Sag) or isinstance(s, BalancedPreFault):
                raise ValueError(
                    f"sags[{i}] must be a fault object (BollenSag, SequenceSag, "
                    f"InternalSingularSag), got {s!r}"
                )
            if not s.t_start > 0.0:
                raise ValueError(
                    f"sags[{i}].t_start must be > 0 s in a schedule (the first segment is "
                    f"the pre-fault grid), got {s.t_start!r}"
                )
        sags = tuple(sorted(sags, key=lambda s: s.t_start))
        for prev, nxt in zip(sags, sags[1:], strict=False):
            if nxt.t_start < prev.t_clear:
                raise ValueError(
                    "sags must not overlap: a fault starting at t_start = "
                    f"{nxt.t_start!r} s begins before the previous one clears at "
                    f"t_clear = {prev.t_clear!r} s"
                )
        base = _v.real_number("u_base_phase", self.u_base_phase)
        if base <= 0.0:
            raise ValueError(f"u_base_phase must be a positive voltage in V, got {base!r}")
        object.__setattr__(self, "sags", sags)
        object.__setattr__(self, "u_base_phase", base)

    def segments(self) -> list[tuple[float, Sag]]:
        """Piecewise-constant segments as ``(t_from, sag)``, the pre-fault grid included.

        Returns
        -------
        list of (float, Sag)
            Sorted by strictly increasing ``t_from``; the first has ``t_from = 0`` and
            :class:`BalancedPreFault`.
        """
        segs: list[tuple[float, Sag]] = [(0.0, self.pre_fault)]
        for s in self.sags:
            if segs[-1][0] == s.t_start:  # previous fault cleared exactly here
                segs[-1] = (s.t_start, s)
            else:
                segs.append((s.t_start, s))
            segs.append((s.t_clear, self.pre_fault))
        return segs

    def voltage_table(self) -> np.ndarray:
        """Build the voltage table, shape ``(n_segments, 7)`` (see the module docstring).

        Returns
        -------
        ndarray of float64
            C-contiguous ``[t_from_s, Re U+, Im U+, Re U-, Im U-, Re U0, Im U0]`` in V RMS.
        """
        segs = self.segments()
        out = np.empty((len(segs), 7), dtype=np.float64)
        for i, (t0, sag) in enumerate(segs):
            up, un, u0 = (self.u_base_phase * z for z in sag.sequence_pu())
            out[i] = (t0, up.real, up.imag, un.real, un.imag, u0.real, u0.imag)
        return out

    def frt_table(self) -> np.ndarray:
        """Build the FRT current set-point table, shape ``(n_segments, 3)``.

        Returns
        -------
        ndarray of float64
            ``[t_from_s, Re I_s+, Im I_s+]`` in pu; NaN where no set-point is prescribed.
        """
        segs = self.segments()
        out = np.full((len(segs), 3), np.nan, dtype=np.float64)
        for i, (t0, sag) in enumerate(segs):
            out[i, 0] = t0
            i_s = sag.frt_current_pu()
            if i_s is not None:
                out[i, 1] = i_s.real
                out[i, 2] = i_s.imag
        return out

    def voltage_abc(self, t: float | np.ndarray, omega: float = OMEGA_NOMINAL) -> np.ndarray:
        """Instantaneous phase voltages (V) at time(s) ``t``.

        Parameters
        ----------
        t : float or ndarray
            Time(s) in s.
        omega : float
            Angular frequency in rad/s.

        Returns
        -------
        ndarray
            Shape ``(3,)`` for scalar ``t``, else ``(3, len(t))``.
        """
        table = self.voltage_table()
        ts = np.atleast_1d(np.asarray(t, dtype=np.float64))
        out = np.empty((3, ts.size), dtype=np.float64)
        buf = np.empty(3, dtype=np.float64)
        for i in range(ts.size):
            grid_voltage_abc(table, ts[i], omega, buf)
            out[:, i] = buf
        return out[:, 0] if np.ndim(t) == 0 else out


@njit(cache=True, _nrt=False)
def segment_index(table, t):
    """Index of the row active at time ``t``: the last row with ``t_from <= t``.

    Parameters
    ----------
    table : ndarray
        Voltage or FRT table (column 0 is ``t_from``, strictly increasing, first 0).
    t : float
        Time in s; times before the first row map to row 0.

    Returns
    -------
    int
        The row index.
    """
    lo = 0
    hi = table.shape[0] - 1
    if t < table[0, 0]:
        return 0
    while lo < hi:  # invariant: table[lo, 0] <= t
        mid = (lo + hi + 1) // 2
        if table[mid, 0] <= t:
            lo = mid
        else:
            hi = mid - 1
    return lo


@njit(cache=True, _nrt=False)
def grid_sequence_at(table, t):
    """Sequence phasors ``(U+, U-, U0)`` (V RMS) of the segment active at ``t``.

    Parameters
    ----------
    table : ndarray
        Voltage table, shape ``(n, 7)``.
    t : float
        Time in s.

    Returns
    -------
    (complex, complex, complex)
        ``(U+, U-, U0)``.
    """
    i = segment_index(table, t)
    up = complex(table[i, 1], table[i, 2])
    un = complex(table[i, 3], table[i, 4])
    u0 = complex(table[i, 5], table[i, 6])
    return up, un, u0


@njit(cache=True, _nrt=False)
def grid_voltage_abc(schedule, t, omega, out3):
    """Write the instantaneous phase voltages at time ``t`` into ``out3``.

    ``u_k(t) = sqrt(2) Re{(U+ e^{j alpha_k} + U- e^{-j alpha_k} + U0) e^{j omega t}}`` with the
    phasors of the segment active at ``t``.

    Parameters
    ----------
    schedule : ndarray
        Voltage table, shape ``(n, 7)``.
    t : float
        Time in s.
    omega : float
        Angular frequency in rad/s.
    out3 : ndarray
        Output, shape ``(3,)``: ``u_a, u_b, u_c`` in V.
    """
    grid_voltage_abc_rot(schedule, t, math.cos(omega * t), math.sin(omega * t), out3)


@njit(cache=True, _nrt=False)
def grid_voltage_abc_rot(schedule, t, cos_wt, sin_wt, out3):
    """:func:`grid_voltage_abc` with the rotation ``e^{j omega t} = cos_wt + j sin_wt`` given.

    The engine computes the rotation once per step for all phases and stage times.

    Parameters
    ----------
    schedule : ndarray
        Voltage table, shape ``(n, 7)``.
    t : float
        Time in s (selects the segment).
    cos_wt, sin_wt : float
        cos(omega t) and sin(omega t).
    out3 : ndarray
        Output, shape ``(3,)``: ``u_a, u_b, u_c`` in V.
    """
    up, un, u0 = grid_sequence_at(schedule, t)
    ua, ub, uc = seq_to_abc(up, un, u0)
    out3[0] = phasor_to_inst_rot(ua, cos_wt, sin_wt)
    out3[1] = phasor_to_inst_rot(ub, cos_wt, sin_wt)
    out3[2] = phasor_to_inst_rot(uc, cos_wt, sin_wt)


#: Length of the cache of :func:`grid_voltage_abc_cached`.
GRID_CACHE_SIZE = 8


@njit(cache=True, inline="always", _nrt=False)
def grid_segment_to_cache(schedule, t, cache):
    """Write the segment active at ``t`` into a grid cache (:func:`grid_voltage_abc_cached`).

    Parameters
    ----------
    schedule : ndarray
        Voltage table, shape ``(n, 7)``.
    t : float
        Time in s.
    cache : ndarray
        Shape ``(GRID_CACHE_SIZE,)``, written: the segment's time span and phase phasors.
    """
    i = segment_index(schedule, t)
    up = complex(schedule[i, 1], schedule[i, 2])
    un = complex(schedule[i, 3], schedule[i, 4])
    u0 = complex(schedule[i, 5], schedule[i, 6])
    ua, ub, uc = seq_to_abc(up, un, u0)
    # row i is active from its t_from (row 0: from -inf) to the next row's t_from
    cache[0] = schedule[i, 0] if i > 0 else -math.inf
    cache[1] = schedule[i + 1, 0] if i + 1 < schedule.shape[0] else math.inf
    cache[2] = ua.real
    cache[3] = ua.imag
    cache[4] = ub.real
    cache[5] = ub.imag
    cache[6] = uc.real
    cache[7] = uc.imag


@njit(cache=True, inline="always", _nrt=False)
def grid_voltage_abc_cached(schedule, t, cos_wt, sin_wt, cache, out3):
    """:func:`grid_voltage_abc_rot` with the phase phasors of the active segment cached.

    The table is piecewise constant, so the phase phasors only change when ``t`` leaves the
    segment they were computed for; the engine evaluates the grid at three stage times per
    plant step and would otherwise look the segment up and transform its sequence phasors
    three times. The values are those of :func:`grid_voltage_abc_rot`, bit for bit (the same
    row, the same transform; tested).

    Parameters
    ----------
    schedule : ndarray
        Voltage table, shape ``(n, 7)``.
    t : float
        Time in s.
    cos_wt, sin_wt : float
        cos(omega t) and sin(omega t).
    cache : ndarray
        Shape ``(GRID_CACHE_SIZE,)``: ``[t_lo, t_hi, Re u_a, Im u_a, Re u_b, Im u_b, Re u_c,
        Im u_c]``, valid for ``t_lo <= t < t_hi``; all zeros (or NaN) means empty.
    out3 : ndarray
        Output, shape ``(3,)``: ``u_a, u_b, u_c`` in V.
    """
    if not (cache[0] <= t < cache[1]):
        grid_segment_to_cache(schedule, t, cache)
    out3[0] = phasor_to_inst_rot(complex(cache[2], cache[3]), cos_wt, sin_wt)
    out3[1] = phasor_to_inst_rot(complex(cache[4], cache[5]), cos_wt, sin_wt)
    out3[2] = phasor_to_inst_rot(complex(cache[6], cache[7]), cos_wt, sin_wt)


@njit(cache=True, _nrt=False)
def frt_current_at(frt, t):
    """Prescribed ``I_s+`` (pu) at time ``t``; NaN (real and imaginary) if none.

    Parameters
    ----------
    frt : ndarray
        FRT table, shape ``(n, 3)``.
    t : float
        Time in s.

    Returns
    -------
    complex
        The set-point, or ``complex(nan, nan)`` meaning "use the normal P/Q references".
    """
    i = segment_index(frt, t)
    return complex(frt[i, 1], frt[i, 2])

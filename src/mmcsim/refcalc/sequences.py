r"""Symmetrical components and phasor/waveform conversion in the paper's conventions.

Conventions (``docs/theory.md``, section "Conventions"):

- Phasors are RMS: :math:`x(t) = \sqrt{2}\,\mathrm{Re}\{X e^{j\omega t}\}`, so the period
  average of :math:`x\,y` is :math:`\mathrm{Re}\{X \bar Y\}`.
- Phase shifts :math:`\alpha_a = 0`, :math:`\alpha_b = -2\pi/3`, :math:`\alpha_c = +2\pi/3`;
  a phase quantity is :math:`X^k = X^+ e^{j\alpha_k} + X^- e^{-j\alpha_k} + X^0`.

Every function here is compiled with numba and accepts complex scalars or complex arrays of
equal shape, so the same code serves the simulator's compiled loop and vectorised analysis.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Phase shifts alpha_k of phases a, b, c (radians).
ALPHA = np.array([0.0, -2.0 * math.pi / 3.0, 2.0 * math.pi / 3.0])

_A = complex(math.cos(2.0 * math.pi / 3.0), math.sin(2.0 * math.pi / 3.0))  # e^{j2pi/3}
_A2 = _A * _A
_SQRT2 = math.sqrt(2.0)


@njit(cache=True)
def abc_to_seq(xa, xb, xc):
    """Positive, negative and zero sequence phasors of three phase phasors.

    Parameters
    ----------
    xa, xb, xc : complex or ndarray of complex
        Phase phasors (RMS).

    Returns
    -------
    (xp, xn, x0) : tuple of complex or ndarray
        Sequence phasors such that ``x_k = xp*e^{j alpha_k} + xn*e^{-j alpha_k} + x0``.
    """
    xp = (xa + _A * xb + _A2 * xc) / 3.0
    xn = (xa + _A2 * xb + _A * xc) / 3.0
    x0 = (xa + xb + xc) / 3.0
    return xp, xn, x0


@njit(cache=True)
def seq_to_abc(xp, xn, x0):
    """Phase phasors from sequence phasors (inverse of :func:`abc_to_seq`).

    Parameters
    ----------
    xp, xn, x0 : complex or ndarray of complex
        Positive, negative and zero sequence phasors (RMS).

    Returns
    -------
    (xa, xb, xc) : tuple of complex or ndarray
        Phase phasors, ``x_k = xp*e^{j alpha_k} + xn*e^{-j alpha_k} + x0``.
    """
    xa = xp + xn + x0
    xb = _A2 * xp + _A * xn + x0
    xc = _A * xp + _A2 * xn + x0
    return xa, xb, xc


@njit(cache=True)
def phase_phasor(xp, xn, k):
    """Phasor of phase ``k`` (0, 1, 2 for a, b, c) built from positive and negative sequence.

    Parameters
    ----------
    xp, xn : complex or ndarray of complex
        Positive and negative sequence phasors.
    k : int
        Phase index, 0 (a), 1 (b) or 2 (c).

    Returns
    -------
    complex or ndarray
        ``xp*e^{j alpha_k} + xn*e^{-j alpha_k}``.
    """
    if k == 0:
        return xp + xn
    elif k == 1:
        return _A2 * xp + _A * xn
    return _A * xp + _A2 * xn


@njit(cache=True)
def phasor_to_inst_rot(X, cos_wt, sin_wt):
    """Instantaneous value ``sqrt(2) * Re(X * (cos_wt + j sin_wt))`` of an RMS phasor.

    The form of :func:`phasor_to_inst` for callers that evaluate several phasors at one
    instant and compute the rotation once.

    Parameters
    ----------
    X : complex or ndarray of complex
        RMS phasor.
    cos_wt, sin_wt : float or ndarray
        cos(omega t) and sin(omega t).

    Returns
    -------
    float or ndarray
        The waveform value(s).
    """
    return _SQRT2 * (X.real * cos_wt - X.imag * sin_wt)


@njit(cache=True)
def phasor_to_inst(X, omega, t):
    """Instantaneous value of an RMS phasor: ``sqrt(2) * Re(X * exp(j*omega*t))``.

    Parameters
    ----------
    X : complex or ndarray of complex
        RMS phasor.
    omega : float
        Angular frequency in rad/s.
    t : float or ndarray
        Time in s.

    Returns
    -------
    float or ndarray
        The waveform value(s).
    """
    return phasor_to_inst_rot(X, np.cos(omega * t), np.sin(omega * t))


def inst_to_phasor(x: np.ndarray, omega: float, t: np.ndarray) -> complex:
    """RMS phasor of a sampled waveform by a Fourier projection over whole periods.

    Parameters
    ----------
    x : ndarray
        Samples of the waveform.
    omega : float
        Angular frequency in rad/s.
    t : ndarray
        Sample instants in s, uniformly spaced and covering an integer number of periods
        (the last sample excluded).

    Returns
    -------
    complex
        ``X`` such that ``x(t) ~ sqrt(2) Re(X e^{j omega t})``.
    """
    x = np.asarray(x, dtype=float)
    t = np.asarray(t, dtype=float)
    if x.shape != t.shape:
        raise ValueError(f"x and t must have the same shape, got {x.shape} and {t.shape}")
    return complex(np.sqrt(2.0) * np.mean(x * np.exp(-1j * omega * t)))

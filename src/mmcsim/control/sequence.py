r"""Sequence extraction of a three-phase signal: DSOGI-QSG and sequence calculator.

Method
------
The phase samples are Clarke-transformed (amplitude invariant)

.. math:: x_{\alpha\beta} = \tfrac23 (x_a + a x_b + a^2 x_c), \qquad x_0 = \tfrac13(x_a+x_b+x_c),

and each of :math:`x_\alpha`, :math:`x_\beta`, :math:`x_0` goes through a second-order generalised
integrator quadrature-signal generator (SOGI-QSG)

.. math::
    \dot v' = k\omega\,(v - v') - \omega\, qv', \qquad \dot{qv'} = \omega\, v',

i.e. :math:`D(s) = v'/v = k\omega s/(s^2 + k\omega s + \omega^2)` and
:math:`Q(s) = qv'/v = k\omega^2/(s^2 + k\omega s + \omega^2)`. The state-space model is
discretised with the bilinear (trapezoidal) rule prewarped at :math:`\omega`,
:math:`s = c(z-1)/(z+1)`, :math:`c = \omega/\tan(\omega T_s/2)`:

.. math:: (cI - A)\,x[n] = (cI + A)\,x[n-1] + B\,(v[n] + v[n-1]),

which is A-stable (unconditionally stable, also at :math:`\omega T_s = 0.0314`) and, thanks to the
prewarping, gives exactly :math:`D = 1` and :math:`Q = -j` at :math:`\omega`: in steady state
:math:`v'` equals the input and :math:`qv'` is it delayed by a quarter period, sample by sample.
The positive/negative sequence calculator then forms

.. math::
    x^+_{\alpha\beta} = \tfrac12\big[(v'_\alpha - qv'_\beta) + j(qv'_\alpha + v'_\beta)\big],\quad
    x^-_{\alpha\beta} = \tfrac12\big[(v'_\alpha + qv'_\beta) + j(v'_\beta - qv'_\alpha)\big],

and the RMS phasors (paper convention) referred to the angle :math:`\theta` (the PLL angle) are

.. math::
    X^+ = x^+_{\alpha\beta} e^{-j\theta}/\sqrt2,\quad
    X^- = \overline{x^-_{\alpha\beta} e^{+j\theta}}/\sqrt2,\quad
    X^0 = (v'_0 + j\,qv'_0)\, e^{-j\theta}/\sqrt2 .

Dynamics: the SOGI poles are :math:`s = -k\omega/2 \pm j\omega\sqrt{1-k^2/4}`, so the envelope
time constant is :math:`\tau = 2/(k\omega)`: 4.5 ms for the default :math:`k = \sqrt2` at 50 Hz.
The measured 2 % settling time after a step to an unbalanced set is stated in docs/control.md.

Layouts
-------
``par`` (length :data:`SEQ_PAR_SIZE`): ``[T_s, omega, k, Phi00, Phi01, Phi10, Phi11, Gam0, Gam1]``
with :math:`\Phi = (cI-A)^{-1}(cI+A)`, :math:`\Gamma = (cI-A)^{-1}B`.

``state`` (length :data:`SEQ_STATE_SIZE`): three SOGIs (alpha, beta, zero), each
``[v', qv', v_prev]``, at offsets 0, 3, 6.

Phasor output ``out`` (length :data:`SEQ_OUT_SIZE`):
``[Re X+, Im X+, Re X-, Im X-, Re X0, Im X0]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SEQ_PAR_SIZE = 9
SEQ_STATE_SIZE = 9
SEQ_OUT_SIZE = 6
#: Default SOGI gain: k = sqrt(2) is the usual trade-off between speed (tau = 2/(k omega)) and the
#: selectivity against harmonics (Rodriguez et al., IEEE Trans. Ind. Electron. 2011).
SEQ_K_DEFAULT = math.sqrt(2.0)

_SQRT2 = math.sqrt(2.0)
_INV_SQRT2 = 1.0 / math.sqrt(2.0)
_INV_SQRT3 = 1.0 / math.sqrt(3.0)


@njit(cache=True, _nrt=False)
def seq_retune(par, omega):
    """Recompute the SOGI coefficients for a new centre frequency (usable inside the loop).

    Parameters
    ----------
    par : ndarray
        Extractor parameters (modified in place); ``par[0]`` (T_s) and ``par[2]`` (k) are kept.
    omega : float
        New centre angular frequency in rad/s (e.g. the PLL frequency).
    """
    T_s = par[0]
    k = par[2]
    c = omega / math.tan(0.5 * omega * T_s)
    # A = [[-k w, -w], [w, 0]];  M = cI - A = [[c + k w, w], [-w, c]]
    m00 = c + k * omega
    m01 = omega
    m10 = -omega
    m11 = c
    det = m00 * m11 - m01 * m10
    i00 = m11 / det
    i01 = -m01 / det
    i10 = -m10 / det
    i11 = m00 / det
    # N = cI + A = [[c - k w, -w], [w, c]]
    n00 = c - k * omega
    n01 = -omega
    n10 = omega
    n11 = c
    par[1] = omega
    par[3] = i00 * n00 + i01 * n10
    par[4] = i00 * n01 + i01 * n11
    par[5] = i10 * n00 + i11 * n10
    par[6] = i10 * n01 + i11 * n11
    # B = [k w, 0]
    par[7] = i00 * k * omega
    par[8] = i10 * k * omega


def seq_params(T_s: float, f: float = 50.0, k: float = SEQ_K_DEFAULT) -> np.ndarray:
    """Parameter array of the DSOGI sequence extractor.

    Parameters
    ----------
    T_s : float
        Sampling period in s.
    f : float
        Centre (fundamental) frequency in Hz.
    k : float
        SOGI damping gain; the envelope time constant is ``2 / (k * 2 pi f)``.

    Returns
    -------
    ndarray
        Parameter array of length :data:`SEQ_PAR_SIZE`.
    """
    if not (T_s > 0.0 and 0.0 < f < 0.5 / T_s and k > 0.0):
        raise ValueError("need T_s > 0, 0 < f < Nyquist and k > 0")
    par = np.zeros(SEQ_PAR_SIZE)
    par[0] = T_s
    par[2] = k
    seq_retune(par, 2.0 * math.pi * f)
    return par


def seq_state() -> np.ndarray:
    """Zero state of the sequence extractor."""
    return np.zeros(SEQ_STATE_SIZE)


@njit(cache=True, _nrt=False)
def _sogi_step(state, off, par, v):
    x0 = state[off]
    x1 = state[off + 1]
    u = v + state[off + 2]
    state[off] = par[3] * x0 + par[4] * x1 + par[7] * u
    state[off + 1] = par[5] * x0 + par[6] * x1 + par[8] * u
    state[off + 2] = v


@njit(cache=True, _nrt=False)
def _sogi_preset(state, off, p_re, p_im, theta):
    # steady state of an input sqrt2*Re{P e^{j theta}}: v' = input, qv' = sqrt2*Im{P e^{j theta}}
    c = math.cos(theta)
    s = math.sin(theta)
    v = _SQRT2 * (p_re * c - p_im * s)
    state[off] = v
    state[off + 1] = _SQRT2 * (p_re * s + p_im * c)
    state[off + 2] = v


@njit(cache=True, _nrt=False)
def seq_preset(state, par, xp_re, xp_im, xn_re, xn_im, x0_re, x0_im, theta):
    """Preset the extractor to the steady state of a given sinusoidal three-phase set.

    After the preset the extractor behaves as if the set
    ``x_k = sqrt2 Re{(X+ e^{j a_k} + X- e^{-j a_k} + X0) e^{j phi}}`` (``phi = omega t``, the
    extractor's centre frequency) had been applied forever, ``theta`` being ``phi`` at the last
    processed sample. The next call to :func:`seq_step` should receive the samples at
    ``phi = theta + omega T_s``.

    Parameters
    ----------
    state : ndarray
        Extractor state (modified in place).
    par : ndarray
        Extractor parameters (unused but kept for a uniform signature).
    xp_re, xp_im, xn_re, xn_im, x0_re, x0_im : float
        Real and imaginary parts of X+, X-, X0 (RMS).
    theta : float
        Angle of the last processed sample in rad.
    """
    # alpha phasor: X+ + X- ; beta phasor: -j (X+ - X-)
    _sogi_preset(state, 0, xp_re + xn_re, xp_im + xn_im, theta)
    _sogi_preset(state, 3, xp_im - xn_im, -(xp_re - xn_re), theta)
    _sogi_preset(state, 6, x0_re, x0_im, theta)


@njit(cache=True, _nrt=False)
def seq_step(state, par, xa, xb, xc):
    """Advance the extractor by one sample of the three phase quantities.

    Parameters
    ----------
    state : ndarray
        Extractor state (modified in place).
    par : ndarray
        Extractor parameters from :func:`seq_params`.
    xa, xb, xc : float
        Instantaneous phase values at this sample.
    """
    alpha = (2.0 * xa - xb - xc) / 3.0
    beta = (xb - xc) * _INV_SQRT3
    zero = (xa + xb + xc) / 3.0
    _sogi_step(state, 0, par, alpha)
    _sogi_step(state, 3, par, beta)
    _sogi_step(state, 6, par, zero)


@njit(cache=True, _nrt=False)
def seq_alphabeta(state, out):
    """Stationary-frame sequence signals from the extractor state.

    Parameters
    ----------
    state : ndarray
        Extractor state.
    out : ndarray
        Length >= 4, receives ``[alpha+, beta+, alpha-, beta-]`` (peak-value, stationary frame:
        ``x_ab+ = alpha+ + j beta+ = sqrt2 X+ e^{j omega t}`` in steady state).
    """
    va, qa, vb, qb = state[0], state[1], state[3], state[4]
    out[0] = 0.5 * (va - qb)
    out[1] = 0.5 * (qa + vb)
    out[2] = 0.5 * (va + qb)
    out[3] = 0.5 * (vb - qa)


@njit(cache=True, _nrt=False)
def seq_phasors(state, theta, out):
    """RMS sequence phasors referred to the angle ``theta``.

    Parameters
    ----------
    state : ndarray
        Extractor state (after :func:`seq_step` of the current sample).
    theta : float
        Reference angle of the current sample in rad (PLL angle; ``omega t`` in open loop).
    out : ndarray
        Length >= 6, receives ``[Re X+, Im X+, Re X-, Im X-, Re X0, Im X0]`` with
        ``X+ = x_ab+ e^{-j theta}/sqrt2``, ``X- = conj(x_ab- e^{j theta})/sqrt2``,
        ``X0 = (v'_0 + j qv'_0) e^{-j theta}/sqrt2``.
    """
    seq_phasors_cs(state, math.cos(theta), math.sin(theta), out)


@njit(cache=True, _nrt=False)
def seq_phasors_cs(state, cos_theta, sin_theta, out):
    """:func:`seq_phasors` with ``cos(theta)`` and ``sin(theta)`` given.

    For a caller that refers several signals to the same angle (the controller: grid voltage,
    grid current and differential voltage at each sample), which then computes them once.

    Parameters
    ----------
    state : ndarray
        Extractor state (after :func:`seq_step` of the current sample).
    cos_theta, sin_theta : float
        Cosine and sine of the reference angle.
    out : ndarray
        Length >= 6, as in :func:`seq_phasors`.
    """
    va, qa, vb, qb = state[0], state[1], state[3], state[4]
    ap = 0.5 * (va - qb)
    bp = 0.5 * (qa + vb)
    an = 0.5 * (va + qb)
    bn = 0.5 * (vb - qa)
    c = cos_theta * _INV_SQRT2
    s = sin_theta * _INV_SQRT2
    # X+ = (ap + j bp)(cos - j sin)/sqrt2
    out[0] = ap * c + bp * s
    out[1] = bp * c - ap * s
    # x_ab- e^{j theta} = (an + j bn)(cos + j sin); X- is its conjugate / sqrt2
    out[2] = an * c - bn * s
    out[3] = -(bn * c + an * s)
    v0, q0 = state[6], state[7]
    out[4] = v0 * c + q0 * s
    out[5] = q0 * c - v0 * s


@njit(cache=True, _nrt=False)
def seq_update(state, par, xa, xb, xc, theta, out):
    """:func:`seq_step` followed by :func:`seq_phasors` (one call per sample).

    Parameters
    ----------
    state : ndarray
        Extractor state (modified in place).
    par : ndarray
        Extractor parameters from :func:`seq_params`.
    xa, xb, xc : float
        Instantaneous phase values at this sample.
    theta : float
        Reference angle of this sample in rad (PLL angle).
    out : ndarray
        Length >= 6, receives the sequence phasors as in :func:`seq_phasors`.
    """
    seq_step(state, par, xa, xb, xc)
    seq_phasors(state, theta, out)

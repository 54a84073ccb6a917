r"""Gain design of the control loops from plant parameters (formulas in docs/control.md).

All functions are plain Python and run once before a simulation; they return gains for the
parameter constructors of :mod:`mmcsim.control.pi`, :mod:`mmcsim.control.pll` and
:mod:`mmcsim.control.resonant`.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

_TWO_PI = 2.0 * math.pi

#: Minimum phase margin accepted by :func:`design_current_pi` (degrees). 45 degrees keeps the
#: overshoot of the current step response below about 25 % with the delay modelled as dead time.
MIN_PHASE_MARGIN_DEG = 45.0


def design_current_pi(
    L: float, R: float, bandwidth_hz: float, T_s: float, delay_samples: float = 1.5
) -> tuple[float, float]:
    r"""PI gains of a current loop on an R-L plant by pole-zero cancellation.

    The plant is :math:`G(s) = 1/(R + sL)`. With :math:`C(s) = k_p + k_i/s`, choosing
    :math:`k_p = \alpha_c L` and :math:`k_i = \alpha_c R` cancels the plant pole
    :math:`-R/L`, so :math:`C G = \alpha_c/s` and the closed loop is first order,
    :math:`1/(1 + s/\alpha_c)`, with bandwidth (and crossover) :math:`\alpha_c` and time constant
    :math:`1/\alpha_c`.

    Delay limit: with the computation delay plus the zero-order hold modelled as a dead time
    :math:`T_d = d\,T_s` (:math:`d = 1.5` for one sample of computation delay and half a sample
    of ZOH), the loop :math:`\alpha_c e^{-sT_d}/s` has phase margin
    :math:`\pi/2 - \alpha_c T_d` and gain margin :math:`\pi/(2\alpha_c T_d)`. A phase margin of
    at least :data:`MIN_PHASE_MARGIN_DEG` requires :math:`\alpha_c \le \pi/(4 T_d)`, i.e.
    833 Hz at :math:`T_s = 100\,\mu s`; the recommended 150..300 Hz give 74..82 degrees.

    Parameters
    ----------
    L : float
        Loop inductance in H (e.g. the arm inductance for the additive current,
        :math:`L_s + L_a/2` for the grid current).
    R : float
        Loop resistance in ohm.
    bandwidth_hz : float
        Closed-loop bandwidth :math:`\alpha_c/(2\pi)` in Hz.
    T_s : float
        Sampling period in s.
    delay_samples : float
        Loop delay in samples used for the margin check.

    Returns
    -------
    (kp, ki) : tuple of float
        In V/A and V/(A s).

    Raises
    ------
    ValueError
        If the phase margin would fall below :data:`MIN_PHASE_MARGIN_DEG`.
    """
    a_c = _TWO_PI * bandwidth_hz
    pm = math.degrees(0.5 * math.pi - a_c * delay_samples * T_s)
    if pm < MIN_PHASE_MARGIN_DEG:
        raise ValueError(
            f"bandwidth {bandwidth_hz} Hz leaves a phase margin of {pm:.1f} deg "
            f"(< {MIN_PHASE_MARGIN_DEG} deg) with a delay of {delay_samples} samples"
        )
    return a_c * L, a_c * R


def design_pi_double_integrator(
    omega_n: float, zeta: float, gain: float = 1.0
) -> tuple[float, float]:
    r"""PI gains for an integrating plant :math:`\dot x = g\,u` with a prescribed 2nd-order loop.

    With :math:`u = k_p e + k_i\!\int e` the closed loop has the characteristic polynomial
    :math:`s^2 + g k_p s + g k_i`, so :math:`k_p = 2\zeta\omega_n/g` and
    :math:`k_i = \omega_n^2/g`. The reference-to-output transfer function
    :math:`(2\zeta\omega_n s + \omega_n^2)/(s^2 + 2\zeta\omega_n s + \omega_n^2)` has a zero, so its
    overshoot is larger than that of the standard second-order system (about 21 % at
    :math:`\zeta = 0.707`). 2 % settling time :math:`\approx 4/(\zeta\omega_n)` for
    :math:`\zeta < 1`.

    Parameters
    ----------
    omega_n : float
        Natural angular frequency in rad/s.
    zeta : float
        Damping ratio.
    gain : float
        Plant gain ``g``.

    Returns
    -------
    (kp, ki) : tuple of float
    """
    if not (omega_n > 0.0 and zeta > 0.0 and gain != 0.0):
        raise ValueError("need omega_n > 0, zeta > 0 and a nonzero plant gain")
    return 2.0 * zeta * omega_n / gain, omega_n * omega_n / gain


def design_pll_pi(f_n: float, zeta: float = 1.0 / math.sqrt(2.0)) -> tuple[float, float]:
    r"""PI gains of the SRF-PLL on the normalised q component.

    The error :math:`\varepsilon = \sin(\varphi^+ - \theta) \approx \varphi^+ - \theta` is
    independent of :math:`|U^+|`, and :math:`\dot\theta = \omega_0 + \mathrm{PI}(\varepsilon)`,
    so the linear loop is the integrating plant of :func:`design_pi_double_integrator` with unit
    gain: :math:`k_p = 2\zeta\omega_n` (rad/s per rad), :math:`k_i = \omega_n^2`.
    See :func:`pll_bandwidth_hz` for the -3 dB bandwidth and :func:`settling_time_2pct` for the
    settling time.

    Parameters
    ----------
    f_n : float
        Natural frequency :math:`\omega_n/(2\pi)` in Hz (e.g. 10..20 Hz).
    zeta : float
        Damping ratio (default :math:`1/\sqrt2`).

    Returns
    -------
    (kp, ki) : tuple of float
    """
    return design_pi_double_integrator(_TWO_PI * f_n, zeta)


def pll_bandwidth_hz(f_n: float, zeta: float) -> float:
    r"""-3 dB bandwidth of the PLL (or any PI-on-integrator) closed loop.

    The closed loop is :math:`(2\zeta\omega_n s + \omega_n^2)/(s^2 + 2\zeta\omega_n s + \omega_n^2)`

    .. math:: \omega_{3dB} = \omega_n\sqrt{1 + 2\zeta^2 + \sqrt{(1 + 2\zeta^2)^2 + 1}} .

    Parameters
    ----------
    f_n : float
        Natural frequency in Hz.
    zeta : float
        Damping ratio.

    Returns
    -------
    float
        Bandwidth in Hz (2.06 f_n at zeta = 0.707).
    """
    b = 1.0 + 2.0 * zeta * zeta
    return f_n * math.sqrt(b + math.sqrt(b * b + 1.0))


def settling_time_2pct(omega_n: float, zeta: float) -> float:
    r"""Envelope estimate of the 2 % settling time of a 2nd-order loop, :math:`4/(\zeta\omega_n)`.

    Valid for :math:`\zeta < 1` (for :math:`\zeta \ge 1` it is a rough lower bound).

    Parameters
    ----------
    omega_n : float
        Natural angular frequency in rad/s.
    zeta : float
        Damping ratio.

    Returns
    -------
    float
        Time in s.
    """
    return -math.log(0.02) / (zeta * omega_n)


def design_energy_pi(
    f_n: float, zeta: float = 1.0 / math.sqrt(2.0), gain: float = 1.0, f1: float = 50.0
) -> tuple[float, float]:
    r"""PI gains of an energy loop, plant :math:`dE/dt = g\,P`.

    :math:`k_p = 2\zeta\omega_n/g` (1/s), :math:`k_i = \omega_n^2/g` (1/s^2) with
    :math:`\omega_n = 2\pi f_n`; ``g = 1`` for the total energy driven by the total power
    reference, and the appropriate factor when the regulated quantity is a difference (for
    example :math:`E_u - E_l` changes at :math:`2 P_{u\to l}` if :math:`P_{u\to l}` leaves the
    upper arm and enters the lower one). :math:`f_n` must stay well below the notch frequencies
    (the loop is fed with 50 Hz/100 Hz notch-filtered energies): recommended 5..10 Hz, and
    ``f_n <= f1/5`` is enforced so the notch phase lag at :math:`\omega_n` stays small.

    Parameters
    ----------
    f_n : float
        Natural frequency in Hz.
    zeta : float
        Damping ratio.
    gain : float
        Plant gain ``g``.
    f1 : float
        Fundamental frequency in Hz.

    Returns
    -------
    (kp, ki) : tuple of float
    """
    if f_n > f1 / 5.0:
        raise ValueError(f"energy loop natural frequency {f_n} Hz too close to the notches")
    return design_pi_double_integrator(_TWO_PI * f_n, zeta, gain)


def rl_effective_plant(
    L: float,
    R: float,
    kp: float,
    ki: float,
    T_s: float,
    f: float | np.ndarray,
    delay_samples: int = 1,
) -> complex | np.ndarray:
    r"""Plant seen by a resonant term in parallel with the PI of an R-L current loop.

    Discrete models: ZOH-exact R-L plant :math:`G(z) = b/(z - a)`, :math:`a = e^{-R T_s/L}`,
    :math:`b = (1-a)/R`; ``delay_samples`` samples of computation delay :math:`z^{-d}`; PI
    :math:`C(z) = k_p + k_i T_s/(z-1)` (:mod:`mmcsim.control.pi`). The resonant term sees
    :math:`P_{eff} = G z^{-d}/(1 + C G z^{-d})` (the error to a resonant output, closed through
    the PI loop).

    Parameters
    ----------
    L, R : float
        Plant inductance (H) and resistance (ohm).
    kp, ki : float
        PI gains.
    T_s : float
        Sampling period in s.
    f : float or ndarray
        Frequency in Hz.
    delay_samples : int
        Computation delay in samples.

    Returns
    -------
    complex or ndarray of complex
        :math:`P_{eff}(e^{j 2\pi f T_s})` in A/V.
    """
    a = math.exp(-R * T_s / L)
    b = (1.0 - a) / R
    z = np.exp(1j * _TWO_PI * np.asarray(f, dtype=float) * T_s)
    G = b / (z - a) * z ** (-delay_samples)
    C = kp + ki * T_s / (z - 1.0)
    out = G / (1.0 + C * G)
    return complex(out) if np.ndim(out) == 0 else out


def design_resonant_rl(
    L: float,
    R: float,
    kp: float,
    ki: float,
    T_s: float,
    f: float,
    tau_r: float,
    delay_samples: int = 1,
) -> tuple[float, float]:
    r"""Gain and phase lead of a resonant term added to an R-L current PI loop.

    Near its resonance :math:`\omega` the term behaves as :math:`(k_r e^{j\varphi}/2)/(s - j\omega)`
    (the residue matched by :func:`mmcsim.control.resonant.res_params`). Closing it over the plant
    it sees, :math:`P_{eff}(j\omega)` (:func:`rl_effective_plant`), the complex envelope of the
    error at :math:`\omega` obeys :math:`\dot E = -(k_r/2) e^{j\varphi} P_{eff} E`. Hence

    - phase lead :math:`\varphi = -\arg P_{eff}(j\omega)` (compensates the plant, the PI loop
      and the computation delay, making the envelope decay non-oscillatory), and
    - :math:`k_r = 2/(\tau_r |P_{eff}(j\omega)|)` for an envelope time constant :math:`\tau_r`.

    Choose :math:`\tau_r` several times the PI loop's time constant :math:`1/\alpha_c`, so the
    resonant terms stay a narrow-band correction and do not erode the margins (e.g. 10..20 ms).

    Parameters
    ----------
    L, R : float
        Plant inductance (H) and resistance (ohm).
    kp, ki : float
        PI gains of the loop.
    T_s : float
        Sampling period in s.
    f : float
        Resonant frequency in Hz (e.g. 50 or 100).
    tau_r : float
        Envelope time constant of the error at ``f`` in s.
    delay_samples : int
        Computation delay in samples.

    Returns
    -------
    (k_r, phi) : tuple of float
        Resonant gain (V/(A s)) and phase lead (rad).
    """
    P = rl_effective_plant(L, R, kp, ki, T_s, f, delay_samples)
    return 2.0 / (tau_r * abs(P)), -cmath.phase(P)

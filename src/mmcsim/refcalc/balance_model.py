r"""Periodic steady state of a half-bridge MMC during a sag: the model behind the balance bound.

The converter is described over one fundamental period (:math:`\theta = \omega t`) by the
degrees of freedom a half-bridge MMC has once the grid current is fixed (``docs/theory.md``,
"The physical balance bound"). Per phase k and arm s (+1 upper, -1 lower), RMS phasors:

.. math::

    i(\theta) &= I_{dc}^k + \sqrt2\,\mathrm{Re}\{(s I_s^k/2 + I^k) e^{j\theta}\}
                 + \sqrt2\,\mathrm{Re}\{J^k e^{2j\theta}\} \\
    u(\theta) &= U_{dc}/2 - R I_{dc}^k - s U_0
                 - \sqrt2\,\mathrm{Re}\{(s(U_d^k + U_z) + Z I^k) e^{j\theta}\}
                 - \sqrt2\,\mathrm{Re}\{Z_2 J^k e^{2j\theta}\}

with the grid-side quantities fixed (differential voltage :math:`U_d^k`, grid current
:math:`I_s^k`) and the unknowns: the AC additive currents :math:`I^k` (positive and negative
sequence, :math:`\sum_k I^k = 0`), the DC additive currents :math:`I_{dc}^k`,
:math:`U_0 = U_{diff}^{0DC}`, the fundamental zero-sequence differential voltage :math:`U_z`
(isolated neutral) and the second-harmonic additive currents :math:`J^k`
(:math:`\sum_k J^k = 0`). :math:`Z = R + j\omega L` and :math:`Z_2 = R + 2j\omega L` are the arm
impedance at the fundamental and at twice it (the additive loop
:math:`L\,di_{sum}/dt = (U_{dc} - u_{sum})/2 - R\,i_{sum}`). The arm's capacitor energy is
:math:`E(\theta) = E_{ref} + \tilde E(\theta)`, :math:`\tilde E` the zero-mean integral of
:math:`(u i - \overline{u i})/\omega`, and its capacitor voltage sum
:math:`v = \sqrt{2E/C_{arm}}` (arm-averaged, exact square root).

Everything is a function of one real state vector ``z`` (scaled, ``z[0] = 1``; layout
:data:`Z_U0` ...): the arm voltage and current are linear in ``z``, the arm powers and energies
quadratic. :class:`BalanceModel` holds those linear and quadratic forms sampled at ``n_theta``
instants (the energy by an exact spectral integration of the sampled trigonometric
polynomials); :func:`steady_state_waveforms` evaluates the same physics independently from the
physical phasors of a state on a fine time grid (used to certify states and by the tests).

The limits are those of the controller's AC additive current limiter
(:func:`mmcsim.refcalc.limiter.headroom_params`, built by the controller from
``ControlConfig``): arm RMS current rating and peak current, arm voltage inside
:math:`[m_v, v - m_v]` at every instant, arm energy inside :math:`[E_{lo}, E_{hi}]` at every
instant. Here each constraint is imposed with the state's own direction and waveform, where the
limiter bounds it for the worst direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mmcsim.refcalc import limiter as _lim
from mmcsim.refcalc.sequences import abc_to_seq

#: Index of the constant 1 in the state vector.
Z_ONE = 0
#: Index of U_diff^0DC / V_b.
Z_U0 = 1
#: Indices of Re U_z, Im U_z (over V_b).
Z_UZ = (2, 3)
#: Indices of Re I^a, Im I^a, Re I^b, Im I^b (over I_b); I^c = -I^a - I^b.
Z_I = (4, 5, 6, 7)
#: Indices of the DC additive currents I_dc^a, I_dc^b, I_dc^c (over I_b).
Z_D = (8, 9, 10)
#: Indices of Re J^a, Im J^a, Re J^b, Im J^b (second harmonic, over I_b); J^c = -J^a - J^b.
Z_J = (11, 12, 13, 14)
#: Length of the state vector.
N_STATE = 15

#: Degrees of freedom by name and their state indices.
DOF_INDEX = {"I": Z_I, "Idc": Z_D, "U0": (Z_U0,), "Uz": Z_UZ, "I2": Z_J}
#: Every degree of freedom of the model (the physical bound).
DOF_ALL = ("I", "Idc", "U0", "Uz", "I2")
#: The degrees of freedom Methods 0-5 use: fundamental AC additive currents (both sequences),
#: DC additive currents, U_diff^0DC.
DOF_METHODS = ("I", "Idc", "U0")
#: Only the DC additive currents (the converter with its vertical loops off).
DOF_NONE = ("Idc",)

#: Arms in the order of the coefficient arrays: upper a, b, c, then lower a, b, c.
ARM_SIGN = (1.0, 1.0, 1.0, -1.0, -1.0, -1.0)
ARM_PHASE = (0, 1, 2, 0, 1, 2)

_SQ2 = math.sqrt(2.0)
_EA = np.exp(1j * np.array([0.0, -2.0 * math.pi / 3.0, 2.0 * math.pi / 3.0]))


@dataclass(frozen=True)
class ArmLimits:
    """Arm ratings and the converter constants the bound needs (SI units).

    Attributes
    ----------
    U_dc : float
        DC voltage (V).
    C_arm : float
        Arm capacitance C_SM/N (F).
    omega : float
        Angular frequency (rad/s).
    Z_arm : complex
        Arm impedance R + j omega L at the fundamental (ohm).
    I_rms : float
        Arm RMS current rating (A).
    i_peak : float
        Arm peak current allowed (A).
    E_lo, E_hi : float
        Arm energy band at every instant (J).
    margin_v : float
        Arm voltage margin at both ends of [0, v] (V).
    E_ref : float
        Mean arm energy (J): the energy reference the controller regulates every arm to.
    """

    U_dc: float
    C_arm: float
    omega: float
    Z_arm: complex
    I_rms: float
    i_peak: float
    E_lo: float
    E_hi: float
    margin_v: float
    E_ref: float

    @classmethod
    def from_headroom_params(cls, par: np.ndarray) -> ArmLimits:
        """The limits of the AC additive current limiter (its parameter vector).

        Parameters
        ----------
        par : ndarray
            :func:`mmcsim.refcalc.limiter.headroom_params` (the controller's ``lim_par``).

        Returns
        -------
        ArmLimits

        Raises
        ------
        ValueError
            If a value is not finite, a rating is not positive or the energy band does not
            contain the reference.
        """
        p = np.asarray(par, dtype=float)
        if p.shape != (_lim.LIM_PAR_SIZE,) or not np.all(np.isfinite(p)):
            raise ValueError(f"parameter 'par' = {par!r} is not allowed: must be the "
                             f"{_lim.LIM_PAR_SIZE} finite numbers of headroom_params")
        lim = cls(U_dc=p[_lim.LP_UDC], C_arm=p[_lim.LP_CARM], omega=p[_lim.LP_OMEGA],
                  Z_arm=complex(p[_lim.LP_Z_RE], p[_lim.LP_Z_IM]), I_rms=p[_lim.LP_I_RMS],
                  i_peak=p[_lim.LP_I_PK], E_lo=p[_lim.LP_E_LO], E_hi=p[_lim.LP_E_HI],
                  margin_v=p[_lim.LP_MV], E_ref=p[_lim.LP_E_REF])
        for name in ("U_dc", "C_arm", "omega", "I_rms", "i_peak", "E_ref"):
            if not getattr(lim, name) > 0:
                raise ValueError(f"parameter '{name}' = {getattr(lim, name)!r} is not allowed: "
                                 "must be > 0")
        if not 0 <= lim.E_lo < lim.E_ref < lim.E_hi:
            raise ValueError(f"energy band [{lim.E_lo!r}, {lim.E_hi!r}] J is not allowed: must "
                             f"contain the reference E_ref = {lim.E_ref!r} J")
        if not lim.margin_v >= 0:
            raise ValueError(f"parameter 'margin_v' = {lim.margin_v!r} is not allowed: must "
                             "be >= 0")
        return lim

    @property
    def V_b(self) -> float:
        """Voltage scale U_dc/2 (V)."""
        return 0.5 * self.U_dc

    @property
    def I_b(self) -> float:
        """Current scale: the arm RMS rating (A)."""
        return self.I_rms

    @property
    def S_b(self) -> float:
        """Power scale V_b I_b (W)."""
        return self.V_b * self.I_b

    @property
    def E_b(self) -> float:
        """Energy scale S_b/omega (J)."""
        return self.S_b / self.omega


@dataclass(frozen=True)
class SteadyState:
    """One periodic steady state in physical units (SI, RMS phasors, frame of the inputs).

    Attributes
    ----------
    U0 : float
        U_diff^0DC (V).
    U_z : complex
        Fundamental zero-sequence differential voltage (V).
    I_pos, I_neg : complex
        AC additive current, positive and negative sequence (A).
    I_dc : ndarray, shape (3,)
        DC additive currents (A).
    J : ndarray of complex, shape (3,)
        Second-harmonic additive current phasors of phases a, b, c (A, sum zero).
    """

    U0: float
    U_z: complex
    I_pos: complex
    I_neg: complex
    I_dc: np.ndarray
    J: np.ndarray

    def to_dict(self) -> dict:
        """Plain description (complex numbers as [re, im])."""
        def c(x):
            return [float(np.real(x)), float(np.imag(x))]
        return {"U0": float(self.U0), "U_z": c(self.U_z), "I_pos": c(self.I_pos),
                "I_neg": c(self.I_neg), "I_dc": [float(v) for v in self.I_dc],
                "J": [c(v) for v in self.J]}


def state_from_z(z: np.ndarray, limits: ArmLimits) -> SteadyState:
    """Physical steady state of a scaled state vector.

    Parameters
    ----------
    z : ndarray, shape (N_STATE,)
        Scaled state (``z[0] = 1``).
    limits : ArmLimits
        Gives the scales.

    Returns
    -------
    SteadyState
    """
    z = np.asarray(z, dtype=float)
    Vb, Ib = limits.V_b, limits.I_b
    Ia, Ib_ = complex(z[4], z[5]) * Ib, complex(z[6], z[7]) * Ib
    ip, ineg, _ = abc_to_seq(Ia, Ib_, -Ia - Ib_)
    Ja, Jb = complex(z[11], z[12]) * Ib, complex(z[13], z[14]) * Ib
    return SteadyState(U0=float(z[1] * Vb), U_z=complex(z[2], z[3]) * Vb, I_pos=complex(ip),
                       I_neg=complex(ineg), I_dc=np.array(z[8:11]) * Ib,
                       J=np.array([Ja, Jb, -Ja - Jb]))


def z_from_state(state: SteadyState, limits: ArmLimits) -> np.ndarray:
    """Scaled state vector of a physical steady state (inverse of :func:`state_from_z`).

    Parameters
    ----------
    state : SteadyState
        The state (``J`` must sum to zero; only ``J[0]`` and ``J[1]`` are read).
    limits : ArmLimits
        Gives the scales.

    Returns
    -------
    ndarray, shape (N_STATE,)
    """
    Vb, Ib = limits.V_b, limits.I_b
    z = np.zeros(N_STATE)
    z[0] = 1.0
    z[1] = state.U0 / Vb
    z[2], z[3] = state.U_z.real / Vb, state.U_z.imag / Vb
    ia = (state.I_pos + state.I_neg) / Ib
    ib = (state.I_pos * _EA[1] + state.I_neg * np.conj(_EA[1])) / Ib
    z[4:8] = ia.real, ia.imag, ib.real, ib.imag
    z[8:11] = np.asarray(state.I_dc, dtype=float) / Ib
    z[11:15] = (state.J[0].real / Ib, state.J[0].imag / Ib, state.J[1].real / Ib,
                state.J[1].imag / Ib)
    return z


def _sym(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Symmetric outer product (a b^T + b a^T)/2 over the last axis."""
    return 0.5 * (a[..., :, None] * b[..., None, :] + b[..., :, None] * a[..., None, :])


class BalanceModel:
    """The linear and quadratic forms of the steady state, sampled at ``n_theta`` instants.

    Parameters
    ----------
    Ud_p, Ud_n : complex
        Differential voltage sequence phasors (RMS, V), one frame with the currents.
    Is_p, Is_n : complex
        Grid current sequence phasors (RMS, A).
    limits : ArmLimits
        Ratings and constants.
    n_theta : int
        Instants per period (>= 12; the powers are trigonometric polynomials of degree 4, so
        their means and integrals are exact for ``n_theta`` > 8).

    Attributes
    ----------
    A, B : ndarray, shape (6, n_theta, N_STATE)
        Arm voltage over V_b and arm current over I_b: ``u = A[q] @ z``, ``i = B[q] @ z``.
    ME : ndarray, shape (6, n_theta, N_STATE, N_STATE)
        Energy deviation over E_b: ``E - E_ref = z @ ME[q, t] @ z``.
    MB : ndarray, shape (6, N_STATE, N_STATE)
        Mean arm power over S_b: ``z @ MB[q] @ z``.
    RMS : ndarray, shape (6, 5, N_STATE)
        ``|RMS[q] @ z|`` is the arm RMS current over I_b.
    """

    def __init__(self, Ud_p: complex, Ud_n: complex, Is_p: complex, Is_n: complex,
                 limits: ArmLimits, n_theta: int = 48) -> None:
        if not (isinstance(n_theta, int) and n_theta >= 12):
            raise ValueError(f"parameter 'n_theta' = {n_theta!r} is not allowed: must be an "
                             "integer >= 12")
        self.limits = limits
        self.n_theta = n_theta
        self.Ud = np.array([Ud_p * _EA[k] + Ud_n * np.conj(_EA[k]) for k in range(3)])
        self.Is = np.array([Is_p * _EA[k] + Is_n * np.conj(_EA[k]) for k in range(3)])
        lim = limits
        Vb, Ib = lim.V_b, lim.I_b
        Z = complex(lim.Z_arm)
        Z2 = complex(Z.real, 2.0 * Z.imag)
        n = N_STATE
        th = 2.0 * math.pi * np.arange(n_theta) / n_theta
        self.theta = th
        e1 = np.exp(1j * th)[:, None]
        e2 = np.exp(2j * th)[:, None]
        gI = np.zeros((3, n), complex)
        gJ = np.zeros((3, n), complex)
        gI[0, 4], gI[0, 5], gI[1, 6], gI[1, 7] = 1.0, 1j, 1.0, 1j
        gI[2] = -gI[0] - gI[1]
        gJ[0, 11], gJ[0, 12], gJ[1, 13], gJ[1, 14] = 1.0, 1j, 1.0, 1j
        gJ[2] = -gJ[0] - gJ[1]
        gUz = np.zeros(n, complex)
        gUz[2], gUz[3] = 1.0, 1j
        harm = np.fft.fftfreq(n_theta, 1.0 / n_theta)
        self.A = np.zeros((6, n_theta, n))
        self.B = np.zeros((6, n_theta, n))
        self.ME = np.zeros((6, n_theta, n, n))
        self.MB = np.zeros((6, n, n))
        self.RMS = np.zeros((6, 5, n))
        for q in range(6):
            k, s = ARM_PHASE[q], ARM_SIGN[q]
            u0 = np.zeros(n)
            u0[0], u0[1], u0[8 + k] = 1.0, -s, -Z.real * Ib / Vb
            u1 = s * gUz + (Z * Ib / Vb) * gI[k]
            u1[0] += s * self.Ud[k] / Vb
            u2 = (Z2 * Ib / Vb) * gJ[k]
            a = u0[None, :] - _SQ2 * np.real(u1[None, :] * e1) - _SQ2 * np.real(u2[None, :] * e2)
            i0 = np.zeros(n)
            i0[8 + k] = 1.0
            i1 = gI[k].copy()
            i1[0] += 0.5 * s * self.Is[k] / Ib
            b = i0[None, :] + _SQ2 * np.real(i1[None, :] * e1) + _SQ2 * np.real(gJ[k][None, :] * e2)
            Mp = _sym(a, b)  # instantaneous power over S_b
            F = np.fft.fft(Mp, axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                F = np.where(harm[:, None, None] == 0, 0.0, F / (1j * harm[:, None, None]))
            self.A[q], self.B[q] = a, b
            self.ME[q] = np.real(np.fft.ifft(F, axis=0))
            self.MB[q] = Mp.mean(axis=0)
            self.RMS[q, 0, 8 + k] = 1.0
            self.RMS[q, 1], self.RMS[q, 2] = np.real(i1), np.imag(i1)
            self.RMS[q, 3], self.RMS[q, 4] = np.real(gJ[k]), np.imag(gJ[k])
        # vertical (upper - lower) and leg (upper + lower) mean powers over S_b
        self.PV = np.array([self.MB[k] - self.MB[k + 3] for k in range(3)])
        self.PL = np.array([self.MB[k] + self.MB[k + 3] for k in range(3)])
        # constants of the constraints (scaled)
        self.m_v = lim.margin_v / Vb
        self.i_pk = lim.i_peak / Ib
        self.e_ref = 2.0 * lim.E_ref / (lim.C_arm * Vb * Vb)  # (v / V_b)^2 at E_ref
        self.kappa = 2.0 * lim.E_b / (lim.C_arm * Vb * Vb)  # d(v/V_b)^2 per E_b
        self.E_lo = (lim.E_lo - lim.E_ref) / lim.E_b
        self.E_hi = (lim.E_hi - lim.E_ref) / lim.E_b
        self.E_scale = lim.E_ref / lim.E_b  # slack unit of the energy constraints

    # ---------------------------------------------------------------- evaluation
    def powers(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vertical (upper minus lower) and leg (upper plus lower) mean powers (W).

        Parameters
        ----------
        z : ndarray, shape (N_STATE,)

        Returns
        -------
        (P_v, P_leg) : tuple of ndarray, shape (3,)
        """
        Sb = self.limits.S_b
        return (np.einsum("kij,i,j->k", self.PV, z, z) * Sb,
                np.einsum("kij,i,j->k", self.PL, z, z) * Sb)

    def slacks(self, z: np.ndarray) -> np.ndarray:
        """Normalised slack of every constraint at the sampled instants (>= 0: satisfied).

        Order: bottom voltage (6 x n), top voltage (6 x n), peak current (6 x n), energy
        high (6 x n), energy low (6 x n), RMS (6). Units: voltage over V_b, current over I_b,
        energy over E_ref.

        Parameters
        ----------
        z : ndarray, shape (N_STATE,)

        Returns
        -------
        ndarray
        """
        return self.slacks_and_jac(z)[0]

    def rows_slacks_and_jac(self, z: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray,
                                                                             np.ndarray]:
        """:meth:`slacks_and_jac` of the rows ``rows`` only (same values, less work).

        Parameters
        ----------
        z : ndarray, shape (N_STATE,)
        rows : ndarray of int
            Row indices of :meth:`slacks`.

        Returns
        -------
        (g, G) : ndarray of shape (len(rows),) and (len(rows), N_STATE)
        """
        rows = np.asarray(rows, dtype=int)
        nb = 6 * self.n_theta
        kind = np.minimum(rows // nb, 5)
        pos = np.where(kind < 5, rows % nb, rows - 5 * nb)
        g = np.empty(rows.size)
        G = np.empty((rows.size, N_STATE))
        A = self.A.reshape(nb, N_STATE)
        B = self.B.reshape(nb, N_STATE)
        ME = self.ME.reshape(nb, N_STATE, N_STATE)
        sel = kind == 0
        if sel.any():
            a = A[pos[sel]]
            g[sel] = a @ z - self.m_v
            G[sel] = a
        sel = kind == 2
        if sel.any():
            b = B[pos[sel]]
            i = b @ z
            sgn = np.where(i >= 0.0, 1.0, -1.0)
            g[sel] = self.i_pk - np.abs(i)
            G[sel] = -sgn[:, None] * b
        sel = np.isin(kind, (1, 3, 4))
        if sel.any():
            p = pos[sel]
            MEz = ME[p] @ z
            E = MEz @ z
            k = kind[sel]
            gg = np.empty(p.size)
            GG = np.empty((p.size, N_STATE))
            t = k == 1
            if t.any():
                e = self.e_ref + self.kappa * E[t]
                root = np.sqrt(np.maximum(e, 1e-12))
                a = A[p[t]]
                gg[t] = root - a @ z - self.m_v
                GG[t] = (self.kappa / root)[:, None] * MEz[t] - a
            t = k == 3
            gg[t] = (self.E_hi - E[t]) / self.E_scale
            GG[t] = -2.0 * MEz[t] / self.E_scale
            t = k == 4
            gg[t] = (E[t] - self.E_lo) / self.E_scale
            GG[t] = 2.0 * MEz[t] / self.E_scale
            g[sel] = gg
            G[sel] = GG
        sel = kind == 5
        if sel.any():
            q = pos[sel]
            r = np.einsum("qaj,j->qa", self.RMS[q], z)
            g[sel] = 1.0 - np.sum(r * r, axis=1)
            G[sel] = -2.0 * np.einsum("qa,qaj->qj", r, self.RMS[q])
        return g, G

    def slacks_and_jac(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`slacks` and their gradients with respect to ``z``.

        Parameters
        ----------
        z : ndarray, shape (N_STATE,)

        Returns
        -------
        (g, G) : ndarray of shape (m,) and (m, N_STATE)
        """
        u = self.A @ z  # (6, n)
        i = self.B @ z
        MEz = self.ME @ z  # (6, n, N)
        E = MEz @ z
        e = self.e_ref + self.kappa * E
        root = np.sqrt(np.maximum(e, 1e-12))
        g_bot = u - self.m_v
        G_bot = self.A
        g_top = root - u - self.m_v
        G_top = (self.kappa / root)[..., None] * MEz - self.A
        sgn = np.where(i >= 0.0, 1.0, -1.0)
        g_pk = self.i_pk - np.abs(i)
        G_pk = -sgn[..., None] * self.B
        g_ehi = (self.E_hi - E) / self.E_scale
        G_ehi = -2.0 * MEz / self.E_scale
        g_elo = (E - self.E_lo) / self.E_scale
        G_elo = 2.0 * MEz / self.E_scale
        r = self.RMS @ z  # (6, 5)
        g_rms = 1.0 - np.sum(r * r, axis=1)
        G_rms = -2.0 * np.einsum("qa,qaj->qj", r, self.RMS)
        N = N_STATE
        g = np.concatenate([g_bot.ravel(), g_top.ravel(), g_pk.ravel(), g_ehi.ravel(),
                            g_elo.ravel(), g_rms])
        G = np.concatenate([G_bot.reshape(-1, N), G_top.reshape(-1, N), G_pk.reshape(-1, N),
                            G_ehi.reshape(-1, N), G_elo.reshape(-1, N), G_rms])
        return g, G


# -------------------------------------------------------------------- independent check
def steady_state_waveforms(state: SteadyState, Ud_p: complex, Ud_n: complex, Is_p: complex,
                           Is_n: complex, limits: ArmLimits, n: int = 4096) -> dict:
    """Arm waveforms, energies and limit slacks of a steady state, on a fine time grid.

    Independent of :class:`BalanceModel`: built from the physical phasors of each arm, the
    energy integrated from the sampled power by the trapezoidal rule (mean removed), the
    capacitor voltage from the exact square root.

    Parameters
    ----------
    state : SteadyState
        The state.
    Ud_p, Ud_n, Is_p, Is_n : complex
        Differential voltage and grid current sequence phasors (RMS, SI).
    limits : ArmLimits
        Ratings.
    n : int
        Samples per period.

    Returns
    -------
    dict
        ``u``, ``i``, ``E``, ``v`` (6 x n, arms upper a, b, c, lower a, b, c), ``p_mean`` (6,
        W), ``P_v``, ``P_leg`` (3,, W), ``rms`` (6,, A), and the smallest slacks in physical
        units: ``bottom_V``, ``top_V`` (V), ``peak_A``, ``rms_A`` (A), ``E_low_J``,
        ``E_high_J`` (J).
    """
    lim = limits
    th = 2.0 * math.pi * np.arange(n) / n
    Z = complex(lim.Z_arm)
    Z2 = complex(Z.real, 2.0 * Z.imag)
    ej, e2j = np.exp(1j * th), np.exp(2j * th)
    Ipk = [state.I_pos * _EA[k] + state.I_neg * np.conj(_EA[k]) for k in range(3)]
    u = np.empty((6, n))
    i = np.empty((6, n))
    for q in range(6):
        k, s = ARM_PHASE[q], ARM_SIGN[q]
        Ud = Ud_p * _EA[k] + Ud_n * np.conj(_EA[k])
        Is = Is_p * _EA[k] + Is_n * np.conj(_EA[k])
        idc = float(state.I_dc[k])
        i[q] = (idc + _SQ2 * np.real((0.5 * s * Is + Ipk[k]) * ej)
                + _SQ2 * np.real(state.J[k] * e2j))
        u[q] = (0.5 * lim.U_dc - Z.real * idc - s * state.U0
                - _SQ2 * np.real((s * (Ud + state.U_z) + Z * Ipk[k]) * ej)
                - _SQ2 * np.real(Z2 * state.J[k] * e2j))
    p = u * i
    p_mean = p.mean(axis=1)
    dt = 2.0 * math.pi / (lim.omega * n)
    pc = np.concatenate([p - p_mean[:, None], (p[:, :1] - p_mean[:, None])], axis=1)
    cum = np.concatenate([np.zeros((6, 1)), np.cumsum(0.5 * (pc[:, 1:] + pc[:, :-1]) * dt,
                                                      axis=1)], axis=1)[:, :n]
    E = lim.E_ref + cum - cum.mean(axis=1)[:, None]
    v = np.sqrt(np.maximum(2.0 * E / lim.C_arm, 0.0))
    rms = np.sqrt(np.mean(i * i, axis=1))
    return {
        "u": u, "i": i, "E": E, "v": v, "p_mean": p_mean,
        "P_v": p_mean[:3] - p_mean[3:], "P_leg": p_mean[:3] + p_mean[3:], "rms": rms,
        "bottom_V": float(np.min(u) - lim.margin_v),
        "top_V": float(np.min(v - u) - lim.margin_v),
        "peak_A": float(lim.i_peak - np.max(np.abs(i))),
        "rms_A": float(lim.I_rms - np.max(rms)),
        "E_low_J": float(np.min(E) - lim.E_lo),
        "E_high_J": float(lim.E_hi - np.max(E)),
    }

r"""Voltage-sag definitions: Bollen types A-G, sequence-phasor sags and internal singular sags.

All voltages are per unit of the rated phase-to-neutral RMS voltage, with the pre-fault
voltage :math:`1\angle 0` on phase a. Phasors follow the paper's convention
(:mod:`mmcsim.refcalc.sequences`): :math:`x_k(t) = \sqrt2\,\mathrm{Re}\{(X^+ e^{j\alpha_k} +
X^- e^{-j\alpha_k} + X^0) e^{j\omega t}\}` with :math:`\alpha_a = 0`,
:math:`\alpha_b = -2\pi/3`, :math:`\alpha_c = +2\pi/3`.

The single source of the Bollen sags is the table of phase voltages in
:func:`bollen_phase_voltages` (``background.md`` section 6); every sequence component is
computed from it with :func:`~mmcsim.refcalc.sequences.abc_to_seq`.

Every sag object exposes the same interface:

- ``t_start``, ``t_clear`` -- fault inception and clearance in s;
- ``sequence_pu()`` -- ``(U+, U-, U0)`` of the grid voltage during the fault, complex pu;
- ``phase_voltages_pu()`` -- ``(U_a, U_b, U_c)`` during the fault, complex pu;
- ``frt_current_pu()`` -- the prescribed positive-sequence converter current ``I_s+`` (complex
  pu, frame of the phasors above) during the fault, or ``None`` when the controller keeps its
  normal P/Q references.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

from mmcsim._text import shown
from mmcsim.faults import _validate as _v
from mmcsim.refcalc.sequences import abc_to_seq, seq_to_abc

__all__ = [
    "PAPER_T_START",
    "PAPER_T_CLEAR",
    "SAG_TYPES",
    "SINGULAR_TYPES",
    "Z_S_PU",
    "Z_ARM_PU",
    "Z_EQ_PU",
    "INTERNAL_FACTOR_PU",
    "Sag",
    "BalancedPreFault",
    "BollenSag",
    "SequenceSag",
    "InternalSingularSag",
    "bollen_phase_voltages",
    "phase_rotation",
    "ac_grid_singular",
    "internal_singular",
    "ac_singular_c",
    "ac_singular_d",
    "ac_singular_e",
    "ac_singular_f",
    "ac_singular_g",
    "internal_singular_c",
    "internal_singular_d",
    "internal_singular_e",
    "internal_singular_f",
    "internal_singular_g",
    "NAMED_SAGS",
    "singular_sag_table",
]

#: Fault inception used in the paper's case studies (s).
PAPER_T_START: float = 2.0
#: Fault clearance used in the paper's case studies (s).
PAPER_T_CLEAR: float = 5.0

#: Bollen sag types.
SAG_TYPES: str = "ABCDEFG"
#: Types that become singular (``|U+| = |U-|``) at V = 0.
SINGULAR_TYPES: str = "CDEFG"

#: Phase-reactor impedance of the paper's Table II (pu).
Z_S_PU: complex = 0.005 + 0.18j
#: Arm impedance of the paper's Table II (pu).
Z_ARM_PU: complex = 0.01 + 0.15j
#: Equivalent impedance Z_eq = Z_s + Z_arm/2 (pu).
Z_EQ_PU: complex = Z_S_PU + Z_ARM_PU / 2.0
#: The paper's internal factor Z_eq*I_s+ = 0.24 at 87.75 degrees (pu), Section VI-B.
INTERNAL_FACTOR_PU: complex = cmath.rect(0.24, math.radians(87.75))

_SQ3 = math.sqrt(3.0)
_ALPHA = {"a": 0.0, "b": -2.0 * math.pi / 3.0, "c": 2.0 * math.pi / 3.0}


def bollen_phase_voltages(sag_type: str, V: float) -> tuple[complex, complex, complex]:
    """Phase voltages of a Bollen type A-G sag with symmetric phase a (the single source).

    Parameters
    ----------
    sag_type : str
        ``'A'`` ... ``'G'``.
    V : float
        Characteristic (retained) voltage in [0, 1] pu.

    Returns
    -------
    (complex, complex, complex)
        ``(U_a, U_b, U_c)`` in pu with pre-fault voltage 1 at 0 degrees on phase a.

    Notes
    -----
    ``background.md`` section 6 (Bollen, *Understanding power quality problems*):

    ====  ==========  ===========================  ===========================
    Type  U_a         U_b                          U_c
    ====  ==========  ===========================  ===========================
    A     V           -V/2 - j(sqrt3/2)V           -V/2 + j(sqrt3/2)V
    B     V           -1/2 - j sqrt3/2             -1/2 + j sqrt3/2
    C     1           -1/2 - j(sqrt3/2)V           -1/2 + j(sqrt3/2)V
    D     V           -V/2 - j sqrt3/2             -V/2 + j sqrt3/2
    E     1           -V/2 - j(sqrt3/2)V           -V/2 + j(sqrt3/2)V
    F     V           -V/2 - j(2+V)/(2 sqrt3)      -V/2 + j(2+V)/(2 sqrt3)
    G     (2+V)/3     -(2+V)/6 - j(sqrt3/2)V       -(2+V)/6 + j(sqrt3/2)V
    ====  ==========  ===========================  ===========================
    """
    t = _v.sag_type("sag_type", sag_type, SAG_TYPES)
    V = _check_v(V)
    if t == "A":
        re_bc, im_bc, ua = -V / 2.0, _SQ3 / 2.0 * V, V
    elif t == "B":
        re_bc, im_bc, ua = -0.5, _SQ3 / 2.0, V
    elif t == "C":
        re_bc, im_bc, ua = -0.5, _SQ3 / 2.0 * V, 1.0
    elif t == "D":
        re_bc, im_bc, ua = -V / 2.0, _SQ3 / 2.0, V
    elif t == "E":
        re_bc, im_bc, ua = -V / 2.0, _SQ3 / 2.0 * V, 1.0
    elif t == "F":
        re_bc, im_bc, ua = -V / 2.0, (2.0 + V) / (2.0 * _SQ3), V
    else:  # G
        re_bc, im_bc, ua = -(2.0 + V) / 6.0, _SQ3 / 2.0 * V, (2.0 + V) / 3.0
    return complex(ua, 0.0), complex(re_bc, -im_bc), complex(re_bc, im_bc)


def phase_rotation(
    phasors_a: tuple[complex, complex, complex], phase: str
) -> tuple[complex, complex, complex]:
    r"""Move a sag pattern defined with symmetric phase a onto symmetric phase ``phase``.

    The pattern is relabelled (a->k, b->k+1, c->k+2) and multiplied by
    :math:`e^{j\alpha_k}`, so that the pre-fault voltages stay :math:`1, e^{-j2\pi/3},
    e^{+j2\pi/3}` and phase ``k`` takes the role phase a had. In sequence terms U+ is
    unchanged, U- is multiplied by :math:`e^{-j\alpha_k}` and U0 by :math:`e^{j\alpha_k}`.

    Parameters
    ----------
    phasors_a : (complex, complex, complex)
        ``(U_a, U_b, U_c)`` of the pattern with symmetric phase a.
    phase : str
        ``'a'``, ``'b'`` or ``'c'``.

    Returns
    -------
    (complex, complex, complex)
        ``(U_a, U_b, U_c)`` with symmetric phase ``phase``.
    """
    k = "abc".index(_v.phase("phase", phase))
    rot = cmath.exp(1j * _ALPHA["abc"[k]])
    out = [0j, 0j, 0j]
    for i in range(3):
        out[(i + k) % 3] = rot * phasors_a[i]
    return out[0], out[1], out[2]


def _check_v(V: object) -> float:
    try:
        val = _v.real_number("V", V)
    except ValueError:
        raise ValueError(f"V must be a finite real number in [0, 1], got {shown(V)}") from None
    if not 0.0 <= val <= 1.0:
        raise ValueError(f"V must be a finite real number in [0, 1], got {shown(V)}")
    return val


def _seq(ua: complex, ub: complex, uc: complex) -> tuple[complex, complex, complex]:
    up, un, u0 = abc_to_seq(complex(ua), complex(ub), complex(uc))
    return complex(up), complex(un), complex(u0)


def _abc(up: complex, un: complex, u0: complex) -> tuple[complex, complex, complex]:
    ua, ub, uc = seq_to_abc(complex(up), complex(un), complex(u0))
    return complex(ua), complex(ub), complex(uc)


class Sag:
    """Common interface of all sag definitions (see the module docstring)."""

    t_start: float
    t_clear: float

    def sequence_pu(self) -> tuple[complex, complex, complex]:
        """Sequence phasors ``(U+, U-, U0)`` of the grid voltage during the fault (pu)."""
        raise NotImplementedError

    def phase_voltages_pu(self) -> tuple[complex, complex, complex]:
        """Phase phasors ``(U_a, U_b, U_c)`` of the grid voltage during the fault (pu)."""
        return _abc(*self.sequence_pu())

    def frt_current_pu(self) -> complex | None:
        """Prescribed ``I_s+`` during the fault (pu), or ``None`` for the normal P/Q refs."""
        return None

    def is_active(self, t: float) -> bool:
        """Whether the fault is applied at time ``t`` (``t_start <= t < t_clear``).

        Parameters
        ----------
        t : float
            Time in s.

        Returns
        -------
        bool
            ``True`` during the fault.
        """
        return self.t_start <= t < self.t_clear


@dataclass(frozen=True)
class BalancedPreFault(Sag):
    """The balanced pre-fault grid, ``U+ = 1 at 0 degrees``, ``U- = U0 = 0`` (no sag).

    It has no fault interval; ``t_start`` and ``t_clear`` are both infinite so that it is never
    'active' as a fault. :class:`~mmcsim.faults.schedule.GridSchedule` uses it outside faults.
    """

    @property
    def t_start(self) -> float:  # type: ignore[override]
        """Never starts (``inf``)."""
        return math.inf

    @property
    def t_clear(self) -> float:  # type: ignore[override]
        """Never clears (``inf``)."""
        return math.inf

    def sequence_pu(self) -> tuple[complex, complex, complex]:
        """Return ``(1, 0, 0)``."""
        return 1.0 + 0.0j, 0.0j, 0.0j


@dataclass(frozen=True)
class BollenSag(Sag):
    """A Bollen type A-G voltage sag.

    Parameters
    ----------
    sag_type : str
        ``'A'`` ... ``'G'`` (case-insensitive, stored upper-case).
    V : float
        Characteristic (retained) voltage in [0, 1] pu.
    phase : str
        The symmetric phase ``'a'``, ``'b'`` or ``'c'`` -- the faulted phase of types B, D, F
        (the one with the reduced voltage) and the unfaulted phase of types C, E, G.
    t_start, t_clear : float
        Fault inception and clearance in s (``0 <= t_start < t_clear``); default the paper's
        2 s and 5 s.

    Raises
    ------
    ValueError
        On a type outside A-G, V outside [0, 1] or not finite, a phase not in a/b/c, non-finite
        times or ``t_clear <= t_start``.
    """

    sag_type: str
    V: float
    phase: str = "a"
    t_start: float = PAPER_T_START
    t_clear: float = PAPER_T_CLEAR

    def __post_init__(self) -> None:
        object.__setattr__(self, "sag_type", _v.sag_type("sag_type", self.sag_type, SAG_TYPES))
        object.__setattr__(self, "V", _check_v(self.V))
        object.__setattr__(self, "phase", _v.phase("phase", self.phase))
        ts, tc = _v.fault_times(self.t_start, self.t_clear)
        object.__setattr__(self, "t_start", ts)
        object.__setattr__(self, "t_clear", tc)

    def phase_voltages_pu(self) -> tuple[complex, complex, complex]:
        """Phase phasors from the Bollen table, moved onto the symmetric phase."""
        return phase_rotation(bollen_phase_voltages(self.sag_type, self.V), self.phase)

    def sequence_pu(self) -> tuple[complex, complex, complex]:
        """Sequence phasors computed from :meth:`phase_voltages_pu` by ``abc_to_seq``."""
        return _seq(*self.phase_voltages_pu())


@dataclass(frozen=True)
class SequenceSag(Sag):
    """A sag given directly by its sequence phasors.

    Parameters
    ----------
    u_pos, u_neg, u_zero : complex
        ``U+``, ``U-``, ``U0`` of the grid voltage during the fault (pu, finite).
    t_start, t_clear : float
        Fault inception and clearance in s; default 2 s and 5 s.
    i_s_pos : complex or None
        Optional prescribed positive-sequence converter current during the fault (pu);
        ``None`` keeps the normal P/Q references.
    """

    u_pos: complex
    u_neg: complex = 0j
    u_zero: complex = 0j
    t_start: float = PAPER_T_START
    t_clear: float = PAPER_T_CLEAR
    i_s_pos: complex | None = None

    def __post_init__(self) -> None:
        for name in ("u_pos", "u_neg", "u_zero"):
            object.__setattr__(self, name, _v.complex_number(name, getattr(self, name)))
        if self.i_s_pos is not None:
            object.__setattr__(self, "i_s_pos", _v.complex_number("i_s_pos", self.i_s_pos))
        ts, tc = _v.fault_times(self.t_start, self.t_clear)
        object.__setattr__(self, "t_start", ts)
        object.__setattr__(self, "t_clear", tc)

    def sequence_pu(self) -> tuple[complex, complex, complex]:
        """Return ``(u_pos, u_neg, u_zero)``."""
        return self.u_pos, self.u_neg, self.u_zero

    def frt_current_pu(self) -> complex | None:
        """Return ``i_s_pos``."""
        return self.i_s_pos


@dataclass(frozen=True)
class InternalSingularSag(Sag):
    r"""Internal singular sag of type C-G: the differential voltages are singular.

    Built from the paper's eq. (int_sing), :math:`U_g^- = U_g^+ + Z_{eq}(I_s^+ - I_s^-)` with
    :math:`I_s^- = 0`, generalised to all singular types (``background.md`` section 6):

    - :math:`\kappa = U_X^-/U_X^+` of the AC-grid singular (V = 0) type-X sag on the same
      symmetric phase (+1 for C, E, G and -1 for D, F on phase a; times
      :math:`e^{-j\alpha_k}` on phase k);
    - :math:`U_g^+ = |U_X^+|`, real and positive (0.5 for C, D; 1/3 for E, F, G);
    - :math:`U_{diff}^+ = U_g^+ + Z_{eq} I_s^+` (the internal factor is :math:`Z_{eq}I_s^+`);
    - :math:`U_{diff}^- = \kappa\,U_{diff}^+` and :math:`U_g^- = U_{diff}^- - Z_{eq} I_s^-
      = U_{diff}^-`;
    - zero sequence (*reading*, see ``docs/faults.md``): :math:`U_g^0 = (U_X^0/U_X^-)\,U_g^-`,
      i.e. type E carries :math:`U_g^0 = U_g^-` (phase a) and C, D, F, G carry none.

    The sag is only singular while the converter injects :math:`I_s^+` =
    :attr:`i_s_pos` (and :math:`I_s^- = 0`): :meth:`frt_current_pu` returns it as the
    fault-ride-through set-point, in the frame in which :math:`U_g^+` is real.

    Use :func:`internal_singular` to build one with the paper's defaults.

    Parameters
    ----------
    sag_type : str
        ``'C'`` ... ``'G'``.
    phase : str
        Symmetric phase of the underlying type-X sag, ``'a'``, ``'b'`` or ``'c'``.
    z_eq : complex
        Equivalent impedance :math:`Z_s + Z_{arm}/2` (pu, nonzero).
    internal_factor : complex
        :math:`Z_{eq} I_s^+` (pu).
    t_start, t_clear : float
        Fault inception and clearance in s.
    """

    sag_type: str
    phase: str = "a"
    z_eq: complex = Z_EQ_PU
    internal_factor: complex = INTERNAL_FACTOR_PU
    t_start: float = PAPER_T_START
    t_clear: float = PAPER_T_CLEAR

    def __post_init__(self) -> None:
        object.__setattr__(self, "sag_type", _v.sag_type("sag_type", self.sag_type, SINGULAR_TYPES))
        object.__setattr__(self, "phase", _v.phase("phase", self.phase))
        z = _v.complex_number("z_eq", self.z_eq)
        if z == 0:
            raise ValueError(f"z_eq must be a finite nonzero complex impedance, got "
                             f"{shown(self.z_eq)}")
        object.__setattr__(self, "z_eq", z)
        object.__setattr__(
            self, "internal_factor", _v.complex_number("internal_factor", self.internal_factor)
        )
        ts, tc = _v.fault_times(self.t_start, self.t_clear)
        object.__setattr__(self, "t_start", ts)
        object.__setattr__(self, "t_clear", tc)

    @property
    def reference_sag(self) -> BollenSag:
        """The AC-grid singular (V = 0) type-X sag this internal sag is modelled on."""
        return BollenSag(self.sag_type, 0.0, self.phase, self.t_start, self.t_clear)

    @property
    def kappa(self) -> complex:
        """``U_X- / U_X+`` of the reference sag (``U_diff- = kappa * U_diff+``)."""
        up, un, _ = self.reference_sag.sequence_pu()
        return un / up

    @property
    def i_s_pos(self) -> complex:
        """Fault-ride-through current set-point ``I_s+ = internal_factor / z_eq`` (pu)."""
        return self.internal_factor / self.z_eq

    @property
    def u_g_pos(self) -> complex:
        """Grid ``U_g+ = |U_X+|`` (real, positive, pu)."""
        up, _, _ = self.reference_sag.sequence_pu()
        return complex(abs(up), 0.0)

    @property
    def u_diff_pos(self) -> complex:
        """``U_diff+ = U_g+ + Z_eq I_s+`` (pu)."""
        return self.u_g_pos + self.internal_factor

    @property
    def u_diff_neg(self) -> complex:
        """``U_diff- = kappa U_diff+`` (pu)."""
        return self.kappa * self.u_diff_pos

    @property
    def u_g_neg(self) -> complex:
        """Grid ``U_g- = U_diff- - Z_eq I_s-`` with ``I_s- = 0`` (pu)."""
        return self.u_diff_neg - self.z_eq * 0.0

    @property
    def u_g_zero(self) -> complex:
        """Grid ``U_g0 = (U_X0 / U_X-) U_g-`` (pu): nonzero for type E only."""
        _, un, u0 = self.reference_sag.sequence_pu()
        if abs(u0) < 1e-15 * max(abs(un), 1.0):
            return 0j
        return u0 / un * self.u_g_neg

    def sequence_pu(self) -> tuple[complex, complex, complex]:
        """Return ``(U_g+, U_g-, U_g0)``."""
        return self.u_g_pos, self.u_g_neg, self.u_g_zero

    def frt_current_pu(self) -> complex:
        """Return :attr:`i_s_pos`, the set-point that makes the differential voltage singular."""
        return self.i_s_pos


def ac_grid_singular(
    sag_type: str,
    phase: str = "a",
    t_start: float = PAPER_T_START,
    t_clear: float = PAPER_T_CLEAR,
) -> BollenSag:
    """AC-grid singular sag: Bollen type C-G at V = 0, where ``|U+| = |U-|``.

    Parameters
    ----------
    sag_type : str
        ``'C'`` ... ``'G'``.
    phase : str
        Symmetric phase.
    t_start, t_clear : float
        Fault inception and clearance in s.

    Returns
    -------
    BollenSag
        The sag.
    """
    t = _v.sag_type("sag_type", sag_type, SINGULAR_TYPES)
    return BollenSag(t, 0.0, phase, t_start, t_clear)


def internal_singular(
    sag_type: str,
    phase: str = "a",
    *,
    z_s: complex = Z_S_PU,
    z_arm: complex = Z_ARM_PU,
    z_eq: complex | None = None,
    internal_factor: complex | None = None,
    i_s_pos: complex | None = None,
    t_start: float = PAPER_T_START,
    t_clear: float = PAPER_T_CLEAR,
) -> InternalSingularSag:
    """Build an internal singular sag of type C-G (see :class:`InternalSingularSag`).

    Parameters
    ----------
    sag_type : str
        ``'C'`` ... ``'G'``.
    phase : str
        Symmetric phase.
    z_s, z_arm : complex
        Phase-reactor and arm impedances (pu) giving ``Z_eq = z_s + z_arm/2``; ignored when
        ``z_eq`` is given. Default the paper's Table II.
    z_eq : complex, optional
        Equivalent impedance (pu), overriding ``z_s`` and ``z_arm``.
    internal_factor : complex, optional
        ``Z_eq I_s+`` (pu). Default 0.24 at 87.75 degrees (paper Section VI-B).
    i_s_pos : complex, optional
        ``I_s+`` (pu) instead of ``internal_factor``; the factor becomes ``z_eq * i_s_pos``.
    t_start, t_clear : float
        Fault inception and clearance in s.

    Returns
    -------
    InternalSingularSag
        The sag.

    Raises
    ------
    ValueError
        If both ``internal_factor`` and ``i_s_pos`` are given, or on any invalid value.
    """
    if z_eq is None:
        zs = _v.complex_number("z_s", z_s)
        za = _v.complex_number("z_arm", z_arm)
        z_eq = zs + za / 2.0
    z_eq = _v.complex_number("z_eq", z_eq)
    if internal_factor is not None and i_s_pos is not None:
        raise ValueError(
            "give either internal_factor or i_s_pos, not both: got "
            f"internal_factor={shown(internal_factor)}, i_s_pos={shown(i_s_pos)}"
        )
    if i_s_pos is not None:
        factor = z_eq * _v.complex_number("i_s_pos", i_s_pos)
    elif internal_factor is not None:
        factor = _v.complex_number("internal_factor", internal_factor)
    else:
        factor = INTERNAL_FACTOR_PU
    return InternalSingularSag(sag_type, phase, z_eq, factor, t_start, t_clear)


def ac_singular_c(phase: str = "a", **times: float) -> BollenSag:
    """AC-grid singular type C: ``U = (1, -1/2, -1/2)`` on phase a; ``U+ = U- = 1/2``.

    Parameters
    ----------
    phase : str
        Symmetric phase (``'a'``, ``'b'`` or ``'c'``).
    **times : float
        ``t_start`` and ``t_clear`` in s (see :func:`ac_grid_singular`).

    Returns
    -------
    BollenSag
    """
    return ac_grid_singular("C", phase, **times)


def ac_singular_d(phase: str = "a", **times: float) -> BollenSag:
    """AC-grid singular type D: ``U = (0, -j sqrt3/2, +j sqrt3/2)``; ``U+ = -U- = 1/2``.

    Parameters
    ----------
    phase : str
        Symmetric phase (``'a'``, ``'b'`` or ``'c'``).
    **times : float
        ``t_start`` and ``t_clear`` in s (see :func:`ac_grid_singular`).

    Returns
    -------
    BollenSag
    """
    return ac_grid_singular("D", phase, **times)


def ac_singular_e(phase: str = "a", **times: float) -> BollenSag:
    """AC-grid singular type E: ``U = (1, 0, 0)``; ``U+ = U- = U0 = 1/3``.

    Parameters
    ----------
    phase : str
        Symmetric phase (``'a'``, ``'b'`` or ``'c'``).
    **times : float
        ``t_start`` and ``t_clear`` in s (see :func:`ac_grid_singular`).

    Returns
    -------
    BollenSag
    """
    return ac_grid_singular("E", phase, **times)


def ac_singular_f(phase: str = "a", **times: float) -> BollenSag:
    """AC-grid singular type F: ``U = (0, -j/sqrt3, +j/sqrt3)``; ``U+ = -U- = 1/3``.

    Parameters
    ----------
    phase : str
        Symmetric phase (``'a'``, ``'b'`` or ``'c'``).
    **times : float
        ``t_start`` and ``t_clear`` in s (see :func:`ac_grid_singular`).

    Returns
    -------
    BollenSag
    """
    return ac_grid_singular("F", phase, **times)


def ac_singular_g(phase: str = "a", **times: float) -> BollenSag:
    """AC-grid singular type G: ``U = (2/3, -1/3, -1/3)``; ``U+ = U- = 1/3``, ``U0 = 0``.

    Parameters
    ----------
    phase : str
        Symmetric phase (``'a'``, ``'b'`` or ``'c'``).
    **times : float
        ``t_start`` and ``t_clear`` in s (see :func:`ac_grid_singular`).

    Returns
    -------
    BollenSag
    """
    return ac_grid_singular("G", phase, **times)


def internal_singular_c(phase: str = "a", **kwargs: object) -> InternalSingularSag:
    """Build internal singular type C (paper Section VI-B); see :func:`internal_singular`.

    Parameters
    ----------
    phase : str
        Symmetric phase (``'a'``, ``'b'`` or ``'c'``).
    **kwargs
        Keyword arguments of :func:`internal_singular` (impedances, ``internal_factor`` or
        ``i_s_pos``, ``t_start``, ``t_clear``).

    Returns
    -------
    InternalSingularSag
    """
    return internal_singular("C", phase, **kwargs)  # type: ignore[arg-type]


def internal_singular_d(phase: str = "a", **kwargs: object) -> InternalSingularSag:
    """Build internal singular type D; see :func:`internal_singular`.

    Parameters
    ----------
    phase : str
        Symmetric phase (``'a'``, ``'b'`` or ``'c'``).
    **kwargs
        Keyword arguments of :func:`internal_singular` (impedances, ``internal_factor`` or
        ``i_s_pos``, ``t_start``, ``t_clear``).

    Returns
    -------
    InternalSingularSag
    """
    return internal_singular("D", phase, **kwargs)  # type: ignore[arg-type]


def internal_singular_e(phase: str = "a", **kwargs: object) -> InternalSingularSag:
    """Build internal singular type E (with zero sequence); see :func:`internal_singular`.

    Parameters
    ----------
    phase : str
        Symmetric phase (``'a'``, ``'b'`` or ``'c'``).
    **kwargs
        Keyword arguments of :func:`internal_singular` (impedances, ``internal_factor`` or
        ``i_s_pos``, ``t_start``, ``t_clear``).

    Returns
    -------
    InternalSingularSag
    """
    return internal_singular("E", phase, **kwargs)  # type: ignore[arg-type]


def internal_singular_f(phase: str = "a", **kwargs: object) -> InternalSingularSag:
    """Build internal singular type F; see :func:`internal_singular`.

    Parameters
    ----------
    phase : str
        Symmetric phase (``'a'``, ``'b'`` or ``'c'``).
    **kwargs
        Keyword arguments of :func:`internal_singular` (impedances, ``internal_factor`` or
        ``i_s_pos``, ``t_start``, ``t_clear``).

    Returns
    -------
    InternalSingularSag
    """
    return internal_singular("F", phase, **kwargs)  # type: ignore[arg-type]


def internal_singular_g(phase: str = "a", **kwargs: object) -> InternalSingularSag:
    """Build internal singular type G (no zero sequence); see :func:`internal_singular`.

    Parameters
    ----------
    phase : str
        Symmetric phase (``'a'``, ``'b'`` or ``'c'``).
    **kwargs
        Keyword arguments of :func:`internal_singular` (impedances, ``internal_factor`` or
        ``i_s_pos``, ``t_start``, ``t_clear``).

    Returns
    -------
    InternalSingularSag
    """
    return internal_singular("G", phase, **kwargs)  # type: ignore[arg-type]


#: Named constructors of the ten singular sags, keyed ``ac_C`` ... ``ac_G``, ``internal_C`` ...
NAMED_SAGS = {
    "ac_C": ac_singular_c,
    "ac_D": ac_singular_d,
    "ac_E": ac_singular_e,
    "ac_F": ac_singular_f,
    "ac_G": ac_singular_g,
    "internal_C": internal_singular_c,
    "internal_D": internal_singular_d,
    "internal_E": internal_singular_e,
    "internal_F": internal_singular_f,
    "internal_G": internal_singular_g,
}


def _fmt(z: complex) -> str:
    mag = abs(z)
    if mag < 5e-13:
        return "0"
    ang = math.degrees(cmath.phase(z))
    if abs(ang + 180.0) < 5e-3:
        ang = 180.0
    if abs(ang) < 5e-3:
        ang = 0.0
    return f"{mag:.4f}∠{ang:.2f}°"


def singular_sag_table() -> str:
    """Markdown table of the singular sags' sequence phasors (defaults, symmetric phase a).

    Returns
    -------
    str
        One row per sag: name, ``U+``, ``U-``, ``U0`` of the grid voltage, ``U_diff+`` and
        ``U_diff-`` (with ``I_s-`` = 0 and, for internal sags, the prescribed ``I_s+``) and the
        FRT set-point ``I_s+``. Magnitudes in pu, angles in degrees.
    """
    lines = [
        "| sag | U_g+ | U_g- | U_g0 | U_diff+ | U_diff- | I_s+ set-point |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, ctor in NAMED_SAGS.items():
        sag = ctor()
        up, un, u0 = sag.sequence_pu()
        if isinstance(sag, InternalSingularSag):
            ud, udn, i_txt = _fmt(sag.u_diff_pos), _fmt(sag.u_diff_neg), _fmt(sag.i_s_pos)
        else:
            ud, udn, i_txt = "U_g+ + Z_eq·I_s+", _fmt(un), "none (P/Q refs)"
        row = [name, _fmt(up), _fmt(un), _fmt(u0), ud, udn, i_txt]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"

"""Converter parameters, the per-unit system and validation.

Defaults are the paper's Table II: 1000 MVA, 325 kV (line-to-line RMS), +-320 kV DC,
Z_s = 0.005 + j0.18 pu, Z_arm = 0.01 + j0.15 pu, N = 433 submodules per arm, C_SM = 9.5 mF,
50 Hz.

Per-unit system (``docs/theory.md``, "Per-unit system"):

- S_base = S_n (three-phase), U_base = U_n (line-to-line RMS);
- phase voltage base U_base/sqrt(3) (RMS), current base I_base = S_n/(sqrt(3) U_n) (RMS);
- impedance base Z_base = U_n^2 / S_n;
- phasors are RMS phase-to-neutral values divided by the phase base;
- DC quantities use U_dc (pole-to-pole) and I_dc,base = S_n/U_dc; arm energies use the
  nominal arm energy E_arm,n = 1/2 (C_SM/N) U_dc^2.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from mmcsim._text import require, shown

#: Arm order used throughout: upper a, b, c, then lower a, b, c.
ARMS = ("ua", "ub", "uc", "la", "lb", "lc")
PHASES = ("a", "b", "c")

#: Table III of the paper: relative deviation of each arm impedance (upper a, b, c; lower a, b,
#: c). Note that the "+-10 %" set contains +13 % for the upper arm of phase c, as printed.
TABLE_III = {
    "dev5": (-0.05, -0.01, 0.02, 0.03, 0.015, 0.025),
    "dev10": (-0.015, -0.10, 0.13, 0.05, 0.10, -0.08),
}


def _real(value) -> bool:
    """A real number that is not a boolean (``True`` is an ``int`` in Python)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_))


def _finite_pos(name: str, value, allow_zero: bool = False) -> None:
    ok = _real(value) and math.isfinite(value)
    ok = ok and (value >= 0 if allow_zero else value > 0)
    require(ok, name, value, "a finite number " + (">= 0" if allow_zero else "> 0"))


@dataclass(frozen=True)
class MMCParams:
    """Physical parameters of the three-phase half-bridge MMC and its connection.

    Parameters
    ----------
    S_n : float
        Rated apparent power in VA.
    U_n : float
        Rated AC voltage, line-to-line RMS, in V.
    f_n : float
        Grid frequency in Hz.
    U_dc : float
        DC link voltage, pole to pole, in V (the paper's +-320 kV is 640 kV).
    z_s_pu : complex
        Phase reactor impedance R_s + j w L_s in pu.
    z_arm_pu : complex
        Nominal arm impedance R_a + j w L_a in pu.
    N : int
        Submodules per arm.
    C_SM : float
        Submodule capacitance in F.
    arm_z_dev : tuple of 6 float
        Relative deviation of each arm's impedance (R and L scaled alike) from ``z_arm_pu``,
        in the order upper a, b, c, lower a, b, c (Table III: ``TABLE_III["dev5"]``).
    R_dc, L_dc : float
        Series resistance (ohm) and inductance (H) of each DC pole (0 = stiff DC source).
    neutral : {"isolated", "earthed"}
        AC neutral treatment. ``"isolated"``: no zero-sequence grid current, the neutral
        potential follows from the circuit. ``"earthed"``: the AC neutral is tied to the DC
        midpoint, so a zero-sequence current can flow.
    R_on : float
        On-state resistance of one submodule in ohm (every submodule conducts the arm current
        through one switch whether inserted or bypassed, so an arm adds N*R_on in series).
    C_tol : float
        Relative standard deviation of the per-submodule capacitance (per-submodule model).
    seed : int
        Seed of the random generator that draws the capacitance tolerance.
    """

    S_n: float = 1000e6
    U_n: float = 325e3
    f_n: float = 50.0
    U_dc: float = 640e3
    z_s_pu: complex = 0.005 + 0.18j
    z_arm_pu: complex = 0.01 + 0.15j
    N: int = 433
    C_SM: float = 9.5e-3
    arm_z_dev: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    R_dc: float = 0.0
    L_dc: float = 0.0
    neutral: str = "isolated"
    R_on: float = 0.0
    C_tol: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("S_n", "U_n", "f_n", "U_dc", "C_SM"):
            _finite_pos(name, getattr(self, name))
        for name in ("R_dc", "L_dc", "R_on", "C_tol"):
            _finite_pos(name, getattr(self, name), allow_zero=True)
        require(self.C_tol < 0.3, "C_tol", self.C_tol, "in [0, 0.3)")
        require(
            isinstance(self.N, (int, np.integer)) and not isinstance(self.N, bool)
            and 1 <= self.N < 2**63,
            "N", self.N, "an integer >= 1 (below 2**63, the engine's integers)",
        )
        require(
            isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool)
            and 0 <= self.seed < 2**63,
            "seed", self.seed, "an integer in [0, 2**63)",
        )
        for name in ("z_s_pu", "z_arm_pu"):
            v = getattr(self, name)
            require(_real(v) or isinstance(v, complex), name, v,
                   "complex with finite R >= 0 and X > 0 (pu)")
            z = complex(v)
            require(
                math.isfinite(z.real) and math.isfinite(z.imag) and z.real >= 0 and z.imag > 0,
                name, getattr(self, name), "complex with finite R >= 0 and X > 0 (pu)",
            )
        require(isinstance(self.arm_z_dev, (tuple, list)), "arm_z_dev", self.arm_z_dev,
               "6 finite numbers (upper a,b,c, lower a,b,c)")
        dev = tuple(self.arm_z_dev)
        require(
            len(dev) == 6 and all(_real(d) and math.isfinite(d) for d in dev),
            "arm_z_dev", self.arm_z_dev, "6 finite numbers (upper a,b,c, lower a,b,c)",
        )
        require(all(-0.9 < d < 5.0 for d in dev), "arm_z_dev", self.arm_z_dev,
               "deviations in (-0.9, 5)")
        require(self.neutral in ("isolated", "earthed"), "neutral", self.neutral,
               "'isolated' or 'earthed'")
        peak_phase = math.sqrt(2.0 / 3.0) * self.U_n
        require(self.U_dc > 1.2 * peak_phase, "U_dc", self.U_dc,
               f"> 1.2 * peak phase voltage (> {1.2 * peak_phase:.6g} V with 'U_n' = "
               f"{self.U_n:.6g} V) for a half-bridge MMC")
        self._check_circuit()

    def _check_circuit(self) -> None:
        """The SI circuit elements the parameters give are finite numbers > 0 (>= 0 for R).

        Each parameter may be valid alone and the circuit still out of a float's range (a
        U_dc of 1e300 V squares to infinity): refused here, naming the parameter furthest
        from its default and the others of the product.
        """
        def value(f) -> float:
            try:
                return float(f())
            except (OverflowError, ZeroDivisionError):
                return math.inf

        base = ("U_n", "S_n")
        elements = (
            ("the angular frequency 2 pi f_n", ("f_n",), lambda: self.omega, False),
            ("the impedance base U_n^2 / S_n", base, lambda: self.Z_base, False),
            ("the current base S_n / (sqrt(3) U_n)", base, lambda: self.I_base, False),
            ("the phase reactor inductance", ("z_s_pu", *base, "f_n"), lambda: self.L_s, False),
            ("the phase reactor resistance", ("z_s_pu", *base), lambda: self.R_s, True),
            ("the arm inductance", ("z_arm_pu", *base, "f_n"), lambda: self.L_arm, False),
            ("the arm resistance R_arm + N R_on", ("z_arm_pu", *base, "N", "R_on"),
             lambda: self.R_arm + self.N * self.R_on, True),
            ("the arm capacitance C_SM / N", ("C_SM", "N"), lambda: self.C_arm, False),
            ("the nominal arm energy 1/2 (C_SM/N) U_dc^2", ("C_SM", "N", "U_dc"),
             lambda: self.E_arm_nom, False),
            ("the nominal submodule voltage U_dc / N", ("U_dc", "N"),
             lambda: self.U_dc / self.N, False),
        )
        for what, names, f, zero_ok in elements:
            v = value(f)
            if math.isfinite(v) and (v >= 0 if zero_ok else v > 0):
                continue
            first = max(names, key=self._distance_from_default)
            others = ", ".join(f"{n} = {shown(getattr(self, n))}" for n in names if n != first)
            raise ValueError(f"parameter {first!r} = {shown(getattr(self, first))} is not "
                             f"allowed" + (f" with {others}" if others else "") + f": {what} "
                             f"is {v:.3g}, not a finite number {'>=' if zero_ok else '>'} 0 "
                             "(the product leaves a float's range)")

    def _distance_from_default(self, name: str) -> float:
        """How far a parameter is from its default, in decades (for the messages)."""
        v, d = abs(complex(getattr(self, name))), abs(complex(
            type(self).__dataclass_fields__[name].default))
        if v == 0.0 or d == 0.0:
            return 0.0 if v == d else 300.0 + math.log10(max(v, d))
        return abs(math.log10(v / d))

    # --- per-unit bases -------------------------------------------------------------------
    @property
    def omega(self) -> float:
        """Grid angular frequency in rad/s."""
        return 2.0 * math.pi * self.f_n

    @property
    def Z_base(self) -> float:
        """Impedance base U_n^2/S_n in ohm."""
        return self.U_n**2 / self.S_n

    @property
    def U_base(self) -> float:
        """Phase voltage base (RMS) U_n/sqrt(3) in V."""
        return self.U_n / math.sqrt(3.0)

    @property
    def I_base(self) -> float:
        """Current base (RMS) S_n/(sqrt(3) U_n) in A."""
        return self.S_n / (math.sqrt(3.0) * self.U_n)

    @property
    def P_base(self) -> float:
        """Power base (three-phase) in W."""
        return self.S_n

    # --- circuit elements in SI -------------------------------------------------------------
    @property
    def R_s(self) -> float:
        """Phase reactor resistance in ohm."""
        return complex(self.z_s_pu).real * self.Z_base

    @property
    def L_s(self) -> float:
        """Phase reactor inductance in H."""
        return complex(self.z_s_pu).imag * self.Z_base / self.omega

    @property
    def R_arm(self) -> float:
        """Nominal arm resistance in ohm (without the submodules' on-state resistance)."""
        return complex(self.z_arm_pu).real * self.Z_base

    @property
    def L_arm(self) -> float:
        """Nominal arm inductance in H."""
        return complex(self.z_arm_pu).imag * self.Z_base / self.omega

    @property
    def Z_arm(self) -> complex:
        """Nominal arm impedance in ohm at the grid frequency."""
        return complex(self.z_arm_pu) * self.Z_base

    @property
    def Z_s(self) -> complex:
        """Phase reactor impedance in ohm."""
        return complex(self.z_s_pu) * self.Z_base

    @property
    def Z_eq(self) -> complex:
        """Z_eq = Z_s + Z_arm/2 in ohm (paper eq. varchange2)."""
        return self.Z_s + self.Z_arm / 2.0

    @property
    def C_arm(self) -> float:
        """Equivalent arm capacitance C_SM/N in F (arm-averaged model)."""
        return self.C_SM / self.N

    @property
    def E_arm_nom(self) -> float:
        """Nominal stored energy of one arm, 1/2 C_SM N (U_dc/N)^2, in J."""
        return 0.5 * self.C_arm * self.U_dc**2

    def arm_RL(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-arm resistance and inductance (order upper a,b,c, lower a,b,c).

        The submodules' on-state resistance N*R_on is included in R.

        Returns
        -------
        (R, L) : tuple of ndarray, shape (6,)
        """
        f = 1.0 + np.asarray(self.arm_z_dev, dtype=float)
        return f * self.R_arm + self.N * self.R_on, f * self.L_arm

    def submodule_capacitances(self) -> np.ndarray:
        """Per-submodule capacitances, shape (6, N), drawn with ``C_tol`` from ``seed``."""
        if self.C_tol == 0.0:
            return np.full((6, self.N), self.C_SM)
        rng = np.random.default_rng(self.seed)
        c = self.C_SM * (1.0 + self.C_tol * rng.standard_normal((6, self.N)))
        return np.clip(c, 0.5 * self.C_SM, 1.5 * self.C_SM)

    @classmethod
    def from_dict(cls, d: dict) -> MMCParams:
        """Inverse of :meth:`to_dict` (unknown keys ignored, complex given as [re, im]).

        Parameters
        ----------
        d : dict
            Parameter values by field name.

        Returns
        -------
        MMCParams
        """
        kw = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        for k in ("z_s_pu", "z_arm_pu"):
            if isinstance(kw.get(k), (list, tuple)):
                kw[k] = complex(*kw[k])
        if "arm_z_dev" in kw:
            kw["arm_z_dev"] = tuple(kw["arm_z_dev"])
        return cls(**kw)

    def to_dict(self) -> dict:
        """Plain-type dictionary of the parameters (complex as [re, im])."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, complex):
                d[k] = [v.real, v.imag]
            elif isinstance(v, tuple):
                d[k] = list(v)
        return d


@dataclass(frozen=True)
class OperatingPoint:
    """Steady operating point set-points.

    Parameters
    ----------
    P : float
        Active power injected into the AC grid in pu (positive: inverter, DC to AC).
    Q : float
        Reactive power injected into the AC grid in pu (positive: capacitive, over-excited).
    U_g : complex
        Pre-fault positive-sequence grid voltage in pu (phase a reference).
    """

    P: float = 0.95
    Q: float = 0.31
    U_g: complex = 1.0 + 0j

    def __post_init__(self) -> None:
        for name in ("P", "Q"):
            v = getattr(self, name)
            require(_real(v) and math.isfinite(v) and abs(v) <= 1.5,
                   name, v, "a finite number in [-1.5, 1.5] pu")
        require(abs(self.P + 1j * self.Q) <= 1.5, "P, Q", (self.P, self.Q),
               "an apparent power |P + jQ| <= 1.5 pu")
        require(_real(self.U_g) or isinstance(self.U_g, (complex, np.complexfloating)), "U_g",
               self.U_g, "a complex pu voltage [re, im] with 0.05 <= |U_g| <= 1.5")
        u = complex(self.U_g)
        require(math.isfinite(abs(u)) and 0.05 <= abs(u) <= 1.5, "U_g", self.U_g,
               "a complex pu voltage with 0.05 <= |U_g| <= 1.5")



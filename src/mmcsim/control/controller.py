r"""The paper's grid-following MMC controller (Fig. 2), compiled as one discrete-time step.

Signal flow of :func:`controller_step`, every sampling period ``T_s`` (``docs/control.md``):

1. **Sequences and PLL.** DSOGI sequence extraction of the grid voltage; SRF-PLL on its positive
   sequence. All phasors are referred to the PLL angle, so ``U_g+`` is real when locked.
   The grid current and the differential voltage reference are extracted the same way.
2. **Grid current references** from ``P*``, ``Q*`` and ``|U_g+|`` only (positive sequence,
   ``I_s-* = 0``), limited in magnitude to ``i_lim``; a fault-ride-through set-point from the
   scenario's FRT table replaces them while it is defined.
3. **Grid current control** in the stationary frame: PI + resonant at ``omega`` on the alpha and
   beta errors, plus the measured grid voltage fed forward. Output ``u_diff*``.
4. **Energies** E_t, E_{a->b}, E_{a->c}, E_{u->l}^k from the measured arm energies, each through
   the 50 Hz + 100 Hz notch cascade; six PI regulators give ``P_t*``, ``P_{a->b}*``,
   ``P_{a->c}*`` and ``P_{u->l}^k*``.
5. **DC additive current references** ``I_sum^kDC* = (P_ac^k + P_t*/3 + dP^k) / U_dc`` with the
   per-phase AC power ``P_ac^k = Re(U_diff^k conj(I_s^k))`` from the extracted sequence phasors
   and the zero-sum horizontal distribution ``dP``.
6. **The reference method** (:mod:`mmcsim.methods`, at the outer rate): the allowed AC
   additive current of each phase from the AC additive current limiter
   (:mod:`mmcsim.refcalc.limiter`: the arm current, voltage and energy headroom, or the fixed
   ``I_sum_max`` with ``limiter = "fixed"``) and the U_diff^0DC bound that keeps the arm
   references in ``[0, v_Csum]`` go into the method's input with the phasors and the power
   requests; the method (the built-in number or the import path ``control.method``, called
   through the address of its compiled kernel) returns ``I_sum+``, ``I_sum-`` and, if it
   declares them, U_diff^0DC, the DC additive currents and a zero-sequence ``U_z``. A
   non-finite output stops the run with an error.
7. **U_diff^0DC**: the method's, clamped to the bound, if it sets it (Methods 0 and 5); else the
   paper's PI on the unregulated estimate ``-sum_k P_{u->l}^k* / (2 sum_k I_sum^kDC*)`` (or on
   the power the method leaves undelivered, ``U0_mode = "residual"``), saturated at the bound.
8. **Additive current control**: PI + resonant at ``omega`` and ``2 omega`` per phase (tracks DC
   and the fundamental, rejects the double-frequency circulating current); ``u_sum* = U_dc -
   2 v_c*``.
9. **Arm references** ``u_u* = -u_diff* + u_sum*/2 - U_diff^0DC``, ``u_l* = u_diff* + u_sum*/2 +
   U_diff^0DC``.
10. **Protection**: submodule over-voltage, arm-average under-voltage, arm over-current and
    sustained over-modulation trip the converter (``out.trip = 1``, cause in ``out.cause``).

State and parameters are two records declared once (:data:`CONTROLLER_STATE`,
:data:`CONTROLLER_PARAMS`): every block's state or parameter array is a named field, and the
step reads ``cs.pll``, ``cp.U_dc``, ``meas.v_sum[j]``. Each block keeps the small layout of its
own module (:mod:`mmcsim.control.pi`, ``sequence``, ``pll``, ``resonant``, ``filters``).
:class:`ControlConfig` designs every gain from the plant parameters
(:mod:`mmcsim.control.design`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from mmcsim._text import require
from mmcsim.control.design import (
    design_current_pi,
    design_energy_pi,
    design_pll_pi,
    design_resonant_rl,
)
from mmcsim.control.filters import notch_cascade_params, sos_preset_dc, sos_state_size, sos_step
from mmcsim.control.pi import (
    PI_PAR_SIZE,
    PI_STATE_SIZE,
    pi_params,
    pi_preset,
    pi_step,
    pi_step_lim,
)
from mmcsim.control.pll import (
    PLL_OMEGA,
    PLL_PAR_SIZE,
    PLL_STATE_SIZE,
    PLL_THETA,
    pll_params,
    pll_preset,
    pll_step,
)
from mmcsim.control.resonant import (
    RES_PAR_SIZE,
    RES_STATE_SIZE,
    pir_params,
    pir_preset,
    pir_step,
    res_params,
)
from mmcsim.control.sequence import (
    SEQ_OUT_SIZE,
    SEQ_PAR_SIZE,
    SEQ_STATE_SIZE,
    seq_params,
    seq_phasors_cs,
    seq_preset,
    seq_step,
)
from mmcsim.faults.schedule import frt_current_at
from mmcsim.methods import method_spec, resolve_method
from mmcsim.methods.compiled import call_method_at
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.plant.steady import SteadyState
from mmcsim.records import Record, Var
from mmcsim.refcalc.conditioning import U_MIN_PU, grid_current_reference
from mmcsim.refcalc.limiter import (
    HEAD_OUT_SIZE,
    LIM_PAR_SIZE,
    RULES,
    ac_headroom,
    arm_mean_energies,
    headroom_params,
    rated_arm_rms_current,
)
from mmcsim.refcalc.method5 import EPS_DEFAULT
from mmcsim.refcalc.sequences import phase_phasor
from mmcsim.refcalc.udiff0 import KI_PAPER, KP_PAPER, udiff0_bound, udiff0_estimate
from mmcsim.refcalc.vertical import RCOND, _mag

_SQ2 = math.sqrt(2.0)
_INV_SQ3 = 1.0 / math.sqrt(3.0)
_S120 = math.sqrt(3.0) / 2.0


# ------------------------------------------------------------------------------------------
# records
# ------------------------------------------------------------------------------------------
# sizes of the blocks' own arrays (each block documents its layout)
_NOTCH_PAR = notch_cascade_params(100e-6)  # only its size matters here (2 sections)
_NOTCH_PSIZE = _NOTCH_PAR.shape[0]
_NOTCH_SSIZE = sos_state_size(_NOTCH_PAR)
_PIR1_PSIZE = PI_PAR_SIZE + 1 + RES_PAR_SIZE  # PI + one resonant term
_PIR2_PSIZE = PI_PAR_SIZE + 1 + 2 * RES_PAR_SIZE  # PI + two resonant terms
_PIR1_SSIZE = PI_STATE_SIZE + RES_STATE_SIZE
_PIR2_SSIZE = PI_STATE_SIZE + 2 * RES_STATE_SIZE


def _blk(name: str, size: int, description: str, rows: int = 0) -> Var:
    shape = (rows, size) if rows else (size,)
    dims = ("phase", f"{name}_i") if rows else (f"{name}_i",)
    return Var(name, "", description, shape, dims=dims)


CONTROLLER_PARAMS = Record("controller parameters", [
    Var("T_s", "s", "sampling period"),
    Var("P_ref", "W", "active power set-point"),
    Var("Q_ref", "var", "reactive power set-point (> 0 capacitive)"),
    Var("i_lim", "A", "grid current magnitude limit (RMS)"),
    Var("I_max", "A", "fixed limit of the AC additive current references (RMS per phase)"),
    Var("U_dc", "V", "DC voltage"),
    Var("Z_arm_re", "ohm", "nominal arm resistance (the methods' Z_arm)"),
    Var("Z_arm_im", "ohm", "nominal arm reactance omega L_arm"),
    Var("R_a", "ohm", "arm resistance incl. the inserted on-state resistances"),
    Var("E_t_ref", "J", "total energy reference (6 E_arm,n)"),
    Var("U0_margin", "V", "margin of the U_diff^0DC bound"),
    Var("U0_mode", "", "U_diff^0DC error: 0 paper (references), 1 residual", dtype="i8"),
    Var("I_dc_min", "A", "regularisation current of the U_diff^0DC estimate"),
    Var("v_sm_max", "V", "submodule over-voltage trip level"),
    Var("v_arm_min", "V", "arm-average capacitor under-voltage trip level"),
    Var("i_arm_max", "A", "arm over-current trip level"),
    Var("om_margin", "1", "over-modulation margin (fraction of v_Csum)"),
    Var("om_time", "s", "over-modulation trip time"),
    Var("N", "", "submodules per arm", dtype="i8"),
    Var("ff_zero", "1", "1 = feed the grid zero-sequence voltage forward into u_diff*"),
    Var("vertical_on", "", "1 = vertical energy loops on", dtype="i8"),
    Var("protection", "", "1 = protection trips enabled", dtype="i8"),
    Var("I_base", "A", "rated RMS current (scale of the FRT set-points)"),
    Var("U_min", "V", "floor of |U_g+| in the current references"),
    Var("refcalc_every", "", "samples between AC reference updates", dtype="i8"),
    Var("lim_headroom", "", "allowed AC additive current: 1 from the arm headroom "
        "(refcalc.limiter.ac_headroom), 0 the fixed limit I_max", dtype="i8"),
    Var("lim_par", "", "parameters of refcalc.limiter.ac_headroom (headroom_params)",
        (LIM_PAR_SIZE,)),
    Var("m_sets_u0", "", "1: the reference method sets U_diff^0DC (no U_diff^0DC loop)",
        dtype="i8"),
    Var("m_sets_idc", "", "1: the reference method sets the DC additive currents",
        dtype="i8"),
    Var("m_sets_uz", "", "1: the reference method adds a zero-sequence U_z to u_diff*",
        dtype="i8"),
    _blk("seq", SEQ_PAR_SIZE, "DSOGI sequence extraction (mmcsim.control.sequence)"),
    _blk("pll", PLL_PAR_SIZE, "SRF-PLL (mmcsim.control.pll)"),
    _blk("cc", _PIR1_PSIZE, "grid current PI + resonant at omega (mmcsim.control.resonant)"),
    _blk("ac", _PIR2_PSIZE, "additive current PI + resonant at omega, 2 omega"),
    _blk("notch", _NOTCH_PSIZE, "50 Hz + 100 Hz notch cascade (mmcsim.control.filters)"),
    _blk("pi_Et", PI_PAR_SIZE, "total energy PI (mmcsim.control.pi)"),
    _blk("pi_Eh", PI_PAR_SIZE, "horizontal energy PIs"),
    _blk("pi_Eul", PI_PAR_SIZE, "vertical energy PIs"),
    _blk("pi_u0", PI_PAR_SIZE, "U_diff^0DC PI (paper gains, run at the outer rate; limits "
         "+-U0max at run time)"),
], doc="constants of the paper's controller (built by controller_params)")

CONTROLLER_STATE = Record("controller state", [
    _blk("seq_ug", SEQ_STATE_SIZE, "sequence extraction of the grid voltage"),
    _blk("seq_is", SEQ_STATE_SIZE, "sequence extraction of the grid current"),
    _blk("seq_ud", SEQ_STATE_SIZE, "sequence extraction of the differential voltage reference"),
    _blk("pll", PLL_STATE_SIZE, "PLL [theta, x_pi, omega, eps]"),
    _blk("cc_a", _PIR1_SSIZE, "grid current regulator, alpha axis"),
    _blk("cc_b", _PIR1_SSIZE, "grid current regulator, beta axis"),
    _blk("ac", _PIR2_SSIZE, "additive current regulators, one per phase", rows=3),
    _blk("nf_Et", _NOTCH_SSIZE, "notch filters of E_t"),
    _blk("nf_Eab", _NOTCH_SSIZE, "notch filters of E_a->b"),
    _blk("nf_Eac", _NOTCH_SSIZE, "notch filters of E_a->c"),
    _blk("nf_Eul", _NOTCH_SSIZE, "notch filters of E_u->l^k", rows=3),
    _blk("pi_Et", PI_STATE_SIZE, "total energy PI integrator"),
    _blk("pi_Eab", PI_STATE_SIZE, "horizontal energy PI integrator a->b"),
    _blk("pi_Eac", PI_STATE_SIZE, "horizontal energy PI integrator a->c"),
    _blk("pi_Eul", PI_STATE_SIZE, "vertical energy PI integrators", rows=3),
    _blk("pi_u0", 1, "U_diff^0DC PI integrator"),
    Var("u0", "V", "U_diff^0DC applied"),
    Var("U0max", "V", "U_diff^0DC bound of the last outer-rate update"),
    Var("om_timer", "s", "over-modulation leaky timer"),
    Var("lim_prev", "1", "AC references limited at the last update (freezes the vertical PIs)"),
    Var("outer_count", "", "sample counter of the outer (reference) rate", dtype="i8"),
    Var("t_U0_sat", "s", "cumulative time U_diff^0DC sits at its bound"),
    Var("t_limited", "s", "cumulative time the AC references are limited"),
    Var("lim_head", "", "refcalc.limiter.ac_headroom output of the last update (I_max[3] in A, "
        "binding constraints[3], margins)", (HEAD_OUT_SIZE,)),
    # scratch of the step: no value is kept from one sample to the next
    Var("seq_out", "", "scratch: phasor output of a sequence extraction", (SEQ_OUT_SIZE,)),
    Var("lim_Ebar", "J", "scratch: mean arm energies from the filtered energies", (6,)),
], doc="state of the paper's controller (written by controller_step; the reference method's "
   "own state, input and output are records of mmcsim.methods)")

#: The built-in AC additive current reference methods: the paper's 0-4, the joint
#: allocation 5 and the whole allocation 6 (:mod:`mmcsim.methods`; any other method is
#: selected by its import path).
METHODS = (0, 1, 2, 3, 4, 5, 6)


@dataclass(frozen=True)
class ControlConfig:
    """Controller settings; every gain follows from the plant parameters (``docs/control.md``).

    Parameters
    ----------
    method : int or str
        AC additive current reference method (:mod:`mmcsim.methods`): 0..4 (the paper's), 5
        (joint allocation of I_sum+, I_sum- and U_diff^0DC; U_diff^0DC then comes from the
        allocation, not from the PI), or the import path ``"package.module:function"`` of any
        other method. A :class:`~mmcsim.methods.ReferenceMethod` or a kernel function is
        accepted too and stored as its import path.
    T_s : float
        Sampling period in s.
    f_cc : float
        Closed-loop bandwidth of the grid and additive current loops in Hz.
    tau_res : float
        Envelope time constant of the resonant terms in s.
    f_pll : float
        PLL natural frequency in Hz.
    f_E_total, f_E_horizontal, f_E_vertical : float
        Natural frequencies of the energy loops in Hz (damping 0.707).
    i_lim : float
        Grid current magnitude limit in pu.
    I_sum_max : float
        Limit of the AC additive current references (RMS per phase) in pu of the rated current,
        used by ``limiter = "fixed"`` only (the default headroom limiter computes the limit of
        each phase, ``docs/transients.md``).
        Default 0.5 pu, from the arm current rating: at the rated point an arm carries
        sqrt(I_dc^2 + (I_s/2)^2) = 1.02 kA RMS, and 0.5 pu more AC additive current raises it to
        1.35 kA, a 1.3x overload for the duration of a fault. Note the energy side: a
        fundamental additive current I makes every arm's energy oscillate by
        U_dc I / (sqrt(2) omega), 0.28 E_arm,n at 0.5 pu; ``docs/reproduction.md`` shows how
        the outcomes change with a 0.2 pu limit.
    U0_kp, U0_ki : float
        U_diff^0DC PI gains (paper: 0.25, dimensionless; 12 1/s).
    U0_margin : float
        Margin of the U_diff^0DC saturation bound in pu of U_dc/2.
    U0_mode : {"paper", "residual"}
        Error fed to the U_diff^0DC PI: the estimate from the vertical power references
        (paper) or from the vertical power the AC currents do not deliver.
    vertical_control : bool
        False disables the vertical energy loops (their references held at zero), for tests.
    feedforward_zero_sequence : bool
        Feed the measured grid zero-sequence voltage forward into u_diff* (True), or remove it
        (False, default). With the isolated neutral no zero-sequence current can flow, so the
        feed-forward only spends arm-voltage headroom and puts a zero-sequence u_diff^0 into
        every arm, which adds -2<u_diff^0 i_sum^k> to the vertical powers, a term Methods 0-4
        do not model (sag E versus G, ``docs/reproduction.md``).
    protection : bool
        Enable the trips.
    v_sm_max : float
        Submodule over-voltage trip level in pu of the nominal submodule voltage U_dc/N.
    v_arm_min : float
        Arm-average capacitor voltage under-voltage trip in pu of U_dc/N.
    i_arm_max : float
        Arm over-current trip in pu of the rated peak grid current sqrt(2) I_base.
    om_margin : float
        Over-modulation margin: an arm reference beyond (1 + om_margin) v_Csum or below
        -om_margin v_Csum counts as over-modulated.
    om_time : float
        Over-modulation trip time in s (leaky counter: counts up while over-modulated, down at
        half rate otherwise).
    refcalc_every : int
        The AC additive current phasor references and U_diff^0DC are recomputed every
        ``refcalc_every`` samples (default 1, every sample); between updates the phasors are
        held and the instantaneous references i_sum* are still rebuilt every sample from them
        and the present PLL angle. 4 (400 us) makes the arm-averaged closed loop about 20 %
        faster (``docs/benchmarks.md``) but moves trip times in the knife-edge fault cases
        (``docs/reproduction.md``), so it is not the default.
    limiter : {"headroom", "fixed"}
        How the allowed AC additive current is found (``docs/transients.md``). ``"headroom"``
        (default): per phase, from the arm current rating, arm voltage and arm energy headroom
        left by the grid current, the DC additive currents and U_diff^0DC
        (:func:`mmcsim.refcalc.limiter.ac_headroom`). ``"fixed"``: ``I_sum_max`` for every
        phase, the whole solution scaled (the library's single limit of the paper, with
        ``limit_rule = "auto"``).
    limit_rule : {"auto", "scale", "clip", "damp"}
        How a method's solution is brought inside the limits (:mod:`mmcsim.refcalc.limiter`):
        scale the whole vector, clip each phase's power request to what its allowed current
        can move, or damp the weak singular directions (Tikhonov, lambda from the vertical
        loop gain, :func:`mmcsim.refcalc.limiter.damping_lambda`). ``"auto"``: ``"scale"``
        with the fixed limiter, ``"damp"`` with the headroom limiter
        (``docs/transients.md`` compares the three). Method 5 has its own allocation and
        uses only the limiter's per-phase limits.
    arm_overload : float
        Arm RMS current rating during a fault, in multiples of the rated-point arm RMS current
        sqrt((cos(phi) S_n / (3 U_dc))^2 + (I_base / 2)^2) = 1017 A: 1.3 (the overload from
        which the 0.5 pu of ``I_sum_max`` was derived).
    limit_energy_margin : float
        Margin (pu of the nominal submodule voltage) inside the protection levels for the arm
        energy band of the headroom limiter: E in [(v_arm_min + m)^2, (v_sm_max - m)^2]
        E_arm,n.
    limit_volt_margin : float
        Arm voltage margin of the headroom limiter in submodule voltages U_dc/N (NLC
        quantisation, resistive drops, the 2 omega additive voltage).
    limit_peak_frac : float
        Fraction of the arm over-current trip level that the commanded peak arm current may
        use.
    method5_eps : float
        Regularisation weight of Method 5 in its scaled units (default
        :data:`mmcsim.refcalc.method5.EPS_DEFAULT`, 1e-12: the request is delivered exactly
        wherever the limits allow; a larger weight gives up directions that a rated range of
        effort moves by less than sqrt(eps) of S_ref, ``docs/theory.md``, "Method 5").
    method5_rho : float or "auto"
        Proximal weight of Method 5 in its scaled units: the cost of moving the allocation
        from that of the previous update (``"auto"``, default: U_diff^0DC's direction follows
        within the additive current loop's time constant,
        :func:`mmcsim.refcalc.method5.proximal_weight`, 0.041 at Table II; 0: none,
        each update independent, which chatters while the limits are active,
        ``docs/theory.md`` 12.6-12.7).
    pinv_rcond : float
        Rank tolerance of the Moore-Penrose solution of Methods 1 and 3, relative to the
        largest singular value (default: the library's 1e-10, i.e. the exact pseudoinverse).
        The pseudoinverse is discontinuous where the matrix loses rank; a tolerance at the
        accuracy of the method's voltage model (e.g. 0.05) treats nearly singular directions
        as singular (``docs/reproduction.md``).
    """

    method: int | str = 4
    T_s: float = 100e-6
    f_cc: float = 200.0
    tau_res: float = 0.01
    f_pll: float = 20.0
    f_E_total: float = 5.0
    f_E_horizontal: float = 5.0
    f_E_vertical: float = 5.0
    i_lim: float = 1.0
    I_sum_max: float = 0.5
    U0_kp: float = KP_PAPER
    U0_ki: float = KI_PAPER
    U0_margin: float = 0.05
    U0_mode: str = "paper"
    vertical_control: bool = True
    feedforward_zero_sequence: bool = False
    protection: bool = True
    v_sm_max: float = 1.4
    v_arm_min: float = 0.5
    i_arm_max: float = 2.0
    om_margin: float = 0.02
    om_time: float = 0.02
    refcalc_every: int = 1
    pinv_rcond: float = RCOND
    limiter: str = "headroom"
    limit_rule: str = "auto"
    arm_overload: float = 1.3
    limit_energy_margin: float = 0.1
    limit_volt_margin: float = 2.0
    limit_peak_frac: float = 0.9
    method5_eps: float = EPS_DEFAULT
    method5_rho: float | str = "auto"

    def __post_init__(self) -> None:
        require(self.limiter in ("headroom", "fixed"), "limiter", self.limiter,
               "'headroom' or 'fixed'")
        require(self.limit_rule in ("auto", *RULES), "limit_rule", self.limit_rule,
               "'auto', 'scale', 'clip' or 'damp'")
        for name in ("arm_overload", "limit_peak_frac"):
            v = getattr(self, name)
            require(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                   and v > 0, name, v, "a finite number > 0")
        for name in ("limit_energy_margin", "limit_volt_margin"):
            v = getattr(self, name)
            require(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                   and v >= 0, name, v, "a finite number >= 0")
        object.__setattr__(self, "method", method_spec(self.method))
        require(isinstance(self.method5_eps, (int, float)) and 1e-16 <= self.method5_eps <= 1.0,
               "method5_eps", self.method5_eps, "a number in [1e-16, 1]")
        require(self.method5_rho == "auto" or (
            isinstance(self.method5_rho, (int, float)) and not isinstance(self.method5_rho, bool)
            and 0.0 <= self.method5_rho <= 1e6), "method5_rho", self.method5_rho,
            "'auto' or a number in [0, 1e6]")
        require(self.U0_mode in ("paper", "residual"), "U0_mode", self.U0_mode,
               "'paper' or 'residual'")
        for name in ("T_s", "f_cc", "tau_res", "f_pll", "f_E_total", "f_E_horizontal",
                     "f_E_vertical", "i_lim", "I_sum_max", "v_sm_max", "v_arm_min",
                     "i_arm_max", "om_time"):
            v = getattr(self, name)
            require(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, name, v,
                   "a finite number > 0")
        for name in ("U0_kp", "U0_ki", "U0_margin", "om_margin"):
            v = getattr(self, name)
            require(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0, name, v,
                   "a finite number >= 0")
        require(self.f_cc < 0.2 / self.T_s, "f_cc", self.f_cc,
               f"< {0.2 / self.T_s:.0f} Hz (0.2/T_s) for the sampling delay")
        require(self.v_sm_max > 1.0, "v_sm_max", self.v_sm_max, "> 1 pu")
        require(self.v_arm_min < 1.0, "v_arm_min", self.v_arm_min, "< 1 pu")
        require(isinstance(self.refcalc_every, int) and 1 <= self.refcalc_every <= 50,
               "refcalc_every", self.refcalc_every, "an integer in 1..50")
        require(isinstance(self.pinv_rcond, (int, float)) and 0.0 < self.pinv_rcond < 1.0,
               "pinv_rcond", self.pinv_rcond, "a number in (0, 1)")


def controller_params(
    params: MMCParams, op: OperatingPoint, cc: ControlConfig, delay_samples: int = 1,
) -> np.ndarray:
    """Build the controller parameter record (SI units) for :func:`controller_step`.

    Parameters
    ----------
    params : MMCParams
        Plant parameters (the controller uses the nominal ones, not the per-arm deviations).
    op : OperatingPoint
        Set-points.
    cc : ControlConfig
        Controller settings.
    delay_samples : int
        Computation delay the engine applies (used by the resonant phase-lead design).

    Returns
    -------
    ndarray
        One-element structured array of :data:`CONTROLLER_PARAMS`.
    """
    T = cc.T_s
    w = params.omega
    L_eq = params.L_s + params.L_arm / 2.0
    R_eq = params.R_s + params.R_arm / 2.0
    La, Ra = params.L_arm, params.R_arm + params.N * params.R_on
    rec = CONTROLLER_PARAMS.zeros()
    p = rec[0]
    vsm_nom = params.U_dc / params.N
    sets = resolve_method(cc.method).sets
    scalars = {
        "T_s": T, "P_ref": op.P * params.S_n, "Q_ref": op.Q * params.S_n,
        "i_lim": cc.i_lim * params.I_base, "I_max": cc.I_sum_max * params.I_base,
        "U_dc": params.U_dc, "Z_arm_re": params.Z_arm.real, "Z_arm_im": params.Z_arm.imag,
        "R_a": Ra, "E_t_ref": 6.0 * params.E_arm_nom,
        "U0_margin": cc.U0_margin * params.U_dc / 2.0,
        "U0_mode": 0 if cc.U0_mode == "paper" else 1,
        "I_dc_min": 0.01 * params.S_n / params.U_dc,
        "v_sm_max": cc.v_sm_max * vsm_nom, "v_arm_min": cc.v_arm_min * vsm_nom,
        "i_arm_max": cc.i_arm_max * _SQ2 * params.I_base, "om_margin": cc.om_margin,
        "om_time": cc.om_time, "N": params.N,
        "ff_zero": 1.0 if cc.feedforward_zero_sequence else 0.0,
        "vertical_on": 1 if cc.vertical_control else 0, "protection": 1 if cc.protection else 0,
        "I_base": params.I_base, "U_min": U_MIN_PU * params.U_base,
        "refcalc_every": cc.refcalc_every,
        "lim_headroom": 1 if cc.limiter == "headroom" else 0,
        "m_sets_u0": 1 if "U0" in sets else 0, "m_sets_idc": 1 if "I_dc" in sets else 0,
        "m_sets_uz": 1 if "U_z" in sets else 0,
    }
    for name, value in scalars.items():
        p[name] = value
    # the allowed AC additive current of each phase from the arm headroom (docs/transients.md)
    p["lim_par"][...] = headroom_params(
        params.U_dc, params.C_arm, w, params.Z_arm,
        cc.arm_overload * rated_arm_rms_current(params.S_n, params.U_dc, params.I_base),
        cc.limit_peak_frac * cc.i_arm_max * _SQ2 * params.I_base,
        params.E_arm_nom * (cc.v_arm_min + cc.limit_energy_margin) ** 2,
        params.E_arm_nom * (cc.v_sm_max - cc.limit_energy_margin) ** 2,
        cc.limit_volt_margin * vsm_nom, params.E_arm_nom)
    p["seq"][...] = seq_params(T, params.f_n)
    kp_pll, ki_pll = design_pll_pi(cc.f_pll)
    p["pll"][...] = pll_params(T, kp_pll, ki_pll, params.U_base, params.f_n)
    # grid current loop: plant L_eq di/dt = u_diff - u_g - R_eq i
    kp, ki = design_current_pi(L_eq, R_eq, cc.f_cc, T, delay_samples + 0.5)
    kr, phi = design_resonant_rl(L_eq, R_eq, kp, ki, T, params.f_n, cc.tau_res, delay_samples)
    p["cc"][...] = pir_params(kp, ki, T, [res_params(w, kr, T, phi)])
    # additive current loop: plant L_a di_sum/dt = v_c - R_a i_sum, v_c = (U_dc - u_sum)/2
    kp, ki = design_current_pi(La, Ra, cc.f_cc, T, delay_samples + 0.5)
    kr1, phi1 = design_resonant_rl(La, Ra, kp, ki, T, params.f_n, cc.tau_res, delay_samples)
    kr2, phi2 = design_resonant_rl(La, Ra, kp, ki, T, 2 * params.f_n, cc.tau_res,
                                   delay_samples)
    p["ac"][...] = pir_params(kp, ki, T, [res_params(w, kr1, T, phi1),
                                           res_params(2 * w, kr2, T, phi2)])
    p["notch"][...] = notch_cascade_params(T, params.f_n)
    p["pi_Et"][...] = pi_params(*design_energy_pi(cc.f_E_total), T)
    p["pi_Eh"][...] = pi_params(*design_energy_pi(cc.f_E_horizontal), T)
    # E_u - E_l changes at rate p_u - p_l = P_{u->l}: unit plant gain
    p["pi_Eul"][...] = pi_params(*design_energy_pi(cc.f_E_vertical), T)
    # U_diff^0DC: the paper's gains in the project's one PI (forward Euler, clamping), sampled
    # at the outer rate of the reference calculation
    p["pi_u0"][...] = pi_params(cc.U0_kp, cc.U0_ki, T * cc.refcalc_every)
    return rec


def frt_table_array(frt_table: np.ndarray | None) -> np.ndarray:
    """The fault-ride-through current table as the controller reads it.

    Parameters
    ----------
    frt_table : ndarray of shape (n, 3) or None
        ``[t_from, Re I_s+, Im I_s+]`` rows in s and pu (``mmcsim.faults.GridSchedule
        .frt_table``); NaN current = the P/Q references. None: no FRT set-point.

    Returns
    -------
    ndarray, shape (n, 3), C-contiguous float64
    """
    if frt_table is None:
        frt_table = np.array([[0.0, np.nan, np.nan]])
    frt_table = np.ascontiguousarray(frt_table, dtype=np.float64)
    require(frt_table.ndim == 2 and frt_table.shape[1] == 3, "frt_table", frt_table.shape,
           "an (n, 3) array [t_from, Re I_s+, Im I_s+]")
    return frt_table


def controller_initial_state(
    params: MMCParams, cpar: np.ndarray, ss: SteadyState, cc: ControlConfig
) -> np.ndarray:
    """Controller state of the phasor steady state ``ss`` (no start-up transient).

    Parameters
    ----------
    params : MMCParams
        Plant parameters.
    cpar : ndarray
        Parameter record from :func:`controller_params`.
    ss : SteadyState
        Plant steady state (``mmcsim.plant.steady.steady_state``).
    cc : ControlConfig
        Controller settings.

    Returns
    -------
    ndarray
        One-element structured array of :data:`CONTROLLER_STATE`.
    """
    rec = CONTROLLER_STATE.zeros()
    st = rec[0]
    p = cpar[0]
    T = cc.T_s
    w = params.omega
    th_prev = -w * T  # angle of the (virtual) previous sample; the first call is at t = 0
    for name, X in (("seq_ug", ss.U_g), ("seq_is", ss.I_s), ("seq_ud", ss.U_diff)):
        seq_preset(st[name], p["seq"], X.real, X.imag, 0.0, 0.0, 0.0, 0.0, th_prev)
    pll_preset(st["pll"], p["pll"], 0.0, w)
    Y = params.Z_eq * ss.I_s  # PR output in steady state: u_diff - u_g
    pir_preset(st["cc_a"], p["cc"], 0.0, np.array([Y]), 0.0)
    pir_preset(st["cc_b"], p["cc"], 0.0, np.array([-1j * Y]), 0.0)
    for k in range(3):
        pir_preset(st["ac"][k], p["ac"], 0.0, np.array([0j, 0j]), 0.0)
    # notch filters: preset to the mean, then run them over 0.2 s of the analytic steady-state
    # energy ripple before t = 0, so that their outputs start settled (no start-up transient)
    tw = -T * np.arange(int(round(0.2 / T)), 0, -1)
    Ew = ss.arm_energies(tw)
    legs = Ew[:, 0:3] + Ew[:, 3:6]
    signals = [
        (st["nf_Et"], Ew.sum(axis=1)), (st["nf_Eab"], legs[:, 0] - legs[:, 1]),
        (st["nf_Eac"], legs[:, 0] - legs[:, 2]),
    ] + [(st["nf_Eul"][k], Ew[:, k] - Ew[:, 3 + k]) for k in range(3)]
    for state, x in signals:
        sos_preset_dc(state, p["notch"], float(np.mean(x)))
        _run_sos(state, p["notch"], x)
    Ra = params.R_arm + params.N * params.R_on
    pi_preset(st["pi_Et"], p["pi_Et"], 6.0 * Ra * ss.I_dc**2)
    return rec


@njit(cache=True, _nrt=False)
def _run_sos(state, par, x):
    for v in x:
        sos_step(state, par, v)


@njit(cache=True, _nrt=False)
def _seq_phasors(state, par, xa, xb, xc, cos_theta, sin_theta, out):
    """Sequence phasors (+, -, 0) of one three-phase signal, referred to the angle theta."""
    seq_step(state, par, xa, xb, xc)
    seq_phasors_cs(state, cos_theta, sin_theta, out)
    return complex(out[0], out[1]), complex(out[2], out[3]), complex(out[4], out[5])


@njit(cache=True, _nrt=False)
def controller_step(cs, cp, frt, meas, t, out, method, m_in, m_par, m_state, m_out):
    """One sampling period of the controller (see the module docstring for the flow).

    Parameters
    ----------
    cs : record
        Controller state (:data:`CONTROLLER_STATE`), modified in place.
    cp : record
        Parameters (:data:`CONTROLLER_PARAMS`) from :func:`controller_params`.
    frt : ndarray, shape (n, 3)
        Fault-ride-through current table (:func:`frt_table_array`).
    meas : record
        Measurements (:data:`mmcsim.plant.signals.MEASUREMENTS`).
    t : float
        Time of this sample in s.
    out : record
        Output (:data:`mmcsim.control.signals.CONTROL_OUTPUT`): arm references, trip flag,
        trip cause, method error flag and the recorded signals ``out.sig``.
    method : int
        Address of the reference method's compiled kernel
        (:attr:`mmcsim.methods.compiled.MethodPointer.address`).
    m_in, m_out : record
        Its input (:data:`~mmcsim.methods.METHOD_INPUT`, written here at every update) and
        output (:data:`~mmcsim.methods.METHOD_OUTPUT`, held between updates).
    m_par, m_state : ndarray
        Its constants and its persistent state.
    """
    sig = out.sig
    T = cp.T_s
    U_dc = cp.U_dc
    Z_arm = complex(cp.Z_arm_re, cp.Z_arm_im)
    N = cp.N

    # ---- 1. sequences and PLL (phasors referred to the PLL angle of this sample)
    theta = cs.pll[PLL_THETA]
    omega = cs.pll[PLL_OMEGA]
    # e^{j theta} once for the three sequence extractions and the current reference below
    ej = complex(math.cos(theta), math.sin(theta))
    ua, ub, uc = meas.u_g[0], meas.u_g[1], meas.u_g[2]
    Ug_p, Ug_n, Ug_0 = _seq_phasors(cs.seq_ug, cp.seq, ua, ub, uc, ej.real, ej.imag, cs.seq_out)
    pll_step(cs.pll, cp.pll, Ug_p.real, Ug_p.imag)
    isa, isb, isc = meas.i_s[0], meas.i_s[1], meas.i_s[2]
    Is_p, Is_n, _ = _seq_phasors(cs.seq_is, cp.seq, isa, isb, isc, ej.real, ej.imag,
                                 cs.seq_out)

    # ---- 2. grid current reference (positive sequence, PLL frame)
    Is_ref = grid_current_reference(cp.P_ref, cp.Q_ref, _mag(Ug_p), cp.U_min, cp.i_lim, 3.0,
                                    frt_current_at(frt, t) * cp.I_base)

    # ---- 3. grid current control (stationary frame), output u_diff*
    iab_ref = _SQ2 * Is_ref * ej  # alpha + j beta of the positive-sequence reference
    i_al = (2.0 * isa - isb - isc) / 3.0
    i_be = (isb - isc) * _INV_SQ3
    v_al = pir_step(cs.cc_a, cp.cc, iab_ref.real - i_al)
    v_be = pir_step(cs.cc_b, cp.cc, iab_ref.imag - i_be)
    u0g = (ua + ub + uc) / 3.0
    ud = sig.u_diff_ref
    ud[0] = ua - (1.0 - cp.ff_zero) * u0g + v_al
    ud[1] = ub - (1.0 - cp.ff_zero) * u0g - 0.5 * v_al + _S120 * v_be
    ud[2] = uc - (1.0 - cp.ff_zero) * u0g - 0.5 * v_al - _S120 * v_be
    Ud_p, Ud_n, Ud_0 = _seq_phasors(cs.seq_ud, cp.seq, ud[0], ud[1], ud[2], ej.real, ej.imag,
                                    cs.seq_out)

    # ---- 4. energies, notch filters and the six energy regulators
    E = meas.E_arm
    Et = E[0] + E[1] + E[2] + E[3] + E[4] + E[5]
    leg0 = E[0] + E[3]
    leg1 = E[1] + E[4]
    leg2 = E[2] + E[5]
    Et_f = sos_step(cs.nf_Et, cp.notch, Et)
    Eab_f = sos_step(cs.nf_Eab, cp.notch, leg0 - leg1)
    Eac_f = sos_step(cs.nf_Eac, cp.notch, leg0 - leg2)
    Eul_f = sig.E_ul_f
    for k in range(3):
        Eul_f[k] = sos_step(cs.nf_Eul[k], cp.notch, E[k] - E[3 + k])
    P_t = pi_step(cs.pi_Et, cp.pi_Et, cp.E_t_ref - Et_f)
    P_ab = pi_step(cs.pi_Eab, cp.pi_Eh, -Eab_f)
    P_ac = pi_step(cs.pi_Eac, cp.pi_Eh, -Eac_f)
    P_ul = sig.P_ul_ref
    P_ul[:] = 0.0
    if cp.vertical_on != 0:
        frozen = cs.lim_prev > 0.5
        for k in range(3):
            if frozen:
                # anti-windup: while the AC additive references are at their limit the
                # vertical integrators hold (conditional integration)
                P_ul[k] = cp.pi_Eul[0] * (-Eul_f[k]) + cs.pi_Eul[k, 0]
            else:
                P_ul[k] = pi_step(cs.pi_Eul[k], cp.pi_Eul, -Eul_f[k])

    # ---- 5. DC additive current references
    P_ph = sig.P_ac_f
    # average power leaving each leg through its AC terminal, <u_diff^k i_s^k> =
    # Re(U_diff^k conj(I_s^k)), from the extracted sequence phasors: a notch filter on the
    # instantaneous product would settle in ~15 ms, during which a sag's power step lands in
    # the capacitors (0.5 pu for 15 ms is a quarter of the stored energy)
    for k in range(3):
        Udk = phase_phasor(Ud_p, Ud_n, k) + Ud_0
        Isk = phase_phasor(Is_p, Is_n, k)
        P_ph[k] = (Udk * Isk.conjugate()).real
    dP0 = (P_ab + P_ac) / 3.0
    dP1 = (-2.0 * P_ab + P_ac) / 3.0
    dP2 = (P_ab - 2.0 * P_ac) / 3.0
    I_dc = sig.I_dc_ref
    I_dc[0] = (P_ph[0] + P_t / 3.0 + dP0) / U_dc
    I_dc[1] = (P_ph[1] + P_t / 3.0 + dP1) / U_dc
    I_dc[2] = (P_ph[2] + P_t / 3.0 + dP2) / U_dc

    # ---- 6./7. the reference method and U_diff^0DC (outer rate)
    cnt = cs.outer_count
    cs.outer_count = (cnt + 1) % cp.refcalc_every
    if cnt == 0:
        # the bound uses the mean capacitor-voltage sum of the six arms: the ripple of each
        # arm is not in phase with its voltage demand, and the margin covers the remainder
        vs = meas.v_sum
        vmean_sum = (vs[0] + vs[1] + vs[2] + vs[3] + vs[4] + vs[5]) / 6.0
        # a method's zero-sequence U_z (applied since the last update) is part of every
        # phase's differential voltage in both bounds
        uz = m_out.U_z if cp.m_sets_uz == 1 else 0.0j
        cs.U0max = udiff0_bound(U_dc, Ud_p, Ud_n, cp.U0_margin, vmean_sum, uz)
        # the allowed AC additive current of each phase (refcalc.limiter, docs/transients.md):
        # the headroom the grid current, the DC additive currents and U_diff^0DC leave
        hd = cs.lim_head
        if cp.lim_headroom == 1:
            arm_mean_energies(Et_f, Eab_f, Eac_f, Eul_f, cs.lim_Ebar)
            ac_headroom(Ud_p, Ud_n, Is_p, Is_n, I_dc, cs.u0, cs.lim_Ebar, cp.lim_par, hd, uz)
        else:
            for k in range(3):
                hd[k] = cp.I_max
                hd[3 + k] = 0.0
        _method_input(m_in, m_out, cs, cp, meas, Ug_p, Ug_n, Ud_p, Ud_n, Ud_0, Is_p, Is_n,
                      Z_arm, P_ul, P_t, P_ab, P_ac, I_dc, omega, t)
        call_method_at(method, m_in, m_par, m_state, m_out)
        if not _outputs_finite(m_out, cp):
            out.error = 1.0
        if cp.m_sets_u0 == 1:
            u0 = m_out.U0  # within the bound (a value inside it passes unchanged)
            if u0 > cs.U0max:
                u0 = cs.U0max
            elif u0 < -cs.U0max:
                u0 = -cs.U0max
        elif cp.U0_mode == 0:
            u0 = pi_step_lim(cs.pi_u0, cp.pi_u0, udiff0_estimate(P_ul, I_dc, cp.I_dc_min),
                             -cs.U0max, cs.U0max)
        else:
            # the vertical power the method's AC currents leave undelivered
            u0 = pi_step_lim(cs.pi_u0, cp.pi_u0,
                             udiff0_estimate(m_out.P_und, I_dc, cp.I_dc_min), -cs.U0max,
                             cs.U0max)
        cs.u0 = u0
        cs.lim_prev = m_out.hold
    U0max = cs.U0max
    u0 = cs.u0
    # cumulative times at the controller rate, so the metrics do not depend on the recording
    if U0max > 0.0 and abs(u0) >= 0.99 * U0max:
        cs.t_U0_sat += T
    if m_out.limited > 0.5:
        cs.t_limited += T
    Isum_p = m_out.Isum_p
    Isum_n = m_out.Isum_n
    if cp.m_sets_idc == 1:
        for k in range(3):
            I_dc[k] = m_out.I_dc[k]
    Uz = 0.0j
    if cp.m_sets_uz == 1:
        Uz = m_out.U_z
        uz_t = _SQ2 * (Uz * ej).real  # the same in every phase
        for k in range(3):
            ud[k] += uz_t

    # ---- 8. additive current control
    isum_ref = sig.i_sum_ref
    for k in range(3):
        iac = _SQ2 * (phase_phasor(Isum_p, Isum_n, k) * ej).real
        isum_ref[k] = I_dc[k] + iac
        isum = 0.5 * (meas.i_arm[k] + meas.i_arm[3 + k])
        vc = pir_step(cs.ac[k], cp.ac, isum_ref[k] - isum) + cp.R_a * I_dc[k]
        usum = meas.u_dc - 2.0 * vc
        # ---- 9. arm references
        out.u_ref[k] = -ud[k] + 0.5 * usum - u0
        out.u_ref[3 + k] = ud[k] + 0.5 * usum + u0

    # ---- 10. protection
    trip = 0.0
    cause = 0.0
    om = False
    for j in range(6):
        vs = meas.v_sum[j]
        if out.u_ref[j] > (1.0 + cp.om_margin) * vs or out.u_ref[j] < -cp.om_margin * vs:
            om = True
    tmr = cs.om_timer
    if om:
        tmr += T
    else:
        tmr = max(0.0, tmr - 0.5 * T)
    cs.om_timer = tmr
    if cp.protection != 0:
        for j in range(6):
            if meas.v_max[j] > cp.v_sm_max:
                trip = 1.0
                cause = 1.0
                break
            if meas.v_sum[j] / N < cp.v_arm_min:
                trip = 1.0
                cause = 2.0
                break
            if abs(meas.i_arm[j]) > cp.i_arm_max:
                trip = 1.0
                cause = 3.0
                break
        if trip == 0.0 and tmr > cp.om_time:
            trip = 1.0
            cause = 4.0
    out.trip = trip
    out.cause = cause

    # ---- recorded signals (the arrays above were written in place)
    sig.theta = theta
    sig.omega_pll = omega
    sig.U_g_pos_re, sig.U_g_pos_im = Ug_p.real, Ug_p.imag
    sig.U_g_neg_re, sig.U_g_neg_im = Ug_n.real, Ug_n.imag
    sig.U_g_zero_re, sig.U_g_zero_im = Ug_0.real, Ug_0.imag
    sig.I_s_pos_re, sig.I_s_pos_im = Is_p.real, Is_p.imag
    sig.I_s_neg_re, sig.I_s_neg_im = Is_n.real, Is_n.imag
    sig.I_s_ref_re, sig.I_s_ref_im = Is_ref.real, Is_ref.imag
    sig.U_diff_pos_re, sig.U_diff_pos_im = Ud_p.real, Ud_p.imag
    sig.U_diff_neg_re, sig.U_diff_neg_im = Ud_n.real, Ud_n.imag
    sig.E_t_f = Et_f
    sig.E_ab_f = Eab_f
    sig.E_ac_f = Eac_f
    sig.P_t_ref = P_t
    sig.P_ab_ref = P_ab
    sig.P_ac_ref = P_ac
    sig.I_sum_pos_re, sig.I_sum_pos_im = Isum_p.real, Isum_p.imag
    sig.I_sum_neg_re, sig.I_sum_neg_im = Isum_n.real, Isum_n.imag
    sig.U0dc = u0
    sig.U_z_re, sig.U_z_im = Uz.real, Uz.imag
    sig.U0dc_max = U0max
    sig.refcalc_limited = m_out.limited
    sig.refcalc_sigma_min = m_out.sigma_min
    sig.refcalc_undelivered = m_out.undelivered
    sig.refcalc_singular = m_out.singular
    sig.om_timer = tmr
    sig.U0_saturated_time = cs.t_U0_sat
    sig.refcalc_limited_time = cs.t_limited
    for k in range(3):
        sig.I_max[k] = cs.lim_head[k]
        sig.lim_bind[k] = cs.lim_head[3 + k]
    sig.lim_scale = m_out.scale
    sig.lim_delivered = m_out.delivered


@njit(cache=True, inline="always", _nrt=False)
def _method_input(m_in, m_out, cs, cp, meas, Ug_p, Ug_n, Ud_p, Ud_n, Ud_0, Is_p, Is_n, Z_arm,
                  P_ul, P_t, P_ab, P_ac, I_dc, omega, t):
    """Write the reference method's input record for this update (mmcsim.methods)."""
    m_in.Ug_p = Ug_p
    m_in.Ug_n = Ug_n
    m_in.Ud_p = Ud_p
    m_in.Ud_n = Ud_n
    m_in.Ud_0 = Ud_0
    m_in.Is_p = Is_p
    m_in.Is_n = Is_n
    m_in.Z_arm = Z_arm
    for k in range(3):
        m_in.P_ul[k] = P_ul[k]
        m_in.I_dc[k] = I_dc[k]
        m_in.I_max[k] = cs.lim_head[k]
    m_in.P_t = P_t
    m_in.P_ab = P_ab
    m_in.P_ac = P_ac
    m_in.U0_max = cs.U0max
    m_in.U0 = cs.u0
    m_in.Isum_p_prev = m_out.Isum_p
    m_in.Isum_n_prev = m_out.Isum_n
    for j in range(6):
        m_in.v_sum[j] = meas.v_sum[j]
    m_in.U_dc = cp.U_dc
    m_in.omega = omega
    m_in.T = cp.T_s * cp.refcalc_every
    m_in.t = t


@njit(cache=True, inline="always", _nrt=False)
def _outputs_finite(o, cp):
    """True when every output of the method that the controller reads is finite.

    ``x * 0`` is 0 for a finite ``x`` and NaN otherwise, so one sum of them tests them all
    (a sum of the values themselves could overflow).
    """
    z = (o.Isum_p.real * 0.0 + o.Isum_p.imag * 0.0 + o.Isum_n.real * 0.0
         + o.Isum_n.imag * 0.0 + o.undelivered * 0.0 + o.sigma_min * 0.0 + o.limited * 0.0
         + o.hold * 0.0 + o.singular * 0.0 + o.scale * 0.0 + o.delivered * 0.0)
    if cp.U0_mode == 1:
        z += o.P_und[0] * 0.0 + o.P_und[1] * 0.0 + o.P_und[2] * 0.0
    if cp.m_sets_u0 == 1:
        z += o.U0 * 0.0
    if cp.m_sets_idc == 1:
        z += o.I_dc[0] * 0.0 + o.I_dc[1] * 0.0 + o.I_dc[2] * 0.0
    if cp.m_sets_uz == 1:
        z += o.U_z.real * 0.0 + o.U_z.imag * 0.0
    return z == 0.0

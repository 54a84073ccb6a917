r"""The paper's grid-following MMC controller (Fig. 2), compiled as one discrete-time step.

:func:`controller_step` reads as the block diagram, every sampling period ``T_s``
(``docs/control.md``); each block is a compiled function of its own, inlined into the step,
with records of its own for its state and its constants:

1. **Synchronisation** (:func:`~mmcsim.control.grid_side.synchronisation`): DSOGI sequence
   extraction of the grid voltage and the grid current, SRF-PLL on ``U_g+``. All phasors are
   referred to the PLL angle, so ``U_g+`` is real when locked.
2. **AC current reference** (:func:`~mmcsim.control.grid_side.ac_current_reference`) from
   ``P*``, ``Q*`` and ``|U_g+|`` only (positive sequence, ``I_s-* = 0``), limited in magnitude
   to ``i_lim``; a fault-ride-through set-point from the scenario's FRT table replaces it
   while it is defined.
3. **AC current control** (:func:`~mmcsim.control.grid_side.ac_current_control`) in the
   stationary frame: PI + resonant at ``omega`` on the alpha and beta errors, plus the
   measured grid voltage fed forward. Output ``u_diff*``, whose sequences
   (:func:`~mmcsim.control.grid_side.differential_sequences`) the blocks below use.
4. **Energy filters** (:func:`~mmcsim.control.energy.energy_filters`): E_t, E_{a->b},
   E_{a->c}, E_{u->l}^k from the measured arm energies, each through the 50 Hz + 100 Hz notch
   cascade.
5. **Energy loops**: six PI regulators give ``P_t*``
   (:func:`~mmcsim.control.energy.total_energy_control`), ``P_{a->b}*``, ``P_{a->c}*``
   (:func:`~mmcsim.control.energy.horizontal_energy_control`) and ``P_{u->l}^k*``
   (:func:`~mmcsim.control.energy.vertical_energy_control`).
6. **DC additive current references**
   (:func:`~mmcsim.control.energy.dc_additive_current_references`) ``I_sum^kDC* = (P_ac^k +
   P_t*/3 + dP^k) / U_dc`` with the per-phase AC power ``P_ac^k = Re(U_diff^k conj(I_s^k))``
   from the extracted sequence phasors and the zero-sum horizontal distribution ``dP``.
7. **The reference method** at the outer rate (:mod:`mmcsim.control.reference`): the
   U_diff^0DC bound that keeps the arm references in ``[0, v_Csum]``
   (:func:`~mmcsim.control.reference.udiff0_limit`) and the allowed AC additive current of
   each phase (:func:`~mmcsim.control.reference.ac_current_limits`, from
   :mod:`mmcsim.refcalc.limiter`) go into the method's input with the phasors and the power
   requests; the method (:mod:`mmcsim.methods`, the built-in number or the import path
   ``control.method``, called through the address of its compiled kernel,
   :func:`~mmcsim.control.reference.reference_method`) returns ``I_sum+``, ``I_sum-`` and, if
   it declares them, U_diff^0DC, the DC additive currents and a zero-sequence ``U_z``. A
   non-finite output stops the run with an error.
8. **U_diff^0DC loop** (:func:`~mmcsim.control.reference.udiff0_control`): the method's,
   clamped to the bound, if it sets it (Methods 0 and 5); else the paper's PI on the
   unregulated estimate ``-sum_k P_{u->l}^k* / (2 sum_k I_sum^kDC*)`` (or on the power the
   method leaves undelivered, ``U0_mode = "residual"``), saturated at the bound. Between
   updates the outputs are held (:func:`~mmcsim.control.reference.udiff0_applied`,
   :func:`~mmcsim.control.reference.method_outputs`).
9. **Additive current control**
   (:func:`~mmcsim.control.arm_side.additive_current_control`): PI + resonant at ``omega``
   and ``2 omega`` per phase (tracks DC and the fundamental, rejects the double-frequency
   circulating current); ``u_sum* = U_dc - 2 v_c*``.
10. **Arm references** (:func:`~mmcsim.control.arm_side.arm_voltage_references`)
    ``u_u* = -u_diff* + u_sum*/2 - U_diff^0DC``, ``u_l* = u_diff* + u_sum*/2 + U_diff^0DC``.
11. **Protection** (:func:`~mmcsim.control.arm_side.protection`): submodule over-voltage,
    arm-average under-voltage, arm over-current and sustained over-modulation trip the
    converter (``out.trip = 1``, cause in ``out.cause``).

Each block writes the recorded signals it computes (``out.sig``).

State and parameters are two records declared once (:data:`CONTROLLER_STATE`,
:data:`CONTROLLER_PARAMS`), made of the blocks' records: the step passes ``cs.sync`` and
``cp.sync`` to the synchronisation, and a block reads ``st.pll`` or ``par.pi_t``. Each
elementary block keeps the small array layout of its own module (:mod:`mmcsim.control.pi`,
``sequence``, ``pll``, ``resonant``, ``filters``). :class:`ControlConfig` designs every gain
from the plant parameters (:mod:`mmcsim.control.design`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from mmcsim._text import require
from mmcsim.control.arm_side import (
    ADDITIVE_PARAMS,
    ADDITIVE_STATE,
    PROTECTION_PARAMS,
    PROTECTION_STATE,
    additive_current_control,
    arm_voltage_references,
    protection,
)
from mmcsim.control.design import (
    design_current_pi,
    design_energy_pi,
    design_pll_pi,
    design_resonant_rl,
)
from mmcsim.control.energy import (
    ENERGY_FILTER_STATE,
    ENERGY_PARAMS,
    ENERGY_STATE,
    dc_additive_current_references,
    energy_filters,
    horizontal_energy_control,
    total_energy_control,
    vertical_energy_control,
)
from mmcsim.control.filters import notch_cascade_params, sos_preset_dc, sos_step
from mmcsim.control.grid_side import (
    AC_CURRENT_PARAMS,
    AC_CURRENT_REF_PARAMS,
    AC_CURRENT_STATE,
    SYNC_PARAMS,
    SYNC_STATE,
    ac_current_control,
    ac_current_reference,
    differential_sequences,
    synchronisation,
)
from mmcsim.control.pi import pi_params, pi_preset
from mmcsim.control.pll import pll_params, pll_preset
from mmcsim.control.reference import (
    REFCALC_PARAMS,
    REFCALC_STATE,
    U0_PARAMS,
    U0_STATE,
    ac_current_limits,
    held_zero_sequence,
    method_input,
    method_outputs,
    outer_rate_sample,
    reference_method,
    udiff0_applied,
    udiff0_control,
    udiff0_limit,
)
from mmcsim.control.resonant import pir_params, pir_preset, res_params
from mmcsim.control.sequence import seq_params, seq_preset
from mmcsim.methods import method_spec, resolve_method
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.plant.steady import SteadyState
from mmcsim.records import Record, Var
from mmcsim.refcalc.conditioning import U_MIN_PU
from mmcsim.refcalc.limiter import (
    LIM_PAR_SIZE,
    RULES,
    headroom_params,
    rated_arm_rms_current,
)
from mmcsim.refcalc.method5 import EPS_DEFAULT
from mmcsim.refcalc.udiff0 import KI_PAPER, KP_PAPER
from mmcsim.refcalc.vertical import RCOND

_SQ2 = math.sqrt(2.0)


# ------------------------------------------------------------------------------------------
# records: one per block group, in the order of the diagram
# ------------------------------------------------------------------------------------------
CONTROLLER_PARAMS = Record("controller parameters", [
    Var("T_s", "s", "sampling period"),
    Var("U_dc", "V", "DC voltage"),
    Var("lim_par", "", "parameters of the AC additive current limiter "
        "(refcalc.limiter.ac_headroom, headroom_params)", (LIM_PAR_SIZE,)),
    Var("sync", record=SYNC_PARAMS, description="sequence decomposition and PLL"),
    Var("I_s_ref", record=AC_CURRENT_REF_PARAMS, description="AC current reference"),
    Var("i_s", record=AC_CURRENT_PARAMS, description="AC current control"),
    Var("E", record=ENERGY_PARAMS, description="energy filters and loops"),
    Var("refcalc", record=REFCALC_PARAMS, description="AC additive current references"),
    Var("U0", record=U0_PARAMS, description="U_diff^0DC loop"),
    Var("i_sum", record=ADDITIVE_PARAMS, description="additive current control"),
    Var("prot", record=PROTECTION_PARAMS, description="protection"),
], doc="constants of the paper's controller (built by controller_params)")

CONTROLLER_STATE = Record("controller state", [
    Var("sync", record=SYNC_STATE, description="sequence decomposition and PLL"),
    Var("i_s", record=AC_CURRENT_STATE, description="AC current control"),
    Var("E_f", record=ENERGY_FILTER_STATE, description="energy filters"),
    Var("E", record=ENERGY_STATE, description="energy loops"),
    Var("refcalc", record=REFCALC_STATE, description="AC additive current references"),
    Var("U0", record=U0_STATE, description="U_diff^0DC loop"),
    Var("i_sum", record=ADDITIVE_STATE, description="additive current control"),
    Var("prot", record=PROTECTION_STATE, description="protection"),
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
    blocks = {
        None: {"T_s": T, "U_dc": params.U_dc},
        "I_s_ref": {"P_ref": op.P * params.S_n, "Q_ref": op.Q * params.S_n,
                    "i_lim": cc.i_lim * params.I_base, "U_min": U_MIN_PU * params.U_base,
                    "I_base": params.I_base},
        "i_s": {"ff_zero": 1.0 if cc.feedforward_zero_sequence else 0.0},
        "E": {"E_t_ref": 6.0 * params.E_arm_nom, "vertical_on": 1 if cc.vertical_control else 0},
        "refcalc": {"every": cc.refcalc_every, "headroom": 1 if cc.limiter == "headroom" else 0,
                    "I_max": cc.I_sum_max * params.I_base, "Z_arm_re": params.Z_arm.real,
                    "Z_arm_im": params.Z_arm.imag, "sets_I_dc": 1 if "I_dc" in sets else 0,
                    "sets_U_z": 1 if "U_z" in sets else 0},
        "U0": {"margin": cc.U0_margin * params.U_dc / 2.0,
               "mode": 0 if cc.U0_mode == "paper" else 1,
               "I_dc_min": 0.01 * params.S_n / params.U_dc,
               "from_method": 1 if "U0" in sets else 0},
        "i_sum": {"R_a": Ra},
        "prot": {"v_sm_max": cc.v_sm_max * vsm_nom, "v_arm_min": cc.v_arm_min * vsm_nom,
                 "i_arm_max": cc.i_arm_max * _SQ2 * params.I_base, "om_margin": cc.om_margin,
                 "om_time": cc.om_time, "N": params.N, "on": 1 if cc.protection else 0},
    }
    for block, scalars in blocks.items():
        r = p if block is None else p[block]
        for name, value in scalars.items():
            r[name] = value
    # the allowed AC additive current of each phase from the arm headroom (docs/transients.md)
    p["lim_par"][...] = headroom_params(
        params.U_dc, params.C_arm, w, params.Z_arm,
        cc.arm_overload * rated_arm_rms_current(params.S_n, params.U_dc, params.I_base),
        cc.limit_peak_frac * cc.i_arm_max * _SQ2 * params.I_base,
        params.E_arm_nom * (cc.v_arm_min + cc.limit_energy_margin) ** 2,
        params.E_arm_nom * (cc.v_sm_max - cc.limit_energy_margin) ** 2,
        cc.limit_volt_margin * vsm_nom, params.E_arm_nom)
    p["sync"]["seq"][...] = seq_params(T, params.f_n)
    kp_pll, ki_pll = design_pll_pi(cc.f_pll)
    p["sync"]["pll"][...] = pll_params(T, kp_pll, ki_pll, params.U_base, params.f_n)
    # grid current loop: plant L_eq di/dt = u_diff - u_g - R_eq i
    kp, ki = design_current_pi(L_eq, R_eq, cc.f_cc, T, delay_samples + 0.5)
    kr, phi = design_resonant_rl(L_eq, R_eq, kp, ki, T, params.f_n, cc.tau_res, delay_samples)
    p["i_s"]["pir"][...] = pir_params(kp, ki, T, [res_params(w, kr, T, phi)])
    # additive current loop: plant L_a di_sum/dt = v_c - R_a i_sum, v_c = (U_dc - u_sum)/2
    kp, ki = design_current_pi(La, Ra, cc.f_cc, T, delay_samples + 0.5)
    kr1, phi1 = design_resonant_rl(La, Ra, kp, ki, T, params.f_n, cc.tau_res, delay_samples)
    kr2, phi2 = design_resonant_rl(La, Ra, kp, ki, T, 2 * params.f_n, cc.tau_res,
                                   delay_samples)
    p["i_sum"]["pir"][...] = pir_params(kp, ki, T, [res_params(w, kr1, T, phi1),
                                                    res_params(2 * w, kr2, T, phi2)])
    E = p["E"]
    E["notch"][...] = notch_cascade_params(T, params.f_n)
    E["pi_t"][...] = pi_params(*design_energy_pi(cc.f_E_total), T)
    E["pi_h"][...] = pi_params(*design_energy_pi(cc.f_E_horizontal), T)
    # E_u - E_l changes at rate p_u - p_l = P_{u->l}: unit plant gain
    E["pi_ul"][...] = pi_params(*design_energy_pi(cc.f_E_vertical), T)
    # U_diff^0DC: the paper's gains in the project's one PI (forward Euler, clamping), sampled
    # at the outer rate of the reference calculation
    p["U0"]["pi"][...] = pi_params(cc.U0_kp, cc.U0_ki, T * cc.refcalc_every)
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
    sync = st["sync"]
    for name, X in (("u_g", ss.U_g), ("i_s", ss.I_s), ("u_diff", ss.U_diff)):
        seq_preset(sync[name], p["sync"]["seq"], X.real, X.imag, 0.0, 0.0, 0.0, 0.0, th_prev)
    pll_preset(sync["pll"], p["sync"]["pll"], 0.0, w)
    Y = params.Z_eq * ss.I_s  # PR output in steady state: u_diff - u_g
    pir_preset(st["i_s"]["alpha"], p["i_s"]["pir"], 0.0, np.array([Y]), 0.0)
    pir_preset(st["i_s"]["beta"], p["i_s"]["pir"], 0.0, np.array([-1j * Y]), 0.0)
    for k in range(3):
        pir_preset(st["i_sum"]["pir"][k], p["i_sum"]["pir"], 0.0, np.array([0j, 0j]), 0.0)
    # notch filters: preset to the mean, then run them over 0.2 s of the analytic steady-state
    # energy ripple before t = 0, so that their outputs start settled (no start-up transient)
    tw = -T * np.arange(int(round(0.2 / T)), 0, -1)
    Ew = ss.arm_energies(tw)
    legs = Ew[:, 0:3] + Ew[:, 3:6]
    nf = st["E_f"]
    notch = p["E"]["notch"]
    signals = [
        (nf["E_t"], Ew.sum(axis=1)), (nf["E_ab"], legs[:, 0] - legs[:, 1]),
        (nf["E_ac"], legs[:, 0] - legs[:, 2]),
    ] + [(nf["E_ul"][k], Ew[:, k] - Ew[:, 3 + k]) for k in range(3)]
    for state, x in signals:
        sos_preset_dc(state, notch, float(np.mean(x)))
        _run_sos(state, notch, x)
    Ra = params.R_arm + params.N * params.R_on
    pi_preset(st["E"]["E_t"], p["E"]["pi_t"], 6.0 * Ra * ss.I_dc**2)
    return rec


@njit(cache=True, _nrt=False)
def _run_sos(state, par, x):
    for v in x:
        sos_step(state, par, v)


@njit(cache=True, _nrt=False)
def controller_step(cs, cp, frt, meas, t, out, method, m_in, m_par, m_state, m_out):
    """One sampling period of the controller: the blocks of Fig. 2 in the order of the signals.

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
    u_diff = sig.u_diff_ref
    I_dc = sig.I_dc_ref
    P_ul = sig.P_ul_ref

    # grid side: phasors in the PLL frame, I_s+*, u_diff*
    ej, omega, Ug_p, Ug_n, Is_p, Is_n = synchronisation(cs.sync, cp.sync, meas.u_g, meas.i_s,
                                                        sig)
    Is_ref = ac_current_reference(cp.I_s_ref, frt, t, Ug_p, sig)
    ac_current_control(cs.i_s, cp.i_s, meas.u_g, meas.i_s, Is_ref, ej, u_diff)
    Ud_p, Ud_n, Ud_0 = differential_sequences(cs.sync, cp.sync, u_diff, ej, sig)

    # energies: filters, the six loops, the DC additive current references
    Et_f, Eab_f, Eac_f = energy_filters(cs.E_f, cp.E, meas.E_arm, sig)
    P_t = total_energy_control(cs.E, cp.E, Et_f, sig)
    P_ab, P_ac = horizontal_energy_control(cs.E, cp.E, Eab_f, Eac_f, sig)
    vertical_energy_control(cs.E, cp.E, sig.E_ul_f, cs.refcalc.hold, P_ul)
    dc_additive_current_references(cp.U_dc, Ud_p, Ud_n, Ud_0, Is_p, Is_n, P_t, P_ab, P_ac,
                                   sig.P_ac_f, I_dc)

    # AC additive current references and U_diff^0DC, at the outer rate
    if outer_rate_sample(cs.refcalc, cp.refcalc):
        U_z = held_zero_sequence(cp.refcalc, m_out)
        udiff0_limit(cs.U0, cp.U0, cp.U_dc, meas.v_sum, Ud_p, Ud_n, U_z)
        ac_current_limits(cs.refcalc, cp.refcalc, cp.lim_par, Ud_p, Ud_n, Is_p, Is_n, I_dc,
                          cs.U0.U0, Et_f, Eab_f, Eac_f, sig.E_ul_f, U_z)
        method_input(m_in, m_out, cs, cp, meas.v_sum, Ug_p, Ug_n, Ud_p, Ud_n, Ud_0, Is_p, Is_n,
                     P_t, P_ab, P_ac, P_ul, I_dc, omega, t)
        reference_method(cs.refcalc, cp.refcalc, cp.U0, method, m_in, m_par, m_state, m_out,
                         out)
        udiff0_control(cs.U0, cp.U0, m_out, P_ul, I_dc)
    U0 = udiff0_applied(cs.U0, cp.T_s, sig)
    Isum_p, Isum_n = method_outputs(cs.refcalc, cp.refcalc, cp.T_s, m_out, ej, I_dc, u_diff,
                                    sig)

    # arm side: u_sum*, the arm references, the trips
    additive_current_control(cs.i_sum, cp.i_sum, meas.i_arm, meas.u_dc, I_dc, Isum_p, Isum_n,
                             ej, sig.i_sum_ref)
    arm_voltage_references(u_diff, cs.i_sum.u_sum, U0, out.u_ref)
    protection(cs.prot, cp.prot, cp.T_s, meas, out)

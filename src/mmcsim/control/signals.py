"""What a controller hands to the engine every sample, declared once.

:data:`CONTROLLER_SIGNALS` is the record of the paper's controller's recorded internal signals
(held by the engine between samples and recorded with the plant signals);
:data:`CONTROL_OUTPUT` is the record a controller step writes: the six arm voltage references,
the trip request and cause, and the signals. Phasors are RMS, in the PLL frame (``U_g+`` real
when locked), as two real signals ``<name>_re`` and ``<name>_im``.
"""

from __future__ import annotations

from mmcsim.records import Record, Var

#: Trip cause codes a controller writes into ``out.cause``; 0 = none.
TRIP_CAUSES = {
    0: "",
    1: "submodule capacitor overvoltage",
    2: "arm capacitor under-voltage",
    3: "arm overcurrent",
    4: "sustained overmodulation",
    5: "AC overcurrent",
}


def _phasor(name: str, unit: str, what: str, symbol: str) -> list[Var]:
    return [Var(f"{name}_re", unit, f"{symbol} phasor, re ({what})", rate="control"),
            Var(f"{name}_im", unit, f"{symbol} phasor, im ({what})", rate="control")]


def _c(name: str, unit: str, description: str, shape: tuple[int, ...] = ()) -> Var:
    return Var(name, unit, description, shape, rate="control")


CONTROLLER_SIGNALS = Record("controller signals", [
    _c("theta", "rad", "PLL angle"),
    _c("omega_pll", "rad/s", "PLL frequency"),
    *_phasor("U_g_pos", "V", "grid voltage, positive sequence", "U_g+"),
    *_phasor("U_g_neg", "V", "grid voltage, negative sequence", "U_g-"),
    *_phasor("U_g_zero", "V", "grid voltage, zero sequence", "U_g0"),
    *_phasor("I_s_pos", "A", "grid current, positive sequence", "I_s+"),
    *_phasor("I_s_neg", "A", "grid current, negative sequence", "I_s-"),
    *_phasor("I_s_ref", "A", "grid current reference, positive sequence", "I_s+ reference"),
    *_phasor("U_diff_pos", "V", "differential voltage reference, positive sequence",
             "U_diff+"),
    *_phasor("U_diff_neg", "V", "differential voltage reference, negative sequence",
             "U_diff-"),
    _c("E_t_f", "J", "total energy, filtered"),
    _c("E_ab_f", "J", "horizontal energy E_a->b, filtered"),
    _c("E_ac_f", "J", "horizontal energy E_a->c, filtered"),
    _c("E_ul_f", "J", "vertical energy E_u->l, filtered", (3,)),
    _c("P_t_ref", "W", "total power reference"),
    _c("P_ab_ref", "W", "horizontal power reference a->b"),
    _c("P_ac_ref", "W", "horizontal power reference a->c"),
    _c("P_ul_ref", "W", "vertical power reference", (3,)),
    _c("P_ac_f", "W", "AC power of each leg, Re(U_diff^k conj(I_s^k))", (3,)),
    _c("I_dc_ref", "A", "DC additive current reference", (3,)),
    *_phasor("I_sum_pos", "A", "AC additive current reference, positive sequence", "I_sum+"),
    *_phasor("I_sum_neg", "A", "AC additive current reference, negative sequence", "I_sum-"),
    _c("U0dc", "V", "U_diff^0DC"),
    *_phasor("U_z", "V", "zero-sequence differential voltage a reference method adds, "
             "fundamental", "U_z"),
    _c("U0dc_max", "V", "U_diff^0DC bound"),
    _c("refcalc_limited", "1", "AC additive references limited (0/1)"),
    _c("refcalc_sigma_min", "V", "smallest singular value of the method matrix"),
    _c("refcalc_undelivered", "W", "undelivered vertical power"),
    _c("refcalc_singular", "1", "reference matrix singular (0/1)"),
    _c("i_sum_ref", "A", "additive current reference", (3,)),
    _c("u_diff_ref", "V", "differential voltage reference", (3,)),
    _c("om_timer", "s", "over-modulation timer"),
    _c("U0_saturated_time", "s", "cumulative time U_diff^0DC sits at its bound"),
    _c("refcalc_limited_time", "s", "cumulative time the AC additive references are limited"),
    # AC additive current limiter (refcalc.limiter, docs/transients.md)
    _c("I_max", "A", "allowed AC additive current of each phase (RMS)", (3,)),
    _c("lim_bind", "", "binding constraint of the allowed current (refcalc.limiter."
       "BIND_NAMES)", (3,)),
    _c("lim_scale", "1", "scale factor of the limited AC additive references"),
    _c("lim_delivered", "1", "fraction of the vertical power request delivered"),
], doc="internal signals of the paper's controller, recorded at the controller rate")

CONTROL_OUTPUT = Record("control output", [
    Var("u_ref", "V", "arm voltage reference", (6,), rate="control"),
    Var("trip", "1", "trip request (1 = trip the converter)", rate="control"),
    Var("cause", "", "trip cause code (TRIP_CAUSES)", rate="control"),
    Var("error", "1", "1 = the reference method returned a non-finite output (the run stops "
        "with an error, not a trip)", rate="control"),
    Var("sig", record=CONTROLLER_SIGNALS, rate="control"),
], doc="what a controller step writes; the engine holds it (ZOH, optional delay)")

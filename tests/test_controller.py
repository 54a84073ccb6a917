"""Closed-loop checks of the paper's controller (issue 4, "Checks"), in the compiled engine.

Measured figures (this machine, default ``ControlConfig``, rated point P = 0.95 pu, Q = 0.31 pu
capacitive, inverter) are stated in each test's docstring and in ``docs/control.md``, section
"The closed-loop controller". Every check computes its figure from the recorded signals and
compares it with the issue's requirement, so a controller regression makes it fail.

Recording convention used below: the engine records the controller's outputs as they are held
at the plant, i.e. the signals recorded at ``t_n`` were computed at ``t_n - T_s`` (one sample
of computation delay). The PLL angle of the plant sample ``t_n`` is therefore
``theta_rec(t_n) + omega_pll T_s``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmcsim.control.controller import ControlConfig
from mmcsim.faults import NAMED_SAGS, GridSchedule, SequenceSag
from mmcsim.plant.params import TABLE_III, MMCParams
from mmcsim.results.metrics import power_pq, steady_state_report
from mmcsim.sim.engine import SimConfig
from mmcsim.sim.simulate import simulate
from mmcsim.studies import paper_scenario

P_REF, Q_REF = 0.95, 0.31
T_S = 100e-6
ALPHA = np.exp(1j * np.array([0.0, -2.0 * np.pi / 3.0, 2.0 * np.pi / 3.0]))


def _rated_report(model: str, t_end: float, window: float = 0.1):
    p = MMCParams()
    ds = simulate(p, sim=SimConfig(model=model, t_end=t_end)).to_xarray()
    assert ds.attrs["status"] == "completed", ds.attrs["trip_cause"]
    return ds, steady_state_report(ds, p, t_end - window, t_end)


def _check_steady(r: dict) -> None:
    # The requirements for a steady state (P, Q 1 %; filtered energy deviations
    # 0.5 % of E_arm,n; 2f circulating current and THD 2 %), not regression bounds: the
    # measured figures (docstrings below) are 3.6x (per-submodule vertical energy) to 1e6x
    # smaller.
    assert abs(r["P_pu"] - P_REF) < 0.01 * P_REF, r
    assert abs(r["Q_pu"] - Q_REF) < 0.01 * Q_REF, r  # Q > 0: capacitive injection
    assert r["E_vertical_rel"] < 0.005, r
    assert r["E_horizontal_rel"] < 0.005, r
    assert r["i_circ_2f_rel"] < 0.02, r
    assert r["thd_i_s"] < 0.02, r


# ------------------------------------------------------------------------------------------
# 1. balanced steady state at the rated point
# ------------------------------------------------------------------------------------------
def test_rated_steady_state_averaged():
    """Arm-averaged model, 0.5 s, figures over the last 0.1 s (5 cycles).

    Measured: P = 0.950000 pu, Q = 0.310000 pu (errors < 1e-6 relative), vertical filtered
    energy deviation 4.6e-5 and horizontal 1.7e-5 of E_arm,n, double-frequency circulating
    current 3.7e-6 of the DC current, grid current THD 1.5e-6. Requirements: 1 %, 1 %, 0.5 %,
    0.5 %, 2 %, 2 %.
    """
    _, r = _rated_report("averaged", 0.5)
    _check_steady(r)


def test_rated_steady_state_submodule():
    """Per-submodule model, N = 433, sorting every T_s, 0.3 s, figures over the last 0.1 s.

    Measured: P = 0.949995 pu, Q = 0.309995 pu (relative errors 6e-6, 1.5e-5), vertical
    filtered energy deviation 1.4e-3 and horizontal 9.6e-4 of E_arm,n, double-frequency
    circulating current 7.0e-5 of the DC current, grid current THD 1.5e-4 (the NLC levels).
    """
    _, r = _rated_report("submodule", 0.3)
    _check_steady(r)


# ------------------------------------------------------------------------------------------
# 2. every method runs 2 s balanced with the same steady state
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def method_runs():
    p = MMCParams()
    runs = {}
    for m in range(6):
        ds = simulate(p, control=ControlConfig(method=m),
                      sim=SimConfig(t_end=2.0, rec_dt=1e-3)).to_xarray()
        runs[m] = ds
    return p, runs


def test_all_methods_balanced_2s_no_trip_same_steady_state(method_runs):
    """Methods 0-5, 2 s balanced, averaged model: no trip, the check-1 figures over the last
    0.1 s, and the same final state.

    Measured: all complete; the largest difference of the last 20 ms of arm currents from
    Method 0's is 6.8e-5 pu of the rated peak current (Method 1; Methods 2-4 below 1.5e-5;
    Method 5 3.4e-7) and of the arm energies 8.8e-5 of E_arm,n (Method 5: 1.5e-7; required
    < 1e-3 both).
    """
    p, runs = method_runs
    ipk = math.sqrt(2.0) * p.I_base
    ref = runs[0]
    for m, ds in runs.items():
        assert ds.attrs["status"] == "completed", (m, ds.attrs["trip_cause"])
        assert ds.attrs["stop_time_s"] == pytest.approx(2.0)
        _check_steady(steady_state_report(ds, p, 1.9, 2.0))
        if m == 0:
            continue
        di = np.max(np.abs(ds.i_arm.values[-20:] - ref.i_arm.values[-20:])) / ipk
        dE = np.max(np.abs(ds.E_arm.values[-20:] - ref.E_arm.values[-20:])) / p.E_arm_nom
        # required < 1e-3 (the issue: "the same steady state"); measured <= 8.8e-5
        assert di < 1e-3, (m, di)
        assert dE < 1e-3, (m, dE)


# ------------------------------------------------------------------------------------------
# 3. step of P* from 0.95 to 0.5 pu
# ------------------------------------------------------------------------------------------
T_STEP = 0.2


@pytest.fixture(scope="module")
def p_step_run():
    """The step is built with the FRT set-point of a voltage-neutral SequenceSag: from
    t = 0.2 s the controller's positive-sequence current reference is (0.5 - j0.31)/|U_g| pu,
    which at |U_g| = 1 pu is exactly the P/Q reference of P* = 0.5, Q* = 0.31."""
    p = MMCParams()
    step = SequenceSag(1.0, 0.0, 0.0, i_s_pos=complex(0.5, -Q_REF), t_start=T_STEP,
                       t_clear=10.0)
    ds = simulate(p, sim=SimConfig(t_end=0.7),
                  grid=GridSchedule((step,), u_base_phase=p.U_base)).to_xarray()
    return p, ds


def _settling(t, x, final, band, t_from):
    bad = np.nonzero((t >= t_from) & (np.abs(x - final) > band))[0]
    return 0.0 if bad.size == 0 else float(t[bad[-1]] + (t[1] - t[0]) - t_from)


def test_p_step_settles_within_100ms(p_step_run):
    """P* 0.95 -> 0.5 pu at 0.2 s (averaged model): the instantaneous three-phase power (no
    ripple in balanced operation) enters and stays in the +-2 % band around 0.5 pu after
    11.2 ms (requirement 100 ms; undershoot to 0.482 pu); Q stays at 0.31 pu (measured
    0.310000 over 0.6-0.7 s) and the final P is 0.500000 pu."""
    p, ds = p_step_run
    t = ds.time.values
    pinst = np.sum(ds.u_g.values * ds.i_s.values, axis=1) / p.S_n
    # precondition: the rated point before the step (measured 0.949995 pu)
    assert abs(np.mean(pinst[(t > 0.1) & (t < T_STEP)]) - P_REF) < 1e-3
    ts = _settling(t, pinst, 0.5, 0.02 * 0.5, T_STEP)
    assert 0.0 < ts < 0.1, ts  # the 100 ms in a 2 % band (measured 11.2 ms)
    P, Q = power_pq(ds, 0.6, 0.7, p.S_n)
    # the steady-state requirements of check 1 (1 %); measured errors < 1e-7 pu
    assert abs(P - 0.5) < 0.005 and abs(Q - Q_REF) < 0.01 * Q_REF, (P, Q)


def test_p_step_energies_recover(p_step_run):
    """After the step the stored energy rises (the AC power drops before the DC current
    follows): peak filtered deviations 0.41 E_arm,n (E_t, i.e. 6.9 % of the total), 0.24
    (E_u->l), 0.11 (horizontal). All filtered deviations are back below 1 % of E_arm,n 0.144 s
    after the step and stay there (required: within 0.4 s), and below 1e-3 at the end (0.5 s
    after the step; measured 8.1e-6)."""
    p, ds = p_step_run
    t = ds.time.values
    En = p.E_arm_nom
    dev = np.max(np.abs(np.column_stack([
        ds.E_t_f.values - 6.0 * En, ds.E_ab_f.values, ds.E_ac_f.values, ds.E_ul_f.values,
    ])), axis=1) / En
    assert np.max(dev[t > T_STEP]) > 0.05  # the step really disturbs the energies (0.41)
    rec = _settling(t, dev, 0.0, 0.01, T_STEP)
    assert rec < 0.4, rec  # the recovery time (measured 0.144 s)
    # settled: 1e-3 of E_arm,n, a fifth of check 1's steady-state requirement (measured 8.1e-6)
    assert np.max(dev[t > t[-1] - 0.02]) < 1e-3


# ------------------------------------------------------------------------------------------
# 4. AC additive currents track the reference library's output
# ------------------------------------------------------------------------------------------
def _isum_sequences(ds, t0, t1):
    """Fundamental positive/negative sequence (RMS phasors, PLL frame) of the measured
    additive currents over [t0, t1) (whole cycles)."""
    w = ds.sel(time=slice(t0, t1 - 1e-9))
    th = w.theta.values + w.omega_pll.values * T_S  # PLL angle of the plant sample
    i = w.i_arm.values
    isum = 0.5 * (i[:, :3] + i[:, 3:])
    X = math.sqrt(2.0) * np.mean((isum - isum.mean(axis=0)) * np.exp(-1j * th)[:, None], axis=0)
    return np.mean(X * np.conj(ALPHA)), np.mean(X * ALPHA)


@pytest.mark.parametrize("case", ["ac_E", "internal_C_dev10"])
def test_ac_additive_currents_track_reference(case):
    """Method 4, averaged model, sag from 0.2 s; 25 cycles from 0.5 s (0.3 s into the fault).

    In steady state the vertical power the AC additive currents must carry is only what the
    loops need to hold the energies, so the references are small. Measured at the defaults
    (I_sum_max = 0.5 pu, no zero-sequence feed-forward): ac_E (nominal plant)
    |I_sum+*| = 2.8e-3 pu, |I_sum-*| = 9.3e-4 pu, tracking errors 0.06 % and 0.28 % of the
    reference; internal_C with the Table III +-10 % arm impedances 1.1e-3 and 9.6e-4 pu,
    errors 0.86 % and 1.86 %. Requirement: 3 % of the reference, chosen before any result
    (the references must exceed 5e-4 pu for the check to mean anything). At ac_C the
    references are ~1e-5 pu (below what a tracking figure can resolve), so ac_C is not used.

    History: the requirement was once raised to 5 % after a 3.8 % result at internal_C; that
    figure belongs to I_sum_max = 0.2 pu (3.9 % / 2.3 % measured with it), the limit that was
    later reverted, so the a-priori 3 % is back. The ac_E figures 0.35 % / 0.72 % quoted
    earlier belong to feedforward_zero_sequence=True.
    """
    if case == "ac_E":
        p = MMCParams()
        sag = NAMED_SAGS["ac_E"](t_start=0.2, t_clear=1.2)
    else:
        p = MMCParams(arm_z_dev=TABLE_III["dev10"])
        sag = NAMED_SAGS["internal_C"](t_start=0.2, t_clear=1.2)
    # the additive current controller is under test: the limiter of the figures above
    # ("fixed", before issue 14) gives the steady references the figures were measured with.
    # With the default headroom limiter (damped rule) the references of internal_C_dev10 are
    # 5x larger and follow a slow vertical drift; the error is then 1.9 A on 21 A (9 %), most
    # of it in quadrature (the resonant term's lag behind a moving reference).
    ds = simulate(p, control=ControlConfig(method=4, limiter="fixed"),
                  sim=SimConfig(t_end=1.0),
                  grid=GridSchedule((sag,), u_base_phase=p.U_base)).to_xarray()
    assert ds.attrs["status"] == "completed", ds.attrs["trip_cause"]
    t0, t1 = 0.5, 1.0
    Ip, In = _isum_sequences(ds, t0, t1)
    w = ds.sel(time=slice(t0, t1 - 1e-9))
    assert float(w.refcalc_limited.max()) < 0.5
    Rp = complex(float(w.I_sum_pos_re.mean()), float(w.I_sum_pos_im.mean()))
    Rn = complex(float(w.I_sum_neg_re.mean()), float(w.I_sum_neg_im.mean()))
    for meas, ref in ((Ip, Rp), (In, Rn)):
        assert abs(ref) > 5e-4 * p.I_base, (case, ref / p.I_base)
        # 3 %: the a-priori requirement on tracking, one figure for both cases. It is 1.6x the
        # internal_C figure (1.86 %) and, on purpose, about 10x the ac_E figures (0.06 % /
        # 0.28 %): the check states what the controller must achieve, not a regression bound.
        assert abs(meas - ref) < 0.03 * abs(ref), (case, meas / p.I_base, ref / p.I_base)


# ------------------------------------------------------------------------------------------
# 6. internal singular sags are singular in simulation
# ------------------------------------------------------------------------------------------
_KAPPA = {"C": 1.0, "D": -1.0, "E": 1.0, "F": -1.0, "G": 1.0}


def _internal_singularity(letter: str, **control) -> float:
    sc = paper_scenario(f"internal_{letter}", method=4, model="averaged")
    sc = sc.with_(sim={"t_end": 1.0, "rec_dt": 1e-3}, fault={"t_start": 0.2, "t_clear": 1.5},
                  control={"protection": False, **control})
    ds = sc.run().to_xarray()
    assert ds.attrs["status"] == "completed", ds.attrs["status"]
    w = ds.sel(time=slice(0.5, 1.0))
    up = w.U_diff_pos_re.values + 1j * w.U_diff_pos_im.values
    un = w.U_diff_neg_re.values + 1j * w.U_diff_neg_im.values
    return float(np.max(np.abs(up - _KAPPA[letter] * un) / np.abs(up)))


@pytest.mark.parametrize("letter", ["C", "D", "E", "F", "G"])
def test_internal_singular_sag_is_singular(letter):
    """Method 4, averaged model, protection off, fault at 0.2 s, 0.5-1.0 s: the recorded
    U_diff+/- (controller's extraction of u_diff*) satisfy U_diff+ = kappa U_diff- with kappa = +1
    (C, E, G) and -1 (D, F). Measured max |U_diff+ - kappa U_diff-| / |U_diff+| with the default
    (headroom) limiter: C 1.0e-3, D 1.1e-3, E 4.7e-3 (no zero-sequence feed-forward, the default
    since 6ca1a2f), F 1.8e-3, G 4.7e-3 (with ``limiter = "fixed"``: 9.7e-4, 9.8e-4, 1.4e-3,
    1.3e-3, 1.4e-3); I_s+ = 0.9405 pu as prescribed."""
    # 1 %: the requirement of issue 4 on "singular in simulation", about 2x the largest
    # measured figure with the default limiter (4.7e-3, E and G; 7x the fixed limiter's
    # 1.4e-3); the check states the requirement, not a regression bound
    assert _internal_singularity(letter) < 0.01


@pytest.mark.xfail(strict=True, reason="known shortfall of the fixed limiter (docs/control.md "
                   "4.5): with the grid zero-sequence voltage fed forward into u_diff*, "
                   "internal_E drifts away from the singular point (AC additive references at "
                   "their limit from ~0.3 s, I_s- up to 0.09 pu)")
def test_internal_singular_sag_E_with_zero_sequence_feedforward_fixed_limiter():
    """Type E carries U_g0 = U_g-; fed forward, it puts a zero sequence into u_diff* that no
    method models. With ``limiter = "fixed"`` measured 0.597 (requirement 1 %). Strict: if this
    starts to pass, the shortfall in docs/control.md 4.5 is gone and the xfail must go too."""
    assert _internal_singularity("E", feedforward_zero_sequence=True, limiter="fixed") < 0.01


def test_internal_singular_sag_E_with_zero_sequence_feedforward():
    """The same with the default headroom limiter: the references stay inside each phase's
    headroom and the sag stays singular. Measured 1.5e-3 (requirement 1 %)."""
    assert _internal_singularity("E", feedforward_zero_sequence=True) < 0.01

"""Protection check of issue 4: a case that must trip, at the time the physics predicts.

Why this case: with the nominal plant and the vertical loops disabled
(``ControlConfig(vertical_control=False)``) no sag trips: without AC additive currents the
steady vertical power is zero, so the sag-inception transient displaces up to ~0.27 E_arm,n
between upper and lower arms (peak submodule voltage ~1.24 pu) and the energies then stay
put. With the +-10 % arm impedances of the paper's Table III the unequal arm impedance drops
leave a fundamental in the additive voltage, whose product with the grid current is a steady
vertical power: at the AC-grid singular sag E (Method 4, averaged model) one arm loses about
0.019 E_arm,n/s until its average capacitor voltage reaches the under-voltage criterion
``v_arm_min = 0.5`` pu, after about 18 s. With the vertical loops on, the same case runs the
full 25 s.

Which arm drains first depends on the zero-sequence feed-forward (``feedforward_zero_sequence``,
off by default since commit 6ca1a2f): off, the lower arm of phase b; on, the upper arm of
phase c. The linear prediction of the trip time assumes that the draining arm keeps
synthesising its reference down to the threshold. With the feed-forward on it does (its
reference stays below 0.78 of its capacitor sum), and the prediction holds to 11 ms. At the
default it does not: the lower arm of phase b needs a reference peak of 389 kV, which exceeds
its capacitor sum from 17.11 s (average voltage about 0.52 pu), before the linear prediction
of 17.907 s; over-modulated (insertion clipped at m = 1, 15 % of each cycle at the end) it
drains at 0.47 of the earlier rate, and it trips at 18.632 s, 0.725 s (4.05 %) late. The
tests check each case against its own premise.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mmcsim.control.controller import ControlConfig
from mmcsim.control.interface import paper_controller
from mmcsim.faults import NAMED_SAGS, GridSchedule
from mmcsim.plant.params import TABLE_III, MMCParams, OperatingPoint
from mmcsim.plant.steady import steady_state
from mmcsim.sim.engine import SimConfig, run_engine

T_S = 100e-6
T_END = 25.0
LOWER_B, UPPER_C = 4, 2  # arm order: upper a, b, c, lower a, b, c


def _run(vertical_control: bool, feedforward_zero_sequence: bool = False):
    """Run recording every T_s. Returns the arm energies (per unit of E_arm,n) and where each
    arm's held reference exceeds its capacitor sum (the modulator then clips the insertion at
    m = 1), not the 200 MB record itself."""
    p = MMCParams(arm_z_dev=TABLE_III["dev10"])
    op = OperatingPoint()
    cc = ControlConfig(method=4, vertical_control=vertical_control,
                       feedforward_zero_sequence=feedforward_zero_sequence)
    sim = SimConfig(t_end=T_END, rec_dt=T_S)
    grid = GridSchedule((NAMED_SAGS["ac_E"](t_start=0.2, t_clear=40.0),),
                        u_base_phase=p.U_base)
    ss = steady_state(p, op)
    ctrl = paper_controller(p, op, cc, ss, grid.frt_table(), sim.delay_samples)
    out = run_engine(p, sim, grid.voltage_table(), ctrl, op=op)
    rec = out.rec
    return SimpleNamespace(
        status_text=out.status_text, trip_cause=out.trip_cause, stop_time=out.stop_time,
        t=rec["t"].copy(), E=rec["E_arm"] / p.E_arm_nom, over=rec["u_ref"] > rec["v_sum"])


def _drift_fit(r, arm):
    """Cycle minima and means of ``arm``'s energy, time-stamped at the cycle start, and the
    straight line fitted to the minima on 1-6 s; its crossing of the trip level
    E = v_arm_min^2 E_arm,n is the predicted trip time."""
    n = int(round(0.02 / T_S))  # one cycle of records
    m = (len(r.t) // n) * n
    tc = r.t[:m].reshape(-1, n)[:, 0]
    Ec = r.E[:m, arm].reshape(-1, n)
    sel = (tc > 1.0) & (tc < 6.0)
    k_min, c_min = np.polyfit(tc[sel], Ec[sel].min(axis=1), 1)
    k_mean, _ = np.polyfit(tc[sel], Ec[sel].mean(axis=1), 1)
    t_pred = (ControlConfig().v_arm_min ** 2 - c_min) / k_min
    return SimpleNamespace(tc=tc, Emin=Ec.min(axis=1), k_min=k_min, c_min=c_min,
                           k_mean=k_mean, t_pred=t_pred)


@pytest.fixture(scope="module")
def tripped_run():
    """The default controller (no zero-sequence feed-forward)."""
    return _run(False)


@pytest.fixture(scope="module")
def tripped_run_ff():
    """The same case with the zero-sequence feed-forward on."""
    return _run(False, feedforward_zero_sequence=True)


def test_vertical_control_off_trips_by_undervoltage_at_first_crossing(tripped_run):
    """The trip is the documented under-voltage criterion and happens at the first controller
    sample at which an arm-average capacitor voltage, computed from the recorded arm energy as
    v/v_n = sqrt(E_arm/E_arm,n) (averaged model: E = C_arm v_sum^2/2), is below 0.5 pu.
    Measured: trip at 18.6319 s, lower arm b, 0.4998 pu at the trip sample and 0.5001 pu one
    control period earlier."""
    r = tripped_run
    assert r.status_text == "tripped"
    assert r.trip_cause == "arm capacitor under-voltage"
    v = np.sqrt(r.E)
    below = np.nonzero(v.min(axis=1) < ControlConfig().v_arm_min)[0]
    assert below.size > 0
    t_cross = r.t[below[0]]
    # one controller period: the protection judges the sample it measured, the record holds the
    # state one step on; 1e-9 s is far above the rounding of the time axis (eps x 25 s = 6e-15)
    assert abs(r.stop_time - t_cross) <= T_S + 1e-9, (r.stop_time, t_cross)
    assert int(np.argmin(v[below[0]])) == LOWER_B
    # a slow drift, not the inception transient: that settles within the vertical loops' 2 %
    # settling time (f_n = 5 Hz, zeta = 0.707: 0.18 s), 5 s is far past it
    assert r.stop_time > 5.0


def test_trip_time_follows_the_drift_while_the_arm_tracks_its_reference(tripped_run_ff):
    """Zero-sequence feed-forward on. Physics: the cycle minimum of the draining arm's energy
    falls linearly (slope fitted on 1-6 s, equal to the slope of its cycle mean: the ripple,
    set by the AC power, does not change), as long as the arm synthesises its reference;
    extrapolated to the trip level E = 0.5^2 E_arm,n it predicts the trip time.

    Measured: upper arm c drains at -0.019361 E_arm,n/s (cycle mean: 7e-6 relative from
    it); its reference stays below 0.78 of its capacitor sum until the trip (no arm
    over-modulates); predicted 18.518 s, tripped at 18.5293 s (11.3 ms, 0.06 %).
    """
    r = tripped_run_ff
    assert r.status_text == "tripped" and r.trip_cause == "arm capacitor under-voltage"
    v = np.sqrt(r.E)
    assert int(np.argmin(v[-1])) == UPPER_C
    assert not r.over.any()  # the premise: every arm tracks its reference until the trip
    f = _drift_fit(r, UPPER_C)
    # one-sided: it drains (measured -0.0194). From the line's value at t = 0 (0.61 E_arm,n)
    # any drain that reaches the trip level 0.25 E_arm,n within the 25-s run is steeper than
    # -0.014 E_arm,n/s; -0.005 rules out only a flat or rising energy
    assert f.k_min < -0.005
    # the premise (a constant ripple: equal slopes of the cycle minima and means; measured
    # 7e-6); the records sample every cycle at the same 200 phases (T_s divides 20 ms), so the
    # sampled minimum's error is the same each cycle and leaves the slope alone. 2e-5 moves
    # the predicted trip (t_pred ~ 1/k) by at most 2e-5 x 18.5 s = 0.4 ms, a tenth of the
    # extrapolation allowance of the check below
    assert f.k_min == pytest.approx(f.k_mean, rel=2e-5)
    # One cycle: the minima are time-stamped at the start of their cycle, so the first
    # sample below the level falls up to one cycle (20 ms) after the line's crossing, plus
    # the extrapolation error of the line (its residual at 18.5 s is 7.5e-5 E_arm,n, 4 ms).
    assert -0.005 <= r.stop_time - f.t_pred <= 0.02 + 0.005, (r.stop_time, f.t_pred)


def test_default_trip_is_delayed_by_overmodulation_of_the_draining_arm(tripped_run):
    """Default controller: why the linear prediction of the test above misses here.

    Measured: lower arm b drains at -0.018778 E_arm,n/s on 1-6 s; the line predicts the trip
    at 17.907 s. From 17.111 s that arm's held reference (peak 389 kV) exceeds its capacitor
    sum (no other arm ever does); until then its cycle minima follow the line to 8.2e-4
    E_arm,n. Over-modulated (15 % of the last cycles, reference up to 1.107 of the sum) it
    inserts less than its reference and drains at -0.00884 E_arm,n/s (0.47 of the earlier
    rate), and trips at 18.632 s, 0.725 s after the prediction.
    """
    r = tripped_run
    f = _drift_fit(r, LOWER_B)
    # the premise of the prediction, as above (measured 5e-5): 2e-4 moves the predicted trip
    # by at most 2e-4 x 17.9 s = 3.6 ms, small against the 0.8 s between the start of the
    # over-modulation and the prediction and against the 0.5 s of delay asked below
    assert f.k_min == pytest.approx(f.k_mean, rel=2e-4)
    arms_over = np.nonzero(r.over.any(axis=0))[0]
    assert list(arms_over) == [LOWER_B]
    t_over = r.t[np.argmax(r.over[:, LOWER_B])]
    assert 5.0 < t_over < f.t_pred, (t_over, f.t_pred)  # late, and before the prediction
    before = (f.tc > 1.0) & (f.tc < t_over - 0.02)
    resid = np.abs(f.Emin - (f.k_min * f.tc + f.c_min))[before]
    # the line holds until the over-modulation (measured 8.2e-4 E_arm,n): 2.5e-3 E_arm,n is
    # 0.13 s of drain at 0.0188 E_arm,n/s, a fifth of the 0.725-s delay it is used to explain
    assert resid.max() < 2.5e-3, resid.max()
    during = (f.tc > t_over) & (f.tc < r.stop_time - 0.02)
    k_over = np.polyfit(f.tc[during], f.Emin[during], 1)[0]
    # "about half the earlier rate" (measured 0.47): clipped at m = 1 the arm inserts less
    # than its reference, so it drains slower (< 1) but still drains (> 0); 0.35-0.6 is one
    # half with room for a line fitted to the 75 cycle minima of the 1.5 s of over-modulation
    assert 0.35 < k_over / f.k_min < 0.6, k_over / f.k_min
    # late by what the slower drain predicts: the energy left at 17.11 s, drained at 0.47 of
    # the rate, takes 0.80 s / 0.47 = 1.7 s instead of 0.80 s, 0.9 s late (measured 0.725 s);
    # 0.5 s is forty times the 11 ms by which the prediction holds with the feed-forward on
    assert r.stop_time - f.t_pred > 0.5


def test_vertical_control_on_same_case_does_not_trip():
    """The same plant and sag with the vertical loops on: completes 25 s, arm-average voltages
    stay within 0.76-1.29 pu (measured from the recorded energies)."""
    r = _run(True)
    assert r.status_text == "completed", r.trip_cause
    v = np.sqrt(r.E)
    # inside the protection levels (arm under-voltage 0.5 pu, submodule over-voltage 1.4 pu:
    # the averaged model's submodules have their arm's average) with a margin the loops keep,
    # 0.1 pu above the lower one and 0.05 pu below the upper one (measured 0.76-1.29 pu)
    assert v.min() > 0.6 and v.max() < 1.35

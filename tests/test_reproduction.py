"""The paper's comparison: all 64 cells, and the per-submodule model under a fault.

``docs/reproduction.md`` states that the arm-averaged model gives the same outcome as the
per-submodule model in every one of the 64 cells (52 of the paper, 12 of Method 5) and that 21
of the paper's 52 cells agree with the paper with the default (headroom) limiter. The first
test reruns the averaged comparison (about 10 s on the 2-core reference machine, in the default
run) and compares its outcomes and trip times with the committed per-submodule table
``docs/reproduction/comparison.csv``.

Trip times (measured, averaged against the committed per-submodule table, default limiter):
two cells trip, internal_E and internal_G with Method 2, 1.435 s (per submodule) and 1.436 s
(averaged) after the inception: 1.0 ms apart.

With the limiter of before issue 14 (``control.limiter = "fixed"``) internal_D, Method 3 was
the one cell where the models' trip times differed by much more (60 ms then, 20 ms with
today's code): there the references of Method 3 sit at their fixed limit and its pseudoinverse
is nearly singular, so the limited reference flips by 180 degrees about twenty times in the
first 0.18 s of the fault; both models flip at the same samples at first and then part, and the
trip time follows the flip. :func:`test_internal_D_method_3_knife_edge` checks this. With the
default limiter the cell does not trip in either model.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from mmcsim.plant.params import MMCParams
from mmcsim.studies import paper_scenario
from mmcsim.studies.reproduce import reproduce

COMMITTED = Path(__file__).resolve().parents[1] / "docs" / "reproduction" / "comparison.csv"
#: Trip-time agreement of the two arm models. A priori: the models differ by the NLC
#: quantisation (one level, 0.23 % of U_dc, against the averaged arm), which shifts a trip that
#: both models reach by the same mechanism within the same cycle of the fundamental; another
#: mechanism, or one more cycle of drift, moves it by 20 ms or more. 4 ms is a fifth of a cycle.
#: Measured: 1.0 ms with the default limiter, 1.4 ms over the 31 trips of the fixed limiter.
TRIP_TOL_S = 4e-3


def test_averaged_outcomes_match_the_committed_submodule_table(tmp_path):
    rows = reproduce(tmp_path, model="averaged", jobs=2, progress=False, figures=False)
    ref = {(r["scenario"], int(r["method"])): r for r in csv.DictReader(open(COMMITTED))}
    assert len(rows) == len(ref) == 64  # 52 cells of the paper, 12 of Method 5
    assert {(r["scenario"], r["method"]) for r in rows} == set(ref)
    n_trip = 0
    for r in rows:
        key = (r["scenario"], r["method"])
        c = ref[key]
        assert r["sim_outcome"] == c["sim_outcome"], key
        assert (r["paper_outcome"] or "") == c["paper_outcome"], key
        if r["sim_outcome"] == "trips":
            n_trip += 1
            assert r["trip_cause"] == c["trip_cause"], key
            dt = abs(r["trip_after_fault_s"] - float(c["trip_after_fault_s"]))
            assert dt < TRIP_TOL_S, (key, dt)
    assert n_trip == 2
    assert sum(r["outcome_agrees"] is True for r in rows) == 21
    # Method 5 is no paper claim and rides through every case
    assert all(r["outcome_agrees"] is None and r["sim_outcome"] != "trips"
               for r in rows if r["method"] == 5)


def _knife_edge_run(model):
    sc = paper_scenario("internal_D", 3, model, rec_dt=1e-4).with_(
        sim={"t_end": 0.85}, control={"limiter": "fixed"})
    ds = sc.run().to_xarray()
    assert ds.attrs["status"] == "tripped", model
    return ds


def test_internal_D_method_3_knife_edge():
    """Why internal_D Method 3 is the cell where the models' trip times differ (fixed limiter).

    Measured (rec_dt = T_s, ``control.limiter = "fixed"``): smallest singular value of the
    Method 3 matrix down to 4.9e-6 (averaged) / 6.6e-6 (per submodule) of its pre-fault value
    during the fault; the references at their limit 88 % of 0.52-0.68 s; 21 / 19
    sample-to-sample reversals (> 150 degrees) of I_sum+* in 0.5-0.68 s, the first five at the
    same samples within 0.1 ms, later ones up to 0.4 ms apart; arm energies within 0.078
    E_arm,n of each other until 0.6 s, then up to 1.07 E_arm,n apart; trips 0.2815 s (averaged)
    and 0.3011 s (per submodule) after the inception (60 ms apart before the accumulator arm of
    issue 12 and the corrected PI, whose last-bit differences move the later flips).
    """
    p = MMCParams()
    a, b = _knife_edge_run("averaged"), _knife_edge_run("submodule")
    reversals = []
    for ds in (a, b):
        t = ds.time.values
        s0 = float(ds.refcalc_sigma_min.values[t < 0.5].mean())
        fault = (t > 0.52) & (t < 0.68)
        # nearly singular: four decades below the pre-fault value (measured 5-7e-6)
        assert ds.refcalc_sigma_min.values[fault].min() < 1e-4 * s0
        assert ds.refcalc_limited.values[fault].mean() > 0.5  # mostly at the limit (88 %)
        i_ref = ds.I_sum_pos_re.values + 1j * ds.I_sum_pos_im.values
        turn = np.degrees(np.abs(np.angle(i_ref[1:] * np.conj(i_ref[:-1]))))
        rev = t[1:][(turn > 150) & (t[1:] > 0.5) & (t[1:] < 0.68)]
        # flipping over and over (measured 21 / 19), not a few isolated turns
        assert rev.size >= 15, rev.size
        reversals.append(rev)
    # the reversals are a property of the method, not of the arm model: the same samples (one
    # record interval, 1e-4 s; 1e-9 s far above the rounding of the time axis)
    assert np.max(np.abs(reversals[0][:5] - reversals[1][:5])) <= 1e-4 + 1e-9
    n = min(a.time.size, b.time.size)
    t = a.time.values[:n]
    dE = np.max(np.abs(a.E_arm.values[:n] - b.E_arm.values[:n]), axis=1) / p.E_arm_nom
    # together, then apart, on the scale of an arm's energy ripple (0.24 E_arm,n at the rated
    # point, docs/control.md 4.2): below half of it while the flips coincide (measured
    # 0.078), above it once they part (measured 0.69 by 0.75 s)
    assert dE[(t > 0.5) & (t < 0.6)].max() < 0.12
    assert dE[t > 0.7].max() > 0.3
    t_a = a.attrs["stop_time_s"] - 0.5
    t_b = b.attrs["stop_time_s"] - 0.5
    # outside the models' agreement: more than twice TRIP_TOL_S (measured 0.0196 s, 5x)
    assert abs(t_a - t_b) > 0.01, (t_a, t_b)


def test_submodule_model_under_an_internal_sag():
    """The per-submodule model (N = 433, NLC, sorting every T_s) under a fault in the default
    run: internal singular sag E with Method 2, short timing, default limiter.

    Independent references: the protection criterion applied to the recorded highest
    submodule voltage, and the arm-averaged model of the same scenario. Measured: trip by
    submodule over-voltage 1.4352 s after the inception (averaged: 1.4358 s); highest
    submodule voltage 1.4008 pu at the trip sample, 1.3993 pu one T_s earlier (criterion
    1.4 pu); the spread (max - min) / mean of the submodule voltages within an arm stays below
    1.7 % during the fault (sorting every T_s: at a 2 pu arm current an inserted submodule
    gains 3.7e3 A x 100 us / 9.5 mF = 39 V = 2.6 % of 1.48 kV between two sorts).
    """
    p = MMCParams()
    vn = p.U_dc / p.N
    sc = paper_scenario("internal_E", 2, "submodule", rec_dt=1e-4).with_(sim={"t_end": 2.0})
    ds = sc.run().to_xarray()
    assert ds.attrs["status"] == "tripped"
    assert ds.attrs["trip_cause"] == "submodule capacitor overvoltage"
    t = ds.time.values
    stop = ds.attrs["stop_time_s"]
    v_max = ds.v_max.values.max(axis=1) / vn
    above = np.nonzero(v_max > sc.control.v_sm_max)[0]
    # at the first record above the criterion (one record interval, 1e-4 s = T_s)
    assert above.size > 0 and abs(t[above[0]] - stop) <= 1e-4 + 1e-9, (t[above[0]], stop)
    fault = (t > 0.5) & (t <= stop)
    spread = ((ds.v_max.values - ds.v_min.values) / ds.v_mean.values)[fault].max()
    # resolved submodules (above 0.5 %: an averaged arm would give 0), kept together by
    # sorting: below 5 %, about twice the 2.6 % an inserted submodule gains between two sorts
    assert 0.005 < spread < 0.05, spread
    ref = paper_scenario("internal_E", 2, "averaged", rec_dt=1e-4).with_(sim={"t_end": 2.0})
    dsa = ref.run().to_xarray()
    assert dsa.attrs["trip_cause"] == ds.attrs["trip_cause"]
    assert abs(dsa.attrs["stop_time_s"] - stop) < TRIP_TOL_S

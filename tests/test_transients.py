"""The mechanism of issue 14 (docs/transients.md): internal singular D, Method 4, averaged model.

With the limiter of before issue 14 (fixed 0.5 pu, whole solution scaled) the AC additive
references go to the limit in phases a and b within ~12 ms of inception, the legs' energies
jump (E_a->b up to 2 E_arm,n filtered) and an arm trips by under-voltage ~53 ms after
inception; with the vertical loops off the same sag completes with E_a->b below 0.4; with the
default headroom limiter (damped rule) it completes with every phase's AC additive current
inside its computed limit.
"""

from __future__ import annotations

import numpy as np
import pytest

from mmcsim.plant.params import MMCParams
from mmcsim.studies import paper_scenario
from mmcsim.studies.transients import mechanism_figure, mechanism_signals


def _run(**control):
    s = paper_scenario("internal_D", 4, "averaged", rec_dt=1e-4)
    return s.with_(control=control, sim={"t_end": s.fault.t_start + 0.2}).run().to_xarray()


@pytest.fixture(scope="module")
def runs():
    return {"fixed": _run(limiter="fixed"), "fixed_off": _run(limiter="fixed",
                                                               vertical_control=False),
            "headroom": _run(), "headroom_off": _run(vertical_control=False)}


def test_mechanism_fixed_limiter_trips(runs):
    ds = runs["fixed"]
    sig = mechanism_signals(ds)
    assert ds.attrs["tripped"] == 1 and ds.attrs["trip_cause"] == "arm capacitor under-voltage"
    assert 0.045 < sig["trip_time"] < 0.06
    after = sig["t"] > 0
    # references at the 0.5 pu limit in phase a while sigma_min/sigma_max < 0.05
    assert np.max(sig["I_ph"][after, 0]) == pytest.approx(0.5, rel=1e-6)
    assert np.max(sig["rcond"][sig["t_rcond"] > 0.015]) < 0.05
    # the horizontal balance collapses (filtered and one-cycle mean)
    assert np.max(np.abs(sig["E_ab_f"][after])) > 1.5
    assert np.nanmax(np.abs(sig["E_ab_ma"][after])) > 1.0


def test_mechanism_vertical_control_off_completes(runs):
    for key in ("fixed_off", "headroom_off"):
        ds = runs[key]
        sig = mechanism_signals(ds)
        assert ds.attrs["status"] == "completed"
        after = sig["t"] > 0
        assert np.max(np.abs(sig["E_ab_f"][after])) < 0.4
        assert np.max(sig["I_ph"][after]) < 1e-6
        # the inception leaves a vertical offset of about a third of an arm energy in phase a
        assert -0.4 < sig["E_ul_f"][-1, 0] < -0.25
    # with no AC additive current the two limiters run the same plant, bit for bit
    np.testing.assert_array_equal(runs["fixed_off"].v_sum.values,
                                  runs["headroom_off"].v_sum.values)


def test_mechanism_headroom_limiter_completes_inside_its_limits(runs):
    ds = runs["headroom"]
    sig = mechanism_signals(ds)
    assert ds.attrs["status"] == "completed"
    after = sig["t"] > 0
    # every sample: each phase's reference within the limit computed for it
    assert np.all(sig["I_ph"] <= sig["I_max"] * (1 + 1e-9) + 1e-9)
    assert np.max(sig["I_max"][after]) < 0.35
    assert np.max(np.abs(sig["E_ab_f"][after])) < 0.7
    assert np.min(sig["v_arm"][after]) > 0.55
    # the damped rule does not make the offset of phase a worse than the vertical-off run
    # (it does not correct it either: that needs phase a's weak direction, docs/transients.md)
    off = mechanism_signals(runs["headroom_off"])
    assert abs(sig["E_ul_f"][-1, 0] - off["E_ul_f"][-1, 0]) < 0.1


def test_mechanism_figure_draws(runs, tmp_path):
    sigs = [mechanism_signals(runs["fixed"]), mechanism_signals(runs["headroom"])]
    fig = mechanism_figure(sigs, "internal_D, Method 4")
    fig.savefig(tmp_path / "m.png", dpi=50)
    assert (tmp_path / "m.png").stat().st_size > 0
    # the per-phase magnitudes the figure shows, from the recorded I_sum phasors by another
    # computation: the law of cosines for |I+ + a^-k I-| with phase k's angle 2 pi k / 3
    # between the sequences, |I_k|^2 = |I+|^2 + |I-|^2 + 2 |I+| |I-| cos(phi+ - phi- + 2 pi k/3)
    ds = runs["headroom"]
    Ib = MMCParams().I_base
    Ip = np.hypot(ds["I_sum_pos_re"].values, ds["I_sum_pos_im"].values)
    In = np.hypot(ds["I_sum_neg_re"].values, ds["I_sum_neg_im"].values)
    d = (np.arctan2(ds["I_sum_pos_im"].values, ds["I_sum_pos_re"].values)
         - np.arctan2(ds["I_sum_neg_im"].values, ds["I_sum_neg_re"].values))
    S = (Ip**2 + In**2) / Ib**2
    for k in range(3):
        mag2 = (Ip**2 + In**2 + 2 * Ip * In * np.cos(d + 2 * np.pi * k / 3)) / Ib**2
        # both ways are some twenty roundings of terms no larger than 2 S: 64 eps S bounds
        # their difference (the angles enter through cos, whose slope is at most 1)
        err = np.abs(sigs[1]["I_ph"][:, k] ** 2 - mag2)
        assert np.all(err <= 64 * np.finfo(float).eps * S), np.max(err / np.maximum(S, 1e-300))

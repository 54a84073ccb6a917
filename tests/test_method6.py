"""Method 6 (``mmcsim.methods.whole``): the model, the limits, Clarabel, the ring, continuity.

The independent model and the reference solves are in ``tests/method6_reference.py``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

import method6_reference as R  # noqa: E402

from mmcsim.control.interface import MethodError, method_params  # noqa: E402
from mmcsim.methods import METHOD_OUTPUT, resolve_method  # noqa: E402
from mmcsim.methods import whole as W  # noqa: E402
from mmcsim.methods.joint import STATE_SIZE as STATE5  # noqa: E402
from mmcsim.methods.joint import joint_kernel  # noqa: E402
from mmcsim.plant.params import MMCParams  # noqa: E402
from mmcsim.refcalc.method5 import STATUS_CAP  # noqa: E402
from mmcsim.refcalc.method5_zero_phase import MAX_SECULAR  # noqa: E402
from mmcsim.refcalc.udiff0 import udiff0_bound  # noqa: E402
from mmcsim.studies.paper import paper_scenario  # noqa: E402


@pytest.fixture(scope="module")
def setup():
    return R.setup()


def ring_input(params, rec, ang, up=0.5, i_s=0.94, ratio_scale=1.0, p_mag=0.02):
    """An input on the 1.0825 ring (|E-| = |E+|, Method 4's and Method 5's), SI, with a
    request of p_mag S_n in the direction the currents cannot deliver without U_z."""
    Ub, Ib = params.U_base, params.I_base
    za = params.z_arm_pu
    zeq = params.z_s_pu + za / 2
    r = rec[0].copy()
    udp = up + zeq * i_s
    ep = udp + za.conjugate() * i_s / 2
    un = abs(ep) * ratio_scale * complex(math.cos(ang), math.sin(ang))
    r["Ug_p"], r["Ug_n"], r["Ud_p"], r["Ud_n"] = up * Ub, un * Ub, udp * Ub, un * Ub
    r["Is_p"], r["Is_n"] = i_s * Ib, 0j
    r["I_dc"] = [(R.phase(udp * Ub, un * Ub, k) * R.phase(i_s * Ib, 0j, k).conjugate()).real
                 / params.U_dc for k in range(3)]
    E = [R.phase(ep, un, k) for k in range(3)]
    d = E[int(np.argmax([abs(e) for e in E]))]
    d /= abs(d)
    lam = 1.0 / np.array([(e * d.conjugate()).real for e in E])
    r["P_ul"] = p_mag * params.S_n * lam / np.linalg.norm(lam)
    r["I_max"] = 0.5 * Ib
    r["U0_max"] = udiff0_bound(params.U_dc, complex(r["Ud_p"]), complex(r["Ud_n"]),
                               0.05 * params.U_dc / 2, params.U_dc)
    return r


# ------------------------------------------------------------------------ declaration
def test_declared_and_refused_with_an_earthed_neutral(setup):
    m = resolve_method(6)
    assert m.builtin == 6 and set(m.sets) == {"U0", "I_dc", "U_z"}
    params, par, _ = setup
    assert par.shape == (W.PAR_SIZE,) and np.all(np.isfinite(par))
    # U_z's proximal weight is Method 5's, its eps rho T k_p (a priori, whole_params)
    assert par[W.PAR_RHOZ] == par[W.PAR_RHO]
    assert par[3] == pytest.approx(par[W.PAR_RHO] * 1e-4 * 44.4, rel=0.02)
    s = paper_scenario("internal_C", 6, "averaged")
    with pytest.raises(MethodError, match=r"needs an isolated AC neutral .*earthed.*"
                                          r"zero-sequence grid current"):
        method_params(m, MMCParams(neutral="earthed"), s.op, s.control)
    with pytest.raises(MethodError, match="needs an isolated AC neutral"):
        s.with_(params={"neutral": "earthed"}, sim={"t_end": 0.01}, fault={"kind": "none"}).run()


# ------------------------------------------------------------------------ one update
def test_model_limits_and_clarabel_on_random_points(setup):
    """The default run's subset of the slow check below (every ring among the points)."""
    _check_random(setup, 120, seed=11)


@pytest.mark.slow
def test_model_limits_and_clarabel_on_ten_thousand_points(setup):
    """>= 1e4 random points, 15 % on the rings of Methods 0/1, 2/3 and 4/5, random previous
    allocations and U_z: both steps against Clarabel (the currents and U_diff^0DC at the
    previous U_z, U_z at the new currents), the model and every limit."""
    _check_random(setup, 10000, seed=2028)


def _check_random(setup, n, seed):
    _, par, _ = setup
    rows = [R.check_point(r, par, uz) for r, uz in R.random_inputs(n, seed=seed)]
    get = {k: np.array([row[k] for row in rows]) for k in rows[0]}
    # the limits: currents, U_diff^0DC, U_z's disks (scaled by its cost scale) and the cap
    assert get["viol_i"].max() < 1e-9
    assert get["viol_u0"].max() < 1e-12
    assert get["viol_z"].max() < 1e-9
    # the reported undelivered power is the independent model's at the outputs; the DC
    # currents' sum (the DC power) is the controller's
    assert get["model"].max() < 1e-12
    assert get["dc_sum"].max() < 1e-12
    # each step is never above Clarabel's answer made feasible (relative objective)
    assert get["gap1"].max() < 1e-6, np.argmax(get["gap1"])
    assert get["gap2"].max() < 1e-6, np.argmax(get["gap2"])
    # bounded: no solver of step 1 at its cap, step 2's trust-region solves well below theirs
    assert not np.any(get["status1"] == STATUS_CAP)
    assert get["its2"].max() < MAX_SECULAR


def test_leg_power_kept_by_the_dc_shifts(setup):
    """The DC shifts cancel the leg power U_z adds: U_dc d^k - Re(U_z conj I_s^k) is the same in
    every phase (zero for a grid current without zero sequence), the shifts sum to zero."""
    _, par, _ = setup
    for r, uz in R.random_inputs(20, seed=5):
        o, _ = R.call(r, par, uz)
        d = np.asarray(o["I_dc"]) - np.asarray(r["I_dc"])
        Uz = complex(o["U_z"])
        leg = [float(r["U_dc"]) * d[k] - (Uz * R.phase(complex(r["Is_p"]), complex(r["Is_n"]),
                                                        k).conjugate()).real for k in range(3)]
        # rounding: of the U_z term, and of the DC currents (A) times U_dc
        tol = 1e-9 * abs(Uz) * abs(complex(r["Is_p"])) + 1e-12 * float(r["U_dc"]) * (
            np.abs(r["I_dc"]).max() + 1.0)
        assert max(abs(x) for x in leg) < tol
        assert abs(d.sum()) < 1e-9 * (np.abs(d).max() + 1.0)


# ------------------------------------------------------------------------ the ring
def _fixed_point(par, r, n, kernel="whole"):
    if kernel == "whole":
        return R.iterate(r, par, n)
    # Method 5 with the same inputs and the same feedback of its previous answer
    state = np.zeros(STATE5)
    r = r.copy()
    out = METHOD_OUTPUT.zeros()
    for _ in range(n):
        joint_kernel(r, par, state, out[0])
        r["Isum_p_prev"], r["Isum_n_prev"], r["U0"] = out[0]["Isum_p"], out[0]["Isum_n"], \
            out[0]["U0"]
    return out[0]


@pytest.mark.parametrize("ang_deg", [0.0, 30.0, 75.0, 137.0, 210.0, 300.0])
def test_ring_delivered_from_a_zero_start(setup, ang_deg):
    """On the 1.0825 ring a request in the lost direction is delivered by Method 6 within 200
    updates (20 ms) from zero currents and U_z = 0 (a saddle of the bilinear model: the
    alternating step leaves it), while Method 5 and Method 6 without U_z (cap 0) deliver
    almost none of it."""
    params, par, rec = setup
    r = ring_input(params, rec, math.radians(ang_deg))
    req = np.linalg.norm(r["P_ul"])
    o6 = _fixed_point(par, r, 200)
    assert o6["undelivered"] < 0.05 * req
    assert 0.02 * params.U_base < abs(o6["U_z"]) <= par[W.PAR_ZCAP] * (1 + 1e-9)
    o5 = _fixed_point(par[:W.PAR_ZREF], r, 200, kernel="joint")
    assert o5["undelivered"] > 0.9 * req
    p0 = par.copy()
    p0[W.PAR_ZCAP] = 0.0
    o0 = _fixed_point(p0, r, 200)
    assert abs(o0["U_z"]) == 0.0 and o0["undelivered"] > 0.9 * req


def test_u_z_not_used_where_the_currents_deliver_and_returns_to_zero(setup):
    """At the rated point the probe's request is delivered by the currents: U_z stays near zero
    from a zero start (it takes only the eps-sized residual the currents leave: measured 1 V,
    6e-5 of its scale); a U_z left from before decays with the a-priori time
    T rho / eps = 1/k_p."""
    _, par, rec = setup
    o = R.iterate(rec[0], par, 50)
    assert abs(o["U_z"]) < 1e-3 * par[W.PAR_ZREF]
    assert o["undelivered"] < 1e-3 * np.linalg.norm(rec[0]["P_ul"])
    r = rec[0].copy()
    r["P_ul"] = 0.0
    uz0 = 0.5 * par[W.PAR_ZCAP]
    o = R.iterate(r, par, 225, Uz=uz0)  # 22.5 ms ~ 1/k_p
    ratio = abs(o["U_z"]) / uz0
    assert 0.2 < ratio < 0.5  # exp(-1) = 0.37


# ------------------------------------------------------------------------ continuity
def test_one_update_is_continuous_across_the_ring(setup):
    """Across the ring (the ratio swept by +-3 % in steps of 1e-5, previous allocation held)
    the outputs move by less than 1e-4 of their range per step: no jump where the
    AC map alone loses rank."""
    params, par, rec = setup
    for ang in (0.0, 1.0, 2.4):
        prev = R.iterate(ring_input(params, rec, ang), par, 200)
        outs = []
        for s in np.arange(0.97, 1.03, 1e-5):
            r = ring_input(params, rec, ang, ratio_scale=s)
            r["Isum_p_prev"], r["Isum_n_prev"], r["U0"] = prev["Isum_p"], prev["Isum_n"], \
                prev["U0"]
            o, _ = R.call(r, par, complex(prev["U_z"]))
            outs.append([o["Isum_p"].real, o["Isum_p"].imag, o["Isum_n"].real,
                         o["Isum_n"].imag, o["U_z"].real, o["U_z"].imag, o["U0"]])
        X = np.array(outs)
        step = np.abs(np.diff(X, axis=0)).max(axis=0)
        rng = np.array([0.5 * params.I_base] * 4 + [par[W.PAR_ZCAP]] * 2 + [r["U0_max"]])
        assert np.all(step < 1e-4 * rng), step / rng  # measured at most 7e-6


def test_one_update_is_lipschitz_in_its_inputs(setup):
    """A relative perturbation of 1e-7 of every input moves the outputs by a bounded multiple
    of it (at random points, rings included)."""
    _, par, _ = setup
    rng = np.random.default_rng(3)
    worst = 0.0
    for r, uz in R.random_inputs(80, seed=9):
        o, _ = R.call(r, par, uz)
        r2 = r.copy()
        h = 1e-7
        for key in ("Ud_p", "Ud_n", "Is_p", "Isum_p_prev", "Isum_n_prev"):
            r2[key] = r[key] * (1 + h * complex(*rng.normal(size=2)))
        for key in ("P_ul", "I_dc", "I_max", "v_sum"):
            r2[key] = r[key] * (1 + h * rng.normal(size=np.shape(r[key])))
        o2, _ = R.call(r2, par, uz * (1 + h * rng.normal()))
        d = np.array([abs(o2["Isum_p"] - o["Isum_p"]) / par[0],
                      abs(o2["Isum_n"] - o["Isum_n"]) / par[0],
                      abs(o2["U0"] - o["U0"]) / par[1],
                      abs(o2["U_z"] - o["U_z"]) / par[W.PAR_ZREF]])
        worst = max(worst, d.max() / h)
    assert worst < 1e4


# ------------------------------------------------------------------------ closed loop
def test_closed_loop_internal_d_smooth_and_recovers(setup):
    """Internal singular sag D (averaged, 1 s): rides through, the inception offset is brought
    back, U_z and U_diff^0DC change smoothly per sample (no chattering: the proximal lesson
    of docs/theory.md §12.7) and U_z stays within its cap."""
    s = paper_scenario("internal_D", 6, "averaged", rec_dt=1e-4).with_(sim={"t_end": 1.0})
    res = s.run()
    assert not res.tripped
    t = res.time
    f = (t > 0.5) & (t < 1.0)
    uz = np.asarray(res["U_z_re"]) + 1j * np.asarray(res["U_z_im"])
    u0 = np.asarray(res["U0dc"])
    duz = np.abs(np.diff(uz[f]))
    du0 = np.abs(np.diff(u0[f]))
    assert np.sqrt(np.mean(duz ** 2)) < 1e3 and np.sqrt(np.mean(du0 ** 2)) < 1e3
    assert np.abs(uz).max() <= setup[1][W.PAR_ZCAP] * (1 + 1e-9)
    # the offset of the inception is brought back within the fault
    eul = np.abs(np.asarray(res["E_ul_f"]))
    e_n = res.params.E_arm_nom
    assert eul[(t > 0.9) & (t < 1.0)].max() < 0.1 * e_n

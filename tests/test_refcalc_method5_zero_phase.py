"""Method 5 at its degenerate limits: a phase allowed no current, a zero U_diff^0DC bound, and the
Newton and interior-point paths that once ended off the optimum there (docs/theory.md 12.4)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from method5_reference import Z_ARM, compare, phase_maps, random_points  # noqa: E402

from mmcsim.refcalc.method5 import (  # noqa: E402
    SCALE_PU,
    STATUS_CAP,
    method5_matrix,
    solve_method5,
)
from mmcsim.refcalc.method5_zero_phase import ZERO_LIMIT_REL, trust_region_2x2  # noqa: E402

cp = pytest.importorskip("cvxpy")
_E = [1.0, np.exp(-2j * np.pi / 3), np.exp(2j * np.pi / 3)]


def _solve(op, P, idc, Im, U0):
    return solve_method5(op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], op["Z_arm"],
                         np.asarray(P, float), np.asarray(idc, float), Im, U0, SCALE_PU)


def test_trust_region_2x2_against_clarabel():
    """min 1/2|Rw - z|^2, |w| <= r: never above Clarabel's value (its answer made feasible)
    by more than 1e-9 relative, on the circle or inside, for R down to 1e-6 conditioned."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        R = np.triu(rng.normal(size=(2, 2)))
        R[0, 0] = abs(R[0, 0])
        R[1, 1] = abs(R[1, 1]) * 10.0 ** rng.uniform(-6, 0)
        z = rng.normal(size=2)
        rad = 10.0 ** rng.uniform(-3, 1)
        w0, w1, _ = trust_region_2x2(R[0, 0], R[0, 1], R[1, 1], z[0], z[1], rad)
        w = np.array([w0, w1])
        assert np.hypot(w0, w1) <= rad * (1 + 1e-15)
        v = cp.Variable(2)
        cp.Problem(cp.Minimize(0.5 * cp.sum_squares(R @ v - z)), [cp.norm(v) <= rad]).solve(
            solver="CLARABEL")
        vr = np.asarray(v.value)
        vr *= min(1.0, rad / np.linalg.norm(vr))
        f, fr = 0.5 * np.sum((R @ w - z) ** 2), 0.5 * np.sum((R @ vr - z) ** 2)
        assert f <= fr * (1 + 1e-9) + 1e-15


def test_trust_region_2x2_inside_is_the_plain_solve():
    w0, w1, it = trust_region_2x2(2.0, 1.0, 0.5, 1.0, 0.25, 10.0)
    assert (w0, w1, it) == (0.25, 0.5, 0)


def _zero_phase_points():
    pts = []
    for op, P, idc, Im, U0 in random_points(60, seed=31, singular_fraction=0.2):
        Im = np.array(Im)
        Im[len(pts) % 3] = 0.0
        pts.append((op, P, idc, Im, U0 if len(pts) % 4 else 0.0))
    return pts


def test_a_phase_allowed_no_current_carries_none_and_matches_clarabel():
    """The reduced problem (i^k = 0, i^j = -i^l) against Clarabel on the full problem."""
    worst = 0.0
    for op, P, idc, Im, U0 in _zero_phase_points():
        r = _solve(op, P, idc, Im, U0)
        k = int(np.flatnonzero(Im == 0)[0])
        assert abs(r.I_sum_p * _E[k] + r.I_sum_n / _E[k]) <= 1e-12 * max(Im.max(), 1.0)
        assert r.status != STATUS_CAP
        c = compare(r, op, P, idc, Im, U0, SCALE_PU)
        if c["kind"] == "trivial":
            continue
        assert c["viol"] < 1e-8
        worst = max(worst, c["f_gap"])
    assert worst < 1e-6, worst


def test_two_phases_allowed_no_current_leave_only_u0():
    op, P, idc, Im, U0 = random_points(1, seed=4)[0]
    r = _solve(op, P, idc, np.array([0.0, 0.3, 0.0]), 0.02)
    assert r.I_sum_p == 0 and r.I_sum_n == 0
    A = method5_matrix(op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], op["Z_arm"], idc,
                       SCALE_PU)
    c, b = A[:, 4], np.asarray(P) / SCALE_PU[2]
    u = np.clip(c @ b / (c @ c + SCALE_PU[3]), -0.02 / SCALE_PU[1], 0.02 / SCALE_PU[1])
    assert r.U0dc / SCALE_PU[1] == pytest.approx(u, rel=1e-12)


def test_continuous_where_a_small_limit_starts_to_count_as_zero():
    """Across ZERO_LIMIT_REL the allocation moves by about the limit itself, not more."""
    op, P, idc, Im, U0 = random_points(1, seed=8)[0]
    Im = np.array([0.4, 0.3, 0.35])
    out = []
    for f in (2.0, 0.5):
        lim = Im.copy()
        lim[1] = f * ZERO_LIMIT_REL * Im[0]  # the largest limit is phase a's
        r = _solve(op, np.array([0.3, -0.4, 0.2]), idc, lim, U0)
        out.append(np.array([r.I_sum_p.real, r.I_sum_p.imag, r.I_sum_n.real, r.I_sum_n.imag]))
    assert np.abs(out[0] - out[1]).max() < 1e-7 * Im.max()


# two points of the 10^4-point check (seed 2024) that ended off the optimum before the fix
_P5924 = dict(op={"Ud_p": 0.5110708304273208 + 0.062203366226639425j,
                  "Ud_n": -0.13025846425678475 + 0.10286099792861021j,
                  "Is_p": 0.2266753358061914 + 0.4401155596060622j,
                  "Is_n": -0.09519446086716404 + 0.09747429563358113j, "Z_arm": Z_ARM},
              P=[-0.052810333991940926, -0.030592366771183543, -0.22143849176888172],
              idc=[0.2951333986787695, 0.1683057588304487, 0.3548827759928723],
              Im=np.array([0.27964405117974117, 0.04775406271772287, 0.22616799491875642]),
              U0=0.0)
_P1086 = dict(op={"Ud_p": 0.7620951036452099 + 0.19023529243350648j,
                  "Ud_n": -0.4581861192746495 - 0.017664119227125265j,
                  "Is_p": 0.7281476655821365 + 0.4557637710061687j,
                  "Is_n": 0.043795273698322104 + 0.1427690049971689j, "Z_arm": Z_ARM},
              P=[0.15006483583571953, -0.01980237364623969, 0.4644324112331729],
              idc=[0.09994403777586874, 0.29885085357694985, 0.14831760782600595],
              Im=np.array([0.24945405426123657, 0.6718819903032462, 0.47495838819988506]),
              U0=0.027882668211938893)


def test_newton_step_too_long_for_its_halvings_is_shortened():
    """Deliverable point where the first Newton step was ~1e9 too long (a phase saturated
    radially): the interior point then ended 9 % off the cheapest delivering allocation."""
    d = _P5924
    r = _solve(d["op"], d["P"], d["idc"], d["Im"], d["U0"])
    c = compare(r, d["op"], d["P"], d["idc"], d["Im"], d["U0"], SCALE_PU)
    assert c["kind"] == "feasible" and c["obj_gap"] < 1e-6 and c["res_rel"] < 1e-9


def test_interior_point_answer_is_polished_onto_its_active_limits():
    """Nearly deliverable point: the interior point left U_diff^0DC 1e-7 inside its active
    bound, 8e-6 off in the undelivered power squared; polished, it is on the bound and the
    residual is the smallest any feasible point reaches (Clarabel's, made feasible, is not
    lower)."""
    d = _P1086
    r = _solve(d["op"], d["P"], d["idc"], d["Im"], d["U0"])
    assert abs(r.U0dc) == pytest.approx(d["U0"], rel=1e-14)
    c = compare(r, d["op"], d["P"], d["idc"], d["Im"], d["U0"], SCALE_PU)
    assert c["kind"] == "infeasible" and c["viol"] < 1e-12 and c["f_gap"] <= 0.0
    # against a tight direct solve of the same least-squares problem
    A = method5_matrix(d["op"]["Ud_p"], d["op"]["Ud_n"], d["op"]["Is_p"], d["op"]["Is_n"], Z_ARM,
                       np.array(d["idc"]), SCALE_PU)
    b = np.array(d["P"]) / SCALE_PU[2]
    x = np.r_[np.array([r.I_sum_p.real, r.I_sum_p.imag, r.I_sum_n.real, r.I_sum_n.imag])
              / SCALE_PU[0], r.U0dc / SCALE_PU[1]]
    lim = d["Im"] / SCALE_PU[0]
    z = cp.Variable(5)
    cons = [cp.norm(Lk @ z[:4]) <= rk for Lk, rk in zip(phase_maps(), lim, strict=True)]
    cons.append(cp.abs(z[4]) <= d["U0"] / SCALE_PU[1])
    cp.Problem(cp.Minimize(cp.sum_squares(A @ z - b)), cons).solve(solver="CLARABEL")
    assert np.sum((A @ x - b) ** 2) <= np.sum((A @ z.value - b) ** 2) * (1 + 1e-6)


def test_unit_current_powers_are_two_calls_of_the_identity_bit_for_bit():
    """The one-pass pair (limiter levers, Method 5's effective voltages) is _method_ac_power
    at I_sum+ = 1 and at I_sum+ = j, to the last bit, for every method."""
    from mmcsim.refcalc.power_identity import _method_ac_power, _unit_current_powers

    rng = np.random.default_rng(12)
    for _ in range(50):
        args = tuple(complex(*rng.normal(size=2)) for _ in range(7))
        for m in range(5):
            a, b = np.empty(3), np.empty(3)
            _method_ac_power(m, *args, 1.0 + 0.0j, 0.0j, a)
            _method_ac_power(m, *args, 1.0j, 0.0j, b)
            p = np.full(8, np.nan)
            _unit_current_powers(m, *args, p, 1, p, 5)
            assert np.array_equal(p[1:4], a) and np.array_equal(p[5:8], b)


def test_tiny_currents_respect_a_zero_limit():
    """Requests of 1e-150 ... 1e-300 (whose currents' squares underflow in SI-like units) with
    a zero limit on phase a and 1e-170 on the others: every limit holds. The kernel normalises
    the request, so this passes with or without the fast path's small-limit guard (a search
    over 3000 random points with one request component scaled to 1e-160 ... 1e-300 found no
    violation without it either); it guards the scale invariance the normalisation gives."""
    op, P, idc, Im, U0 = random_points(1, seed=4)[0]
    for scale in (1e-150, 1e-160, 1e-200, 1e-300):
        r = _solve(op, np.array([1.0, 0.0, 0.0]) * scale, idc, np.array([0.0, 1e-170, 1e-170]),
                   U0)
        for k, e in enumerate(_E):
            assert abs(r.I_sum_p * e + r.I_sum_n / e) <= [0.0, 1e-170, 1e-170][k] * (1 + 1e-9)

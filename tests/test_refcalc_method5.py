"""Method 5 (mmcsim.refcalc.method5): model, cvxpy agreement, boundedness, exactness, continuity."""

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
from method5_reference import (  # noqa: E402
    Z_ARM,
    Z_EQ,
    compare,
    controller_idc,
    random_points,
    reference,
    singular_points,
)

from mmcsim.refcalc.compare import operating_point  # noqa: E402
from mmcsim.refcalc.method5 import (  # noqa: E402
    EPS_SMOOTH,
    OUT5_SIZE,
    SCALE_PU,
    SCALE_SI,
    STATUS_CAP,
    STATUS_FAST,
    WORK5_SIZE,
    method5_batch,
    method5_core_prox,
    method5_matrix,
    method5_reference,
    method5_scale,
    proximal_weight,
    solve_method5,
)
from mmcsim.refcalc.method5_analysis import ring_ratio  # noqa: E402
from mmcsim.refcalc.vertical import delivered_power  # noqa: E402

IS_FRT = 0.9404535980921921 - 6.98815735472972e-05j  # internal singular type C, I_s+ (pu)


def _solve(op, P, idc, Im, U0, scale=SCALE_PU):
    return solve_method5(op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], op["Z_arm"], P, idc,
                         Im, U0, scale)


def _x(res, scale=SCALE_PU):
    return np.array([res.I_sum_p.real, res.I_sum_p.imag, res.I_sum_n.real, res.I_sum_n.imag,
                     res.U0dc * scale[0] / scale[1]]) / scale[0]


# ------------------------------------------------------------------------------ model
def test_scales_from_ratings():
    s = method5_scale()
    assert s[0] == pytest.approx(0.5 * 1e9 / (math.sqrt(3) * 325e3))  # 888 A
    assert 24.0e3 < s[1] < 24.5e3  # rated U_diff^0DC headroom
    assert s[2] == pytest.approx(2 * 325e3 / math.sqrt(3) * s[0])
    np.testing.assert_allclose(SCALE_SI, s)
    assert SCALE_PU[2] == pytest.approx(1.0)


def test_matrix_is_the_method4_identity_plus_u0_column():
    rng = np.random.default_rng(5)
    for _ in range(20):
        Ud_p, Ud_n, Is_p, Is_n = (complex(*rng.normal(size=2)) for _ in range(4))
        idc = rng.normal(size=3)
        A = method5_matrix(Ud_p, Ud_n, Is_p, Is_n, Z_ARM, idc, SCALE_PU)
        x = rng.normal(size=5)
        Ip = complex(x[0], x[1]) * SCALE_PU[0]
        In = complex(x[2], x[3]) * SCALE_PU[0]
        P = delivered_power(4, 0j, 0j, Ud_p, Ud_n, Is_p, Is_n, Z_ARM, Ip, In, idc,
                            x[4] * SCALE_PU[1])
        np.testing.assert_allclose(A @ x * SCALE_PU[2], P, atol=1e-12)


def test_phase_power_depends_on_own_current_through_effective_voltage():
    """P^k = -2 Re(E^k conj I^k), E^k = U_diff^k + conj(Z_arm) I_s^k / 2 (the kernel's model)."""
    rng = np.random.default_rng(6)
    for _ in range(20):
        Ud_p, Ud_n, Is_p, Is_n, Ip, In = (complex(*rng.normal(size=2)) for _ in range(6))
        P = delivered_power(4, 0j, 0j, Ud_p, Ud_n, Is_p, Is_n, Z_ARM, Ip, In)
        for k, e in enumerate([1, np.exp(-2j * np.pi / 3), np.exp(2j * np.pi / 3)]):
            E = Ud_p * e + Ud_n / e + np.conj(Z_ARM) * (Is_p * e + Is_n / e) / 2
            Ik = Ip * e + In / e
            assert P[k] == pytest.approx(-2 * (E * np.conj(Ik)).real, abs=1e-12)


def test_fast_path_is_exact_minimum_norm():
    op = operating_point("rated")
    P = np.array([0.02, -0.01, 0.005])
    r = solve_method5(op.Ud_p, op.Ud_n, op.Is_p, op.Is_n, op.Z_arm, P, op.I_dc, 0.5, 0.02,
                      SCALE_PU)
    A = method5_matrix(op.Ud_p, op.Ud_n, op.Is_p, op.Is_n, op.Z_arm, op.I_dc, SCALE_PU)
    np.testing.assert_allclose(_x(r), np.linalg.pinv(A) @ (P / SCALE_PU[2]), rtol=1e-9)
    assert r.status == STATUS_FAST and not r.limited and r.undelivered < 1e-12


# ------------------------------------------------------------------------------ cvxpy
def _check_against_clarabel(pts):
    """Compare the kernel with the lexicographic Clarabel reference on ``pts``.

    Returns a dict of figures. Three measures per point (tests/method5_reference.py):

    - ``viol``: the kernel's worst limit violation (relative);
    - ``f_gap``: the kernel's objective (the problem it solves, eps included) against the
      same objective at Clarabel's answer made feasible: a correct kernel is never above it;
    - ``obj_gap``: the lexicographic objective (cost when deliverable, squared undelivered
      power otherwise), two-sided. It may exceed 1e-6 for two documented reasons only: the
      eps bias of a deliverable point solved by the fast path (at most 2 eps / sigma_min^2
      relative, docs/theory.md 12.4), and, for an undeliverable one, Clarabel's feasibility
      tolerance (~1e-8), which is then the worse of the two feasible points (f_gap < 0).
    """
    eps = SCALE_PU[3]
    fig = dict(n=0, caps=0, zero_limit=0, viol=0.0, f_gap=-np.inf, gaps=[], unexplained=[],
               bias=0, ref_worse=0)
    for i, (op, P, idc, Im, U0) in enumerate(pts):
        r = _solve(op, P, idc, Im, U0)
        c = compare(r, op, P, idc, Im, U0, SCALE_PU)
        if c["kind"] == "trivial":
            continue
        fig["n"] += 1
        fig["caps"] += r.status == STATUS_CAP
        fig["zero_limit"] += bool((np.asarray(Im) == 0).any())
        fig["viol"] = max(fig["viol"], c["viol"])
        fig["f_gap"] = max(fig["f_gap"], c["f_gap"])
        fig["gaps"].append(c["obj_gap"])
        # a deliverable demand is delivered to eps / sigma_min^2 (the regularisation's bias
        # in the weakest direction, docs/theory.md 12.3), and to 1e-7 where that is smaller
        if c["feasible"] and c["res_rel"] > 1e-7 + eps / max(r.sigma_min, 1e-300) ** 2:
            fig["unexplained"].append((i, "undelivered", c["res_rel"], r.sigma_min, r.status))
        if c["obj_gap"] > 1e-6:
            bias = 2 * eps / max(r.sigma_min, 1e-300) ** 2 if r.status == STATUS_FAST else 0.0
            if c["feasible"] and c["obj_gap"] <= 1e-6 + bias:
                fig["bias"] += 1
            elif not c["feasible"] and c["f_gap"] < 0.0:
                fig["ref_worse"] += 1
            else:
                fig["unexplained"].append((i, c["kind"], c["obj_gap"], c["f_gap"], r.status))
    fig["gaps"] = np.array(fig["gaps"])
    return fig


def test_agrees_with_cvxpy_on_random_and_singular_points():
    pts = random_points(80, seed=11, singular_fraction=0.2)
    pts += [(op, np.array([0.05, -0.2, 0.1]), idc, np.full(3, 0.5), 0.02)
            for op, idc in singular_points().values()]
    fig = _check_against_clarabel(pts)
    assert fig["caps"] == 0
    assert fig["viol"] < 1e-8
    assert fig["f_gap"] < 1e-6
    assert fig["gaps"].max() < 1e-6
    assert not fig["unexplained"]


@pytest.mark.slow
def test_agrees_with_cvxpy_on_ten_thousand_points(capsys):
    """10^4 random points (seed 2024): 10 % exactly singular, ~5 % with a phase allowed no
    current, ~5 % with no U_diff^0DC; about 190 s. Measured (docs/theory.md 12.4): no
    iteration cap, worst violation 3e-12, never above the feasible reference by more than
    5e-8, ten points with a lexicographic gap above 1e-6, each explained."""
    t0 = time.perf_counter()
    fig = _check_against_clarabel(random_points(10_000, seed=2024, singular_fraction=0.1))
    g = fig["gaps"]
    with capsys.disabled():
        print(f"\n10^4 cvxpy comparison: {time.perf_counter() - t0:.0f} s, {fig['n']} points "
              f"({fig['zero_limit']} with a zero phase limit), iteration caps {fig['caps']}, "
              f"worst violation {fig['viol']:.1e}, worst objective above the feasible "
              f"reference {fig['f_gap']:.1e}; lexicographic gap: max {g.max():.1e}, "
              f"0.999-quantile {np.quantile(g, 0.999):.1e}, {(g > 1e-6).sum()} above 1e-6 "
              f"({fig['bias']} eps bias, {fig['ref_worse']} reference the worse), "
              f"unexplained {fig['unexplained']}")
    assert fig["zero_limit"] > 300  # the degenerate cones are exercised
    assert fig["caps"] == 0
    assert fig["viol"] < 1e-8
    assert fig["f_gap"] < 1e-6
    assert not fig["unexplained"]


# ------------------------------------------------------------------------------ boundedness
_cplx = st.one_of(
    st.complex_numbers(max_magnitude=1e6, allow_nan=False, allow_infinity=False),
    st.sampled_from([0j, complex(math.nan, 0.0), complex(math.inf, 1.0), complex(1e300, -1e300)]),
)
_f = st.floats(allow_nan=True, allow_infinity=True, width=64)


def _assert_finite_within_limits(out, Im, U0):
    """The kernel's guarantee for any input: finite outputs, each phase current within its
    limit plus 1e-9 of the largest (the guard's slack), U_diff^0DC within its bound."""
    assert np.isfinite(out).all()
    Im = np.array(Im, float)
    lim = np.where(np.isnan(Im) | (Im < 0), 0.0, Im)
    Ip, In = complex(out[0], out[1]), complex(out[2], out[3])
    for k, e in enumerate([1, np.exp(-2j * np.pi / 3), np.exp(2j * np.pi / 3)]):
        assert abs(Ip * e + In / e) <= lim[k] * (1 + 1e-9) + 1e-9 * max(lim.max(), 0) + 1e-300
    u0 = 0.0 if (U0 != U0 or U0 < 0) else U0
    assert abs(out[8]) <= u0 * (1 + 1e-12)


@settings(max_examples=300, deadline=None)
@given(Ud_p=_cplx, Ud_n=_cplx, Is_p=_cplx, Is_n=_cplx, P=st.lists(_f, min_size=3, max_size=3),
       idc=st.lists(_f, min_size=3, max_size=3), Im=st.lists(_f, min_size=3, max_size=3),
       U0=_f)
# found by this test in CI: currents of 4e-175 in two phases allowed none, 1 ulp beyond the
# guard's slack (their squares underflowed in the fast path's inside check, and the fast path
# then skipped the guard); a zero-limit phase must now carry no current to pass as inside
@example(Ud_p=0j, Ud_n=0j, Is_p=2.4501014174130084e-224 + 0j, Is_n=0j,
         P=[0.0, 0.0, 6.640029001898444e+38], idc=[0.0, 0.0, 1.0],
         Im=[0.0, 0.0, 4.076214288495368e-166], U0=0.0)
def test_bounded_and_finite_for_any_input(Ud_p, Ud_n, Is_p, Is_n, P, idc, Im, U0):
    out = np.empty(OUT5_SIZE)
    Im = np.array(Im)
    method5_reference(0j, 0j, Ud_p, Ud_n, Is_p, Is_n, Z_ARM, np.array(P), np.array(idc), Im,
                      U0, SCALE_PU, out)
    _assert_finite_within_limits(out, Im, U0)


@settings(max_examples=200, deadline=None)
@given(name=st.sampled_from(sorted(singular_points())), scale=st.floats(1e-3, 1e3),
       P=st.lists(st.floats(-2, 2), min_size=3, max_size=3), imax=st.floats(0, 1),
       u0=st.floats(0, 0.1))
def test_bounded_at_the_exactly_singular_points(name, scale, P, imax, u0):
    op, idc = singular_points()[name]
    r = _solve(op, np.array(P) * scale, idc, imax, u0)
    assert np.isfinite(_x(r)).all() and np.isfinite(r.undelivered)
    for e in (1.0, np.exp(-2j * np.pi / 3), np.exp(2j * np.pi / 3)):  # phases a, b, c
        assert abs(r.I_sum_p * e + r.I_sum_n / e) <= imax * (1 + 1e-8) + 1e-12
    assert abs(r.U0dc) <= u0 * (1 + 1e-12)


# ------------------------------------------------------------------------------ exactness
def test_exact_delivery_wherever_a_solution_within_the_limits_exists():
    rng = np.random.default_rng(7)
    worst = 0.0
    for op, _P, idc, Im, U0 in random_points(300, seed=3, singular_fraction=0.0):
        if Im.min() == 0.0 or U0 == 0.0:
            continue
        A = method5_matrix(op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], op["Z_arm"], idc,
                           SCALE_PU)
        # a deliverable demand: the power of an allocation strictly inside the limits
        x = rng.normal(size=5)
        Ip, In = complex(x[0], x[1]), complex(x[2], x[3])
        pk = max(abs(Ip * e + In / e) for e in (1, np.exp(-2j * np.pi / 3),
                                                  np.exp(2j * np.pi / 3)))
        x[:4] *= rng.uniform(0.2, 0.999) * (Im.min() / SCALE_PU[0]) / pk
        x[4] = rng.uniform(-0.999, 0.999) * U0 / SCALE_PU[1]
        P = A @ x * SCALE_PU[2]
        r = _solve(op, P, idc, Im, U0)
        worst = max(worst, r.undelivered / np.linalg.norm(P))
    assert worst < 1e-7


def test_per_phase_limits_and_zero_bounds():
    op = operating_point("internal-C")
    P = np.array([0.3, -0.2, 0.1])
    r = solve_method5(op.Ud_p, op.Ud_n, op.Is_p, op.Is_n, op.Z_arm, P, op.I_dc,
                      [0.4, 0.05, 0.2], 0.0, SCALE_PU)
    assert r.U0dc == 0.0 and r.limited
    mags = [abs(r.I_sum_p * e + r.I_sum_n / e)
            for e in (1, np.exp(-2j * np.pi / 3), np.exp(2j * np.pi / 3))]
    assert all(m <= lim * (1 + 1e-9) for m, lim in zip(mags, [0.4, 0.05, 0.2], strict=True))
    r0 = solve_method5(op.Ud_p, op.Ud_n, op.Is_p, op.Is_n, op.Z_arm, P, op.I_dc, 0.0, 0.0,
                       SCALE_PU)
    assert r0.I_sum_p == 0 and r0.I_sum_n == 0 and r0.U0dc == 0
    assert r0.undelivered == pytest.approx(np.linalg.norm(P))


def test_zero_u0_bound_with_active_current_limits_matches_cvxpy():
    """A controller sample (grid sequence sag |U-|/|U+| = 1.33 at 300 deg, headroom limiter):
    U0max = 0 (no U_diff^0DC headroom) and one phase's allowed current well below the others.
    The interior-point fallback once ended at its iteration cap with 41 MW undelivered where
    22.9 MW is the optimum (found by the Method 5 map, issue 15); the kernel must reach the
    cvxpy optimum."""
    from mmcsim.plant.params import MMCParams
    from mmcsim.refcalc.method5 import method5_scale

    pp = MMCParams()
    scale = method5_scale(pp.S_n, pp.U_n, pp.U_dc, pp.z_s_pu, pp.z_arm_pu, 0.5, 0.95, 0.31)
    op = {"Ud_p": 93445.65701562156 + 49448.45056844324j,
          "Ud_n": 67564.6556273225 - 105252.20332650423j,
          "Is_p": 1670.7094855784628 - 0.10684069665982321j,
          "Is_n": 0.03736339615965706 - 0.011545511167264953j, "Z_arm": pp.Z_arm}
    P = np.array([-8038038.705895822, -40247224.109435506, 6391128.437306432])
    idc = np.array([413.33793211802083, -77.00496089488043, 413.3125347609125])
    imax = np.array([156.27360744473856, 484.18501329205117, 244.4268216303085])
    for fac in (1.0, 1.5):
        res = _solve(op, P, idc, imax * fac, 0.0, scale)
        ref = reference(op, P, idc, imax * fac, 0.0, scale)
        assert res.status != 2 and res.U0dc == 0.0
        assert res.undelivered == pytest.approx(ref["r"] * scale[2], rel=1e-6)


def test_batch_equals_scalar_and_si_equals_pu():
    pts = random_points(40, seed=9)
    b = method5_batch([p[0]["Ud_p"] for p in pts], [p[0]["Ud_n"] for p in pts],
                      [p[0]["Is_p"] for p in pts], [p[0]["Is_n"] for p in pts], Z_ARM,
                      [p[1] for p in pts], [p[2] for p in pts], [p[3] for p in pts],
                      [p[4] for p in pts], SCALE_PU)
    for i, (op, P, idc, Im, U0) in enumerate(pts):
        r = _solve(op, P, idc, Im, U0)
        assert b.I_sum_p[i] == r.I_sum_p and b.U0dc[i] == r.U0dc
    # the same point in SI units gives the same allocation
    op, P, idc, Im, U0 = pts[0]
    ub, ib = 325e3 / math.sqrt(3), 1e9 / (math.sqrt(3) * 325e3)
    rs = solve_method5(op["Ud_p"] * ub, op["Ud_n"] * ub, op["Is_p"] * ib, op["Is_n"] * ib,
                       Z_ARM * ub / ib, P * ub * ib, idc * ib, Im * ib, U0 * ub, SCALE_SI)
    rp = _solve(op, P, idc, Im, U0)
    assert rs.I_sum_p / ib == pytest.approx(rp.I_sum_p, rel=1e-6, abs=1e-9)
    assert rs.U0dc / ub == pytest.approx(rp.U0dc, rel=1e-6, abs=1e-9)


# ------------------------------------------------------------------------------ continuity
def _path(ratio, ang_deg, idc_kind, scale, P=(0.02, -0.01, 0.005), u0=0.02):
    up = 0.5
    un = up * ratio * np.exp(1j * math.radians(ang_deg))
    udp = up + Z_EQ * IS_FRT
    if idc_kind == "ctrl":
        idc = np.array([controller_idc(udp, u, IS_FRT, 0j, 0.003) for u in un])
    else:
        idc = np.full((ratio.size, 3), 0.28)
    b = method5_batch(udp, un, IS_FRT, 0j, Z_ARM, np.array(P), idc, 0.5, u0, scale)
    X = np.column_stack([b.I_sum_p.real, b.I_sum_p.imag, b.I_sum_n.real, b.I_sum_n.imag,
                         b.U0dc / u0 * 0.5]) / 0.5
    return X, b


@pytest.mark.parametrize("ring", [1.0, 1.1260947664955672])
@pytest.mark.parametrize("idc_kind", ["ctrl", "bal"])
@pytest.mark.parametrize("ang", [0.0, 40.0, 137.0])
def test_continuous_across_the_rings_of_methods_0_to_3(ring, idc_kind, ang):
    r = ring + np.linspace(-0.005, 0.005, 1001)
    X, _ = _path(r, ang, idc_kind, SCALE_PU)
    assert np.abs(np.diff(X, axis=0)).max() < 2e-3  # per 1e-5 of |U-|/|U+|


@pytest.mark.parametrize("idc_kind", ["ctrl", "bal"])
@pytest.mark.parametrize("ang", [0.0, 137.0])
def test_own_ring_continuous_with_eps_smooth_and_steep_when_exact(idc_kind, ang):
    ring = ring_ratio(0.5, IS_FRT, Z_EQ - Z_ARM / 2, Z_ARM)
    assert ring == pytest.approx(1.0825426753076517, rel=1e-9)  # = Method 4's 3x3 ring
    r = ring + np.linspace(-0.005, 0.005, 1001)
    s = SCALE_PU.copy()
    s[3] = EPS_SMOOTH
    X, b = _path(r, ang, idc_kind, s)
    smooth = np.abs(np.diff(X, axis=0)).max()
    assert smooth < 0.15  # per 1e-5 of the ratio
    # with the exact default the saturated currents flip within ~1e-5 of the ring (documented)
    X0, b0 = _path(r, ang, idc_kind, SCALE_PU)
    step = np.abs(np.diff(X0, axis=0)).max(axis=1)
    assert abs(r[step.argmax()] - ring) < 5e-3
    assert step.max() > 5 * smooth


# ------------------------------------------------------------------------------ proximal term
def _prox(op, P, idc, Im, U0, xp, rho, scale=SCALE_PU):
    out, mat, wk = np.empty(OUT5_SIZE), np.empty((3, 3)), np.empty(WORK5_SIZE)
    method5_core_prox(0j, 0j, op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], op["Z_arm"],
                      np.asarray(P, float), np.asarray(idc, float), np.asarray(Im, float),
                      float(U0), scale, out, mat, wk, np.asarray(xp, float), float(rho))
    return out


def _prox_points():
    pts = random_points(60, seed=23, singular_fraction=0.2)
    pts += [(op, np.array([0.05, -0.2, 0.1]), idc, np.full(3, 0.5), 0.02)
            for op, idc in singular_points().values()]
    return pts


def test_proximal_kernel_with_zero_weight_is_method5_core_bit_for_bit():
    rng = np.random.default_rng(3)
    for op, P, idc, Im, U0 in _prox_points():
        ref = np.empty(OUT5_SIZE)
        method5_reference(0j, 0j, op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], op["Z_arm"],
                          np.asarray(P, float), np.asarray(idc, float),
                          np.asarray(Im, float), float(U0), SCALE_PU, ref)
        # with rho = 0 the centre is ignored, whatever it is
        got = _prox(op, P, idc, Im, U0, rng.normal(size=5), 0.0)
        assert np.array_equal(ref, got)


def _prox_check(op, P, idc, Im, U0, xs, rho):
    """The proximal kernel at centre ``xs`` (scaled units) against Clarabel on the same problem.

    Returns (status, objective gap, worst violation): the gap is the kernel's objective minus
    Clarabel's answer's (made feasible when ``feasible``; relative), so a correct kernel is
    never above it beyond Clarabel's tolerance.
    """
    import cvxpy as cp
    from method5_reference import feasible_projection, phase_maps

    sc = SCALE_PU
    o = _prox(op, P, idc, Im, U0, np.r_[xs[:4] * sc[0], xs[4] * sc[1]], rho)
    x = np.r_[o[0:4] / sc[0], o[8] / sc[1]]
    A = method5_matrix(op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], op["Z_arm"], idc, sc)
    b = np.asarray(P, float) / sc[2]
    lim = np.broadcast_to(np.asarray(Im, float), (3,)) / sc[0]
    uh = U0 / sc[1]

    def f(z):
        return (0.5 * np.sum((A @ z - b) ** 2) + 0.5 * sc[3] * z @ z
                + 0.5 * rho * np.sum((z - xs) ** 2))

    z = cp.Variable(5)
    cons = [cp.norm(Lk @ z[:4]) <= r for Lk, r in zip(phase_maps(), lim, strict=True)]
    cons.append(cp.abs(z[4]) <= uh)
    cp.Problem(cp.Minimize(0.5 * cp.sum_squares(A @ z - b) + 0.5 * sc[3] * cp.sum_squares(z)
                           + 0.5 * rho * cp.sum_squares(z - xs)), cons).solve(solver="CLARABEL")
    fr = f(feasible_projection(np.asarray(z.value), lim, uh))
    viol = max([np.linalg.norm(Lk @ x[:4]) - r for Lk, r in zip(phase_maps(), lim, strict=True)]
               + [abs(x[4]) - uh])
    return int(o[14]), (f(x) - fr) / max(abs(fr), 1e-300), viol


def test_proximal_kernel_agrees_with_cvxpy():
    """min 1/2|Ax-b|^2 + eps/2|x|^2 + rho/2|x-x_p|^2 over the limits, against Clarabel.

    Includes the exactly singular points of Methods 0-5 and U+ = U- = 0 with I_dc = 0 (no
    authority: the answer is the centre's projection on the limits).
    """
    rng = np.random.default_rng(7)
    worst, viol = -np.inf, 0.0
    for op, P, idc, Im, U0 in _prox_points():
        xs = rng.normal(size=5) * 0.3  # centre, scaled units
        rho = 10.0 ** rng.uniform(-3.0, 1.0)
        _, gap, v = _prox_check(op, P, idc, Im, U0, xs, rho)
        worst, viol = max(worst, gap), max(viol, v)
    assert worst < 1e-6, worst
    assert viol < 1e-8, viol


@pytest.mark.slow
def test_proximal_kernel_at_the_controllers_weight_on_random_points(capsys):
    """The controller's kernel (rho = proximal_weight at the rated point, 0.041) on 3000 random
    points (seed 5, 10 % exactly singular, zero limits included) with random centres: never
    at the iteration cap, never above Clarabel's answer made feasible by more than 1e-6
    (measured 1.9e-9), limits held (2e-12). About 45 s."""
    rho = proximal_weight(0.95 * 1000e6 / (3 * 640e3), method5_scale(), 200.0, 1e-4)
    rng = np.random.default_rng(99)
    worst, viol, status = -np.inf, 0.0, []
    for op, P, idc, Im, U0 in random_points(3000, seed=5, singular_fraction=0.1):
        st_, gap, v = _prox_check(op, P, idc, Im, U0, rng.normal(size=5) * 0.3, rho)
        status.append(st_)
        worst, viol = max(worst, gap), max(viol, v)
    st = np.array(status)
    with capsys.disabled():
        print(f"\nproximal kernel, rho = {rho:.4f}, 3000 points: fast {np.mean(st == 0):.1%}, "
              f"Newton {np.mean(st == 1):.1%}, interior point {np.mean(st == 4):.1%}, cap "
              f"{np.mean(st == STATUS_CAP):.1%}; worst objective above the feasible reference "
              f"{worst:.1e}, worst violation {viol:.1e}")
    assert not (st == STATUS_CAP).any()
    assert worst < 1e-6
    assert viol < 1e-8


def test_proximal_weight_rule():
    """rho = sigma_u^2 / (2 pi f_cc T): U_diff^0DC's direction at the rated DC current follows
    within the additive current loop's time constant (0.041 for Table II, docs/theory.md 12.7)."""
    s = method5_scale()
    idc = 0.95 * 1000e6 / (3 * 640e3)
    rho = proximal_weight(idc, s, 200.0, 1e-4)
    sig2 = (2 * idc * s[1] / s[2]) ** 2
    # per update the U_diff^0DC direction keeps rho/(rho + sigma^2) of its error: after one
    # time constant of the current loop (8 updates) e^-1 of it
    n = 1.0 / (2 * math.pi * 200.0 * 1e-4)
    assert (rho / (rho + sig2)) ** n == pytest.approx(math.exp(-1.0), rel=0.1)
    assert rho == pytest.approx(0.0413, rel=0.01)


@settings(max_examples=300, deadline=None)
@given(Ud_p=_cplx, Ud_n=_cplx, Is_p=_cplx, Is_n=_cplx, P=st.lists(_f, min_size=3, max_size=3),
       idc=st.lists(_f, min_size=3, max_size=3), Im=st.lists(_f, min_size=3, max_size=3),
       U0=_f, xp=st.lists(_f, min_size=5, max_size=5), rho=_f)
def test_proximal_kernel_bounded_and_finite_for_any_input(Ud_p, Ud_n, Is_p, Is_n, P, idc, Im,
                                                          U0, xp, rho):
    op = {"Ud_p": Ud_p, "Ud_n": Ud_n, "Is_p": Is_p, "Is_n": Is_n, "Z_arm": Z_ARM}
    out = _prox(op, P, idc, Im, U0, xp, rho)
    _assert_finite_within_limits(out, Im, U0)


@pytest.mark.parametrize("big", [math.inf, 1e300, 1e100, 1e6])
def test_a_very_large_limit_on_one_phase_does_not_loosen_the_others(big):
    """Limits [0.1, big, 0.05]: phases a and c stay within their own limits.

    Found in review: with an infinite limit on phase b the solvers' scales (the interior
    point's floor, the guard's slack, both relative to the largest limit) became 1e200, and
    phases a and c came back up to 3 pu over their 0.1 / 0.05 pu limits. Now a limit above
    the largest phase current any optimum can carry is capped there (exact), and the guard's
    slack is relative to the problem's current scale.
    """
    rng = np.random.default_rng(0)
    Im = np.array([0.1, big, 0.05])
    for _ in range(300):
        def c(s=1.0):
            return complex(*rng.normal(scale=s, size=2))
        op = {"Ud_p": c(), "Ud_n": c(), "Is_p": c(), "Is_n": c(0.1), "Z_arm": Z_ARM}
        r = _solve(op, rng.normal(size=3), rng.normal(0.3, 0.1, size=3), Im, 0.02)
        cur = [abs(r.I_sum_p * e + r.I_sum_n / e)
               for e in (1.0, np.exp(-2j * np.pi / 3), np.exp(2j * np.pi / 3))]
        slack = 1e-9 * max(0.1, max(cur))
        assert cur[0] <= 0.1 * (1 + 1e-9) + slack and cur[2] <= 0.05 * (1 + 1e-9) + slack, cur
        assert np.isfinite(_x(r)).all()

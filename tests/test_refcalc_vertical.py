"""Checks of mmcsim.refcalc.vertical against the identity, the paper and brute force."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from numba import njit

from mmcsim.control.controller import ControlConfig
from mmcsim.refcalc.sequences import ALPHA, phase_phasor, phasor_to_inst
from mmcsim.refcalc.vertical import (
    OUT_SIZE,
    PINV_METHODS,
    RCOND,
    ac_additive_reference,
    ac_additive_reference_batch,
    delivered_power,
    matrix_diagnostics,
    method_matrix,
    solve_reference,
    vertical_power_phase,
)

TWO_PI_3 = 2 * math.pi / 3
SQ3 = math.sqrt(3.0)
rng = np.random.default_rng(12345)


def rc(scale=1.0):
    return complex(*rng.normal(scale=scale, size=2))


# ----------------------------------------------------------------------------------------------
# The paper's printed Method-4 entries (eq:matrix, list M11..M33), typed in for testing only.
# Magnitudes/angles: U+ = Ud_p, U- = Ud_n, I+ = Is_p, I- = Is_n, Z = |Z_arm|, rho = angle(Z_arm).
# ----------------------------------------------------------------------------------------------
def paper_M(Ud_p, Ud_n, Is_p, Is_n, Z_arm, corrected):
    Up, tp = abs(Ud_p), np.angle(Ud_p)
    Un, tn = abs(Ud_n), np.angle(Ud_n)
    Ip, pp = abs(Is_p), np.angle(Is_p)
    In, pn = abs(Is_n), np.angle(Is_n)
    Z, r = abs(Z_arm), np.angle(Z_arm)
    cos, sin = np.cos, np.sin
    M11 = Z * (-Ip * cos(r - pp) - In * cos(r - pn)) - 2 * Up * cos(tp) - 2 * Un * cos(tn)
    M12 = Z * (Ip * sin(r - pp) + In * sin(r - pn)) - 2 * Up * sin(tp) - 2 * Un * sin(tn)
    M13 = M11
    if corrected:
        M21 = Z * (-Ip * cos(r - pp - TWO_PI_3) - In * cos(r - pn))
    else:
        M21 = Z * (Ip * cos(r - pp - TWO_PI_3) - In * cos(r - pn))
    M21 += -2 * Up * cos(tp + TWO_PI_3) - 2 * Un * cos(tn)
    M22 = (Z * (-Ip * cos(r - pp - math.pi / 6) + In * sin(r - pn))
           - 2 * Up * cos(tp + math.pi / 6) - 2 * Un * sin(tn))
    if corrected:
        M23 = Z * (-Ip * cos(r - pp) - In * cos(r - pn + TWO_PI_3))
    else:
        M23 = Z * (-Ip * sin(r - pp) - In * cos(r - pn + TWO_PI_3))
    M23 += -2 * Un * cos(tn - TWO_PI_3) - 2 * Up * cos(tp)
    M31 = (Z * (-Ip * cos(r - pp + TWO_PI_3) - In * cos(r - pn))
           - 2 * Up * cos(tp - TWO_PI_3) - 2 * Un * cos(tn))
    M32 = (Z * (Ip * cos(r - pp + math.pi / 6) + In * sin(r - pn))
           + 2 * Up * cos(tp - math.pi / 6) - 2 * Un * sin(tn))
    M33 = (Z * (-Ip * cos(r - pp) - In * cos(r - pn - TWO_PI_3))
           - 2 * Un * cos(tn + TWO_PI_3) - 2 * Up * cos(tp))
    return np.array([[M11, M12, M13], [M21, M22, M23], [M31, M32, M33]])


def paper_det_sing(Z_arm, Is_p, Ud_p):
    """Paper eq. (sing): det M for U_diff+ = U_diff-, I_s- = 0."""
    Z, rho = abs(Z_arm), np.angle(Z_arm)
    I, ph = abs(Is_p), np.angle(Is_p)
    U, th = abs(Ud_p), np.angle(Ud_p)
    return (-3 * Z**3 * I**3 * SQ3 * np.cos(rho - ph) / 2
            - 3 * U * SQ3 * I**2 * Z**2 * np.cos(2 * rho - 2 * ph + th)
            - 6 * I * SQ3 * U**2 * Z * np.cos(2 * th + rho - ph)
            - 6 * I * np.cos(rho - ph) * SQ3 * U**2 * Z
            - 6 * I**2 * np.cos(th) * SQ3 * U * Z**2)


def random_point():
    return dict(Ug_p=rc(), Ug_n=rc(0.5), Ud_p=rc(), Ud_n=rc(0.5), Is_p=rc(), Is_n=rc(0.3),
                Z_arm=complex(abs(rng.normal(0.02)), abs(rng.normal(0.15))))


def test_method4_matrix_matches_paper_except_misprints():
    for _ in range(50):
        op = random_point()
        M = method_matrix(4, **op)
        Mc = paper_M(op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], op["Z_arm"], True)
        Mp = paper_M(op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], op["Z_arm"], False)
        np.testing.assert_allclose(M, Mc, atol=1e-12, rtol=1e-12)
        # the printed M21 and M23 really differ (when I_s+ != 0), the other entries coincide
        mask = np.ones((3, 3), bool)
        mask[1, 0] = mask[1, 2] = False
        np.testing.assert_allclose(M[mask], Mp[mask], atol=1e-12, rtol=1e-12)
        assert abs(M[1, 0] - Mp[1, 0]) > 1e-6 and abs(M[1, 2] - Mp[1, 2]) > 1e-6


def test_printed_adjugate_entry_23_sign():
    M = method_matrix(4, **random_point())
    adj = np.linalg.det(M) * np.linalg.inv(M)
    (M11, M12, M13), (M21, M22, M23), (M31, M32, M33) = M
    assert adj[1, 2] == pytest.approx(M13 * M21 - M11 * M23, rel=1e-9)  # corrected
    assert adj[1, 2] != pytest.approx(M11 * M23 - M13 * M21, rel=1e-3)  # printed
    assert adj[0, 0] == pytest.approx(M22 * M33 - M23 * M32, rel=1e-9)
    assert adj[2, 1] == pytest.approx(M12 * M31 - M11 * M32, rel=1e-9)


def test_matrix_is_the_identity_on_random_currents():
    """M @ x equals the identity evaluated phase by phase with the method's voltages."""
    for method in range(5):
        op = random_point()
        Isp, Isn = rc(), rc()
        if method not in PINV_METHODS:
            Isp = complex(Isp.real, 0.0)
        M = method_matrix(method, **op)
        x = np.array([Isn.real, Isn.imag, Isp.real, Isp.imag])[: M.shape[1]]
        V = (op["Ug_p"], op["Ug_n"]) if method in (0, 1) else (op["Ud_p"], op["Ud_n"])
        P = []
        for k in range(3):
            Isum = phase_phasor(Isp, Isn, k)
            Usum = -2 * op["Z_arm"] * Isum if method == 4 else 0j
            P.append(vertical_power_phase(phase_phasor(*V, k), Usum, Isum,
                                          phase_phasor(op["Is_p"], op["Is_n"], k), 0.0, 0.0))
        np.testing.assert_allclose(M @ x, P, atol=1e-12)


def test_matrix_entries_are_the_identity_at_unit_unknowns_bit_for_bit():
    """Each column of the method matrix is the identity (``_method_ac_power``) at one unit
    unknown, to the last bit (Methods 0-3 write the entries out for U_sum = 0; a zero entry
    may differ in its sign only). Random points, and points with exact zeros."""
    from mmcsim.refcalc.power_identity import _build_matrix, _method_ac_power

    r = np.random.default_rng(77)
    M = np.empty((3, 4))
    p = np.empty(3)
    units = ((0j, 1 + 0j), (0j, 1j), (1 + 0j, 0j), (1j, 0j))  # (I_sum+, I_sum-) per column
    for i in range(3000):
        method = i % 5
        op = random_point()
        if i % 7 == 0:
            op["Ug_n"], op["Ud_n"] = 0j, 0j
        if i % 11 == 0:
            op["Ug_p"], op["Ud_p"] = complex(r.normal(), 0.0), complex(0.0, r.normal())
        args = (op["Ug_p"], op["Ug_n"], op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"],
                op["Z_arm"])
        _build_matrix(method, *args, M, p)
        for j, (ip, in_) in enumerate(units):
            _method_ac_power(method, *args, ip, in_, p)
            assert np.array_equal(M[:, j], p), (method, j, M[:, j] - p)


@pytest.mark.parametrize("reciprocal", [True, False], ids=["kernel", "limiter"])
def test_register_paths_are_the_array_kernels_bit_for_bit(reciprocal):
    """The scalar solve (``vertical._method_solve``), 3x3 (Methods 0, 2, 4) and 3x4 (Methods 1,
    3), against the array kernels it stands for (``_build_matrix``, ``_factor``,
    ``_smallest_sv``, ``_solve_refined``), step by step in the same order: the same currents
    and sigma_min to the last bit on unlimited, regular points. In both of its forms: the
    reference kernel's (the scales' reciprocals, currents y max|b| (1/s)) and the limiter's
    (``RULE_SCALE`` without a limit: divided by the scales, currents (y max|b|) / s).
    """
    from mmcsim.refcalc.limiter import REF_OUT_SIZE, RULE_SCALE, limited_reference
    from mmcsim.refcalc.linalg3 import _factor, _smallest_sv, _solve_refined
    from mmcsim.refcalc.power_identity import _build_matrix

    r = np.random.default_rng(2024)
    M = np.empty((3, 4))
    A = np.empty((4, 4))
    v = np.empty((3, 4))
    w = np.empty((8, 4))
    out = np.empty(REF_OUT_SIZE)
    checked = 0
    for i in range(1000):
        method = i % 5
        n = 4 if method in (1, 3) else 3
        op = random_point()
        P = r.normal(scale=0.02, size=3)
        Idc = 0.28 + 0.02 * r.normal(size=3)
        U0 = 0.01 * r.normal()
        args = (op["Ug_p"], op["Ug_n"], op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"],
                op["Z_arm"])
        if reciprocal:
            ac_additive_reference(method, *args, P, Idc, U0, 1e6, out)
            if out[4] or out[7]:
                continue  # limited or singular: not the path compared here
        else:
            limited_reference(method, RULE_SCALE, 0.0, *args, P, Idc, U0, np.full(3, 1e6), out)
            if out[8] != 1.0 or out[7]:
                continue  # scaled or singular: not the path compared here
        u0 = 0.0 if method == 0 else U0
        b = P + 2.0 * u0 * Idc
        bmax = float(np.max(np.abs(b)))
        _build_matrix(method, *args, M, w[6])
        s = float(np.max(np.abs(M[:, :n])))
        if reciprocal:
            M[:, :n] *= 1.0 / s
            bn = b * (1.0 / bmax)
        else:
            M[:, :n] /= s
            bn = b / bmax
        r_prod = _factor(M, n, A, v, w[0])
        smin = _smallest_sv(M, n, abs(r_prod))
        y = np.zeros(4)
        _solve_refined(M, n, A, v, w[0], r_prod, bn, y, w[1], w[2])
        x = y * (bmax * (1.0 / s)) if reciprocal else (y * bmax) / s
        assert (out[0], out[1], out[2], out[3]) == (x[2], x[3], x[0], x[1]), (i, method)
        assert out[5] == s * smin, (i, method)
        checked += 1
    assert checked > 800


def test_identity_against_time_domain_brute_force():
    omega = 2 * math.pi * 50
    t = np.arange(4000) / 4000 / 50  # one period
    for _ in range(20):
        Udp, Udn, Ud0 = rc(), rc(), rc(0.2)
        Usp, Usn = rc(0.1), rc(0.1)
        Isp, Isn = rc(), rc(0.5)
        Ip, In = rc(0.3), rc(0.3)
        U0, Usum_dc = rng.normal(), 3.4 + rng.normal()
        Idc = rng.normal(size=3)
        for k in range(3):
            e = np.exp(1j * ALPHA[k])
            Ud = Udp * e + Udn / e + Ud0
            Us = Usp * e + Usn / e
            Is = Isp * e + Isn / e
            Isum = Ip * e + In / e
            ud = phasor_to_inst(Ud, omega, t) + U0
            us = phasor_to_inst(Us, omega, t) + Usum_dc
            i_s = phasor_to_inst(Is, omega, t)
            isum = phasor_to_inst(Isum, omega, t) + Idc[k]
            uu, ul = -ud + us / 2, ud + us / 2
            iu, il = i_s / 2 + isum, -i_s / 2 + isum
            p_bf = np.mean(uu * iu - ul * il)
            p_id = vertical_power_phase(Ud, Us, Isum, Is, U0, Idc[k])
            # the sampled mean over a whole period is exact for these products (discrete
            # orthogonality): rounding of a 4000-term sum of order-1 terms only
            assert p_bf == pytest.approx(p_id, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("method", range(5))
def test_unlimited_results_deliver_requested_power(method):
    for _ in range(30):
        op = random_point()
        P = rng.normal(scale=0.05, size=3)
        Idc = 0.3 + 0.05 * rng.normal(size=3)
        U0 = 0.02 * rng.normal()
        r = solve_reference(method, **op, P_ref=P, I_dc=Idc, U0dc=U0, I_max=1e6)
        assert not r.limited and not r.singular
        if method not in PINV_METHODS:
            assert r.I_sum_p.imag == 0.0
        Pd = delivered_power(method, **op, Isum_p=r.I_sum_p, Isum_n=r.I_sum_n, I_dc=Idc, U0dc=U0)
        np.testing.assert_allclose(Pd, P, atol=1e-12)
        assert r.undelivered < 1e-12
        d = matrix_diagnostics(method_matrix(method, **op))
        # the kernel's estimate against LAPACK's SVD: measured 9e-13 over 150 random points;
        # 1e-11 leaves room for the worse-conditioned draws
        assert r.sigma_min == pytest.approx(d["sigma_min"], rel=1e-11)


@pytest.mark.parametrize("method", PINV_METHODS)
def test_pinv_methods_are_minimum_norm_moore_penrose(method):
    op = random_point()
    P = rng.normal(scale=0.05, size=3)
    Idc = np.full(3, 0.3)
    U0 = 0.01
    M = method_matrix(method, **op)
    x = np.linalg.pinv(M) @ (P + 2 * U0 * Idc)
    r = solve_reference(method, **op, P_ref=P, I_dc=Idc, U0dc=U0)
    np.testing.assert_allclose([r.I_sum_n.real, r.I_sum_n.imag, r.I_sum_p.real, r.I_sum_p.imag],
                               x, atol=1e-12)


def test_method0_ignores_udiff0():
    op = random_point()
    P, Idc = np.array([0.01, 0.0, -0.02]), np.full(3, 0.3)
    assert solve_reference(0, **op, P_ref=P, I_dc=Idc, U0dc=0.3) == solve_reference(
        0, **op, P_ref=P, I_dc=Idc, U0dc=0.0)


# ----------------------------------------------------------------------------------------------
# Singularities
# ----------------------------------------------------------------------------------------------
def sag_sequences(kind, V):
    if kind == "B":
        Ua, Ub, Uc = V, -0.5 - 1j * SQ3 / 2, -0.5 + 1j * SQ3 / 2
        a = np.exp(2j * math.pi / 3)
        return (Ua + a * Ub + a * a * Uc) / 3, (Ua + a * a * Ub + a * Uc) / 3
    return {
        "C": ((1 + V) / 2, (1 - V) / 2),
        "D": ((1 + V) / 2, -(1 - V) / 2),
        "E": ((1 + 2 * V) / 3, (1 - V) / 3),
        "F": ((1 + 2 * V) / 3, -(1 - V) / 3),
        "G": ((1 + 2 * V) / 3, (1 - V) / 3),
    }[kind]


def test_method0_det_closed_form():
    for _ in range(30):
        Up, Un = rc(), rc()
        d = np.linalg.det(method_matrix(0, Up, Un, 0, 0))
        assert d == pytest.approx(-12 * SQ3 * Up.real * (abs(Up) ** 2 - abs(Un) ** 2), rel=1e-9)


@pytest.mark.parametrize("kind", ["C", "D", "E", "F", "G"])
@pytest.mark.parametrize("rot", [0.0, TWO_PI_3, -TWO_PI_3])
def test_method0_singular_at_singular_sags(kind, rot):
    P, Idc = np.array([0.02, -0.01, 0.005]), np.full(3, 0.3)
    Up, Un = sag_sequences(kind, 0.0)
    Un = Un * np.exp(1j * rot)
    r = solve_reference(0, Up, Un, 0, 0, 0, 0, 0, P_ref=P, I_dc=Idc, I_max=1.0)
    assert r.singular
    assert matrix_diagnostics(method_matrix(0, Up, Un, 0, 0))["rcond"] < 1e-14
    for V in (0.05, 0.3, 0.7, 1.0):
        Up, Un = sag_sequences(kind, V)
        r = solve_reference(0, Up, Un * np.exp(1j * rot), 0, 0, 0, 0, 0, P_ref=P, I_dc=Idc)
        assert not r.singular and r.undelivered < 1e-12


@pytest.mark.parametrize("V", [0.0, 0.3, 0.9])
def test_method0_not_singular_for_type_B(V):
    Up, Un = sag_sequences("B", V)
    r = solve_reference(0, Up, Un, 0, 0, 0, 0, 0, P_ref=[0.02, -0.01, 0.0], I_dc=[0.3] * 3)
    assert not r.singular and r.undelivered < 1e-12


def test_method2_singular_when_udiff_p_equals_udiff_n():
    for _ in range(10):
        Ud = rc()
        r = solve_reference(2, 0, 0, Ud, Ud, rc(), 0, 0.01 + 0.15j, [0.02, 0.0, -0.01], [0.3] * 3)
        assert r.singular
        r = solve_reference(2, 0, 0, Ud, 0.8 * Ud, rc(), 0, 0.01 + 0.15j, [0.02, 0, -0.01],
                            [0.3] * 3)
        assert not r.singular


def internal_C():
    Z_s, Z_arm = 0.005 + 0.18j, 0.01 + 0.15j
    Z_eq = Z_s + Z_arm / 2
    Is_p = 0.24 * np.exp(1j * math.radians(87.75)) / Z_eq
    Ug_p = 0.5 + 0j
    Ud_p = Ug_p + Z_eq * Is_p
    return dict(Ug_p=Ug_p, Ug_n=Ud_p, Ud_p=Ud_p, Ud_n=Ud_p, Is_p=Is_p, Is_n=0j, Z_arm=Z_arm)


def test_method4_internal_C_not_singular_and_det_equals_eq_sing():
    op = internal_C()
    # the paper's printed values, to the rounding of their last digit (measured 0.94045,
    # 0.56305, 25.209 deg)
    assert abs(op["Is_p"]) == pytest.approx(0.94, abs=0.005)
    assert abs(op["Ud_p"]) == pytest.approx(0.563, abs=5e-4)
    assert math.degrees(np.angle(op["Ud_p"])) == pytest.approx(25.2, abs=0.05)  # paper: 25.49
    M = method_matrix(4, **op)
    assert np.linalg.det(M) == pytest.approx(paper_det_sing(op["Z_arm"], op["Is_p"], op["Ud_p"]),
                                             rel=1e-9)
    r = solve_reference(4, **op, P_ref=[0.02, -0.01, 0.005], I_dc=[0.15] * 3, U0dc=0.0)
    assert not r.singular and r.undelivered < 1e-12
    assert solve_reference(2, **op, P_ref=[0.02, -0.01, 0.005], I_dc=[0.15] * 3).singular
    # eq. (sing) holds with all angles measured in the frame of the phasors (any frame)
    for _ in range(20):
        Z, Isp, Udp = complex(0.01, 0.15) * (1 + 0.3 * rng.normal()), rc(), rc()
        d = np.linalg.det(method_matrix(4, 0, 0, Udp, Udp, Isp, 0, Z))
        assert d == pytest.approx(paper_det_sing(Z, Isp, Udp), rel=1e-9, abs=1e-12)


# ----------------------------------------------------------------------------------------------
# Robustness: edge cases and properties
# ----------------------------------------------------------------------------------------------
def _peak(r):
    return max(abs(phase_phasor(r.I_sum_p, r.I_sum_n, k)) for k in range(3))


@pytest.mark.parametrize("method", range(5))
def test_zero_and_huge_inputs_are_finite(method):
    cases = [
        dict(Ug_p=0, Ug_n=0, Ud_p=0, Ud_n=0, Is_p=0, Is_n=0, Z_arm=0),
        dict(Ug_p=1e300, Ug_n=-1e300j, Ud_p=1e300, Ud_n=1e-300, Is_p=1e300, Is_n=0, Z_arm=1e300),
        dict(Ug_p=1e-300, Ug_n=0, Ud_p=1e-300, Ud_n=0, Is_p=1e-300, Is_n=0, Z_arm=1e-300),
        dict(Ug_p=complex("nan"), Ug_n=complex("inf"), Ud_p=complex("nan"), Ud_n=1, Is_p=1,
             Is_n=complex("-inf"), Z_arm=0.1j),
    ]
    for op in cases:
        for P, Idc, U0, Imax in [([1e300, -1e300, 1e300], [1e300] * 3, 1e300, 1.0),
                                 ([1.0, 0, 0], [0.0] * 3, 0.0, np.inf),
                                 ([0.0, 0, 0], [0.3] * 3, 0.0, 0.0),
                                 ([np.nan, np.inf, -np.inf], [np.nan] * 3, np.nan, np.nan)]:
            out = np.empty(OUT_SIZE)
            ac_additive_reference(method, *(complex(op[k]) for k in op),
                                  np.array(P, float), np.array(Idc, float), U0, Imax, out)
            assert np.all(np.isfinite(out)), (op, P, out)


finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
cplx = st.one_of(st.complex_numbers(max_magnitude=1e4, allow_nan=False, allow_infinity=False),
                 st.sampled_from([0j, 1 + 0j, 0.5 + 0j, -0.5 + 0j, 1j]))


@settings(max_examples=300, deadline=None)
@given(method=st.integers(0, 4), Ugp=cplx, Ugn=cplx, Udp=cplx, Udn=cplx, Isp=cplx, Isn=cplx,
       Z=cplx, P=st.lists(finite, min_size=3, max_size=3),
       Idc=st.lists(finite, min_size=3, max_size=3), U0=finite,
       Imax=st.floats(min_value=0.0, max_value=1e3), same=st.booleans())
# found by this test in CI: a subnormal U_g- made the matrix scale's reciprocal overflow
@example(method=0, Ugp=0j, Ugn=2.225073858507e-311 + 0j, Udp=0j, Udn=-0.5 + 0j, Isp=0j, Isn=0j,
         Z=0j, P=[9.929842043618434e-81, 808818.3355010706, 502117.8725034648],
         Idc=[267194.5274584228, -212051.84546684893, 2.410266132966366e-305], U0=-999999.0,
         Imax=24.38874409929848, same=False)
# found by this test in CI: a request of 7e-291 in a singular direction gave phase currents of
# 1e-291 whose squares underflowed, so the zero limit did not act
@example(method=0, Ugp=0.5 + 0j, Ugn=-0.5 + 0j, Udp=0j, Udn=0j, Isp=0j, Isn=0j, Z=0j,
         P=[1.0, 0.0, 7.205374863081551e-291], Idc=[0.0, 0.0, 0.0], U0=0.0, Imax=0.0,
         same=False)
def test_property_finite_and_within_limit(method, Ugp, Ugn, Udp, Udn, Isp, Isn, Z, P, Idc, U0,
                                          Imax, same):
    if same:  # exactly singular voltage sets for Methods 0-3
        Ugn, Udn = Ugp, Udp
    r = solve_reference(method, Ugp, Ugn, Udp, Udn, Isp, Isn, Z, P, Idc, U0, Imax)
    vals = [r.I_sum_p.real, r.I_sum_p.imag, r.I_sum_n.real, r.I_sum_n.imag, r.sigma_min,
            r.undelivered]
    assert all(math.isfinite(v) for v in vals)
    pk = _peak(r)
    assert pk <= Imax * (1 + 1e-9) + 1e-300
    b = np.array(P) + (0.0 if method == 0 else 2 * U0 * np.array(Idc))
    if r.limited:
        assert pk == pytest.approx(Imax, rel=1e-9, abs=1e-300)
    elif not r.singular:
        # not limited and not singular: delivered exactly (relative to the demand). A property
        # bound over arbitrary inputs down to the rank tolerance (condition numbers up to
        # 1/RCOND), not a multiple of a measured figure
        assert r.undelivered <= 1e-6 * (np.abs(b).max() + 1e-300) + 1e-300
    if method not in PINV_METHODS:
        assert r.I_sum_p.imag == 0.0


def test_flag_set_when_limited_near_singularity():
    Up, Un = sag_sequences("C", 1e-6)
    r = solve_reference(0, Up, Un, 0, 0, 0, 0, 0, [0.02, -0.01, 0.005], [0.3] * 3, I_max=0.5)
    assert r.limited and not r.singular and _peak(r) == pytest.approx(0.5)
    assert r.undelivered > 0.005


def test_batch_equals_scalar_kernel():
    N = 200
    ops = [random_point() for _ in range(N)]
    arr = {k: np.array([o[k] for o in ops]) for k in ops[0]}
    P = rng.normal(scale=0.05, size=(N, 3))
    Idc = 0.3 + 0.1 * rng.normal(size=(N, 3))
    U0 = 0.01 * rng.normal(size=N)
    for method in range(5):
        res = ac_additive_reference_batch(method, **arr, P_ref=P, I_dc=Idc, U0dc=U0, I_max=0.05)
        for i in range(0, N, 17):
            r = solve_reference(method, **ops[i], P_ref=P[i], I_dc=Idc[i], U0dc=U0[i],
                                I_max=0.05)
            assert res.I_sum_p[i] == r.I_sum_p and res.I_sum_n[i] == r.I_sum_n
            assert res.limited[i] == r.limited and res.singular[i] == r.singular


@njit
def _caller(out):
    P = np.array([0.01, -0.02, 0.0])
    Idc = np.array([0.3, 0.3, 0.3])
    ac_additive_reference(4, 1.0 + 0j, 0j, 1.02 + 0.1j, 0.01j, 0.9 + 0.1j, 0j, 0.01 + 0.15j,
                          P, Idc, 0.0, 1.0, out)


def test_kernel_callable_from_numba():
    out = np.empty(OUT_SIZE)
    _caller(out)
    assert np.all(np.isfinite(out)) and out[6] < 1e-12 and out[1] == 0.0


@pytest.mark.parametrize("method", PINV_METHODS)
def test_rank_tolerance_decides_truncation_as_documented(method):
    """RCOND = 1e-10 (docs/theory.md, the controller's default pinv_rcond) is the threshold on
    sigma_min / ||M||_F (M scaled by its largest entry) below which the truncated-SVD
    solution is returned. Its voltages a relative distance eps from |U+| = |U-| give
    sigma_min / ||M||_F = 0.408 eps (numpy SVD), so eps = 2e-10 and 3e-10 lie either side.

    Independent references: numpy's SVD for the ratio, ``numpy.linalg.pinv(M, rcond=RCOND)``
    (truncated) and ``pinv(M, rcond=1e-15)`` (full) for the solutions. Measured: truncated
    side 5e-16 from numpy's, regular side 1.75e-7 (condition number 7e9).
    """
    assert RCOND == 1e-10 and ControlConfig().pinv_rcond == RCOND
    P = np.array([0.01, -0.005, 0.002])
    for eps, truncated in ((2e-10, True), (3e-10, False)):
        op = dict(Ug_p=1.0 + 0j, Ug_n=0j, Ud_p=1.0 + 0j, Ud_n=0j, Is_p=0.9 + 0j, Is_n=0j,
                  Z_arm=0.01 + 0.15j)
        key = "Ug" if method == 1 else "Ud"  # Method 1 uses U_g, Method 3 U_diff
        op.update({f"{key}_p": 0.5 + 0j, f"{key}_n": 0.5 * (1 - eps) + 0j})
        M = method_matrix(method, **op)
        Ms = M / np.abs(M).max()
        sv = np.linalg.svd(Ms, compute_uv=False)
        assert (sv[-1] / np.linalg.norm(Ms) <= RCOND) == truncated, sv[-1]
        r = solve_reference(method, **op, P_ref=P, I_dc=np.full(3, 0.3), U0dc=0.0)
        assert r.singular == truncated
        y = np.array([r.I_sum_n.real, r.I_sum_n.imag, r.I_sum_p.real, r.I_sum_p.imag])
        if truncated:
            x = np.linalg.pinv(M, rcond=RCOND) @ P
            # well conditioned once truncated: rounding of a few eps (20x the measured 5e-16,
            # for LAPACK builds that order the SVD differently)
            tol = 1e-14
        else:
            x = np.linalg.pinv(M, rcond=1e-15) @ P
            tol = 2.2e-16 * sv[0] / sv[-1]  # a-priori rounding bound, cond * eps = 1.6e-6
        assert np.linalg.norm(y - x) <= tol * np.linalg.norm(x), (eps, y, x)


def test_simp_matrices_Z_rows_phase_b_c_sign_misprint():
    """eq:Pu_l_b_simp / Pu_l_c_simp: the off-diagonal Z_arm entries carry -+2pi/3 with the wrong
    sign; the identity (and eq:Pu_l_b before substitution) gives the opposite sign."""
    for k, sgn in ((1, 1.0), (2, -1.0)):  # phase b: printed +2pi/3 in (3,2); phase c: -2pi/3
        Z, Isp, Isn = 0.01 + 0.15j, rc(), rc()
        Isum_n, Isum_p = rc(), rc()
        rho, Za = np.angle(Z), abs(Z)
        # identity: Z_arm term of P^k for I_s+ with I_sum- only, and I_s- with I_sum+ only
        t32 = vertical_power_phase(0j, -2 * Z * phase_phasor(0j, Isum_n, k), 0j,
                                   phase_phasor(Isp, 0j, k), 0.0, 0.0)
        t41 = vertical_power_phase(0j, -2 * Z * phase_phasor(Isum_p, 0j, k), 0j,
                                   phase_phasor(0j, Isn, k), 0.0, 0.0)
        ang32 = rho + np.angle(Isum_n) - np.angle(Isp)
        ang41 = rho + np.angle(Isum_p) - np.angle(Isn)
        mag32, mag41 = Za * abs(Isp) * abs(Isum_n), Za * abs(Isn) * abs(Isum_p)
        printed32 = -mag32 * np.cos(ang32 + sgn * TWO_PI_3)
        printed41 = -mag41 * np.cos(ang41 - sgn * TWO_PI_3)
        assert t32 == pytest.approx(-mag32 * np.cos(ang32 - sgn * TWO_PI_3))
        assert t41 == pytest.approx(-mag41 * np.cos(ang41 + sgn * TWO_PI_3))
        assert abs(t32 - printed32) > 1e-6 and abs(t41 - printed41) > 1e-6


# ----------------------------------------------------------------------------------------------
# The allocation-free linear algebra of the kernel against LAPACK (numpy)
# ----------------------------------------------------------------------------------------------
def _random_matrix(gen, n, log_sv):
    """3 x n matrix (in a 3 x 4 array) with singular values 10**log_sv and random vectors."""
    U, _ = np.linalg.qr(gen.normal(size=(3, 3)))
    V, _ = np.linalg.qr(gen.normal(size=(n, n)))
    S = np.zeros((3, n))
    S[:, :3] = np.diag(10.0 ** np.asarray(log_sv))
    M = np.zeros((3, 4))
    M[:, :n] = U @ S @ V.T
    return M / np.abs(M).max()


@pytest.mark.parametrize("n", [3, 4])
def test_smallest_singular_value_against_lapack(n):
    """sigma_min of the kernel (closed form or Newton) against numpy's SVD.

    From well conditioned to 1e-9: 1e-11 relative where the smallest singular value is simple
    (ratio to the next >= 1.01) and the rank deficiency at most one (sigma_2 >= 1e-3
    sigma_max; closer to rank one the Gram invariants lose about eps (sigma_max / sigma_2)^2
    relative). At a double one (ratio 1 + 1e-9) the root of the nearly flat characteristic
    polynomial is only known to |d sigma| ~ sqrt(eps) sigma_max^2 / sigma_min (docs/theory.md
    section 4); required: 20 sqrt(eps) = 3e-7 in those units.
    """
    from mmcsim.refcalc.linalg3 import _smallest_sv

    gen = np.random.default_rng(7)
    for k in range(3000):
        if k % 3 == 0:
            log_sv = np.sort(np.r_[gen.uniform(-9, 0), gen.uniform(-3, 0, size=2)])
            log_sv[1] = max(log_sv[1], log_sv[0] + 0.005)
        elif k % 3 == 1:
            log_sv = np.sort(gen.uniform(-0.5, 0, size=3))
            log_sv[1] = max(log_sv[1], log_sv[0] + 0.005)
        else:  # double smallest singular value
            log_sv = np.sort(gen.uniform(-3, 0, size=3))
            log_sv[1] = log_sv[0] + 4e-10
        M = _random_matrix(gen, n, log_sv)
        sv = np.linalg.svd(M[:, :n], compute_uv=False)
        got = _smallest_sv(M, n, float(np.prod(sv)))
        if k % 3 != 2:
            assert got == pytest.approx(sv[-1], rel=1e-11), (k, sv)
        else:
            assert abs(got - sv[-1]) * sv[-1] / sv[0] ** 2 <= 3e-7, (k, sv)


def test_cubic_root_start_against_trigonometric_form():
    """The polynomial h(s) of the smallest-eigenvalue closed form (docs/theory.md section 4).

    x = -1/2 - s h(s), s = sqrt((1 - r)/2), must be the trigonometric root
    cos(acos(r)/3 + 2 pi/3) of 4x^3 - 3x = r that it replaces, to 2e-11 over r in [-1, 1]
    (fit error 9e-12; the Newton polish of the eigenvalue takes it on to rounding level), and
    h must be the root of h^2 (3 + 2 s h) = 1 (Newton's method in long double) to 1e-11.
    """
    from mmcsim.refcalc.linalg3 import _cubic_root_h

    r = np.r_[-1.0, 1.0, np.linspace(-1.0, 1.0, 20_001), 1.0 - np.logspace(-16, 0, 200)]
    s = np.sqrt(0.5 * (1.0 - r))
    h = np.array([_cubic_root_h(v) for v in s])
    x = -0.5 - s * h
    x_trig = np.cos(np.arccos(r) / 3.0 + 2.0 * math.pi / 3.0)
    assert np.max(np.abs(x - x_trig)) <= 2e-11
    h_exact = np.full_like(s, 1.0 / SQ3, dtype=np.longdouble)  # Newton, converged
    for _ in range(60):
        h_exact -= (h_exact ** 2 * (3 + 2 * s * h_exact) - 1) / (6 * h_exact * (1 + s * h_exact))
    assert np.max(np.abs(h - h_exact.astype(float))) <= 1e-11
    assert np.max(np.abs(4.0 * x ** 3 - 3.0 * x - r)) <= 1e-10


@pytest.mark.parametrize("n", [3, 4])
def test_truncated_svd_solve_against_lapack(n):
    """The one-sided Jacobi truncated-SVD solution against numpy's lstsq with the same rank
    tolerance, on full-rank, rank-2 and rank-1 matrices (dropped singular values 1e-13)."""
    from mmcsim.refcalc.linalg3 import _svd_solve

    gen = np.random.default_rng(11)
    W = np.empty((4, 4))
    V = np.empty((3, 4))
    for k in range(600):
        rank = 3 - k % 3
        log_sv = np.sort(gen.uniform(-2, 0, size=3))[::-1].copy()
        log_sv[rank:] = -13.0
        M = _random_matrix(gen, n, log_sv)
        b = gen.normal(size=4)
        y = np.empty(4)
        _svd_solve(M, n, b, y, RCOND, W, V)
        ref = np.linalg.lstsq(M[:, :n], b[:3], rcond=RCOND)[0]
        assert np.allclose(y[:n], ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max()), (k, rank)


def test_finite_for_subnormal_tiny_and_huge_entries():
    """Every output finite for phasors, powers and currents mixing 0, subnormal, tiny, ordinary
    and huge magnitudes (20 000 points per method, batch kernel and Method 5's).

    Before the TINY guard of the matrix scale and the request (the reciprocal of a subnormal
    overflows to inf) this generator, run on 200 000 points per method, gave non-finite rows
    for every one of Methods 0-4 (85 / 21 / 26 / 27 / 3).
    """
    from mmcsim.refcalc.method5 import OUT5_SIZE, method5_loop, method5_scale
    from mmcsim.refcalc.vertical import ac_additive_reference_loop

    rng = np.random.default_rng(1)
    mags = np.array([0.0, 2.2e-311, 1e-300, 1e-200, 1e-160, 1e-140, 1e-20, 0.5, 1.0, 1e4, 3e5,
                     1e100, 1e300])
    n = 20_000

    def real(shape):
        x = rng.choice(mags, shape) * rng.choice([-1.0, 1.0], shape)
        m = rng.random(shape) < 0.5
        x[m] = rng.normal(0.0, 1e5, m.sum())
        return np.ascontiguousarray(x)

    def cplx_(shape=n):
        return real(shape) + 1j * real(shape)

    for method in range(5):
        out = np.zeros((n, OUT_SIZE))
        ac_additive_reference_loop(method, *(cplx_() for _ in range(7)), real((n, 3)),
                                   real((n, 3)), real(n), np.abs(real(n)), out)
        assert np.isfinite(out).all(), method
    out5 = np.zeros((n, OUT5_SIZE))
    method5_loop(*(cplx_() for _ in range(7)), real((n, 3)), real((n, 3)),
                 np.ascontiguousarray(np.abs(real((n, 3)))), np.abs(real(n)), method5_scale(),
                 out5)
    assert np.isfinite(out5).all()

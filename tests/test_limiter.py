"""AC additive current limiter (mmcsim.refcalc.limiter, issue 14).

- the headroom kernel never allows a current that violates the constraints it computes (checked
  against an independent time-domain evaluation of the same arm model, any current direction);
- it yields in the stated priority (grid current, then DC currents and U_diff^0DC, then the
  vertical AC additive current);
- the limited references stay inside the per-phase limits for every rule, never NaN;
- the scale rule is the library kernel's rule (one implementation), the clip levers are the
  identity's, the damped solution is continuous through a singularity;
- the phasor model of the headroom agrees with the simulated arms (independent check).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmcsim.plant.params import MMCParams
from mmcsim.refcalc.limiter import (
    BIND_NAMES,
    HEAD_OUT_SIZE,
    REF_OUT_SIZE,
    RULE_CLIP,
    RULE_DAMP,
    RULE_SCALE,
    _phase_levers,
    ac_headroom,
    arm_mean_energies,
    damping_lambda,
    headroom_params,
    limited_reference,
    rated_arm_rms_current,
)
from mmcsim.refcalc.power_identity import (
    _build_matrix,
    _unit_current_powers,
    vertical_power_phase,
)
from mmcsim.refcalc.sequences import phase_phasor
from mmcsim.refcalc.udiff0 import udiff0_bound
from mmcsim.refcalc.vertical import TINY, ac_additive_reference

P = MMCParams()
W = P.omega
C = P.C_arm
EN = P.E_arm_nom
IB = P.I_base
UDC = P.U_dc
I_RMS = 1.3 * rated_arm_rms_current(P.S_n, P.U_dc, P.I_base)
I_PK = 0.9 * 2.0 * math.sqrt(2.0) * IB
E_LO = EN * 0.6**2
E_HI = EN * 1.3**2
MV = 2.0 * UDC / P.N


def _par(E_ref=EN, **kw):
    d = dict(U_dc=UDC, C_arm=C, omega=W, Z_arm=P.Z_arm, I_arm_rms_max=I_RMS,
             i_arm_peak_max=I_PK, E_lo=E_LO, E_hi=E_HI, margin_v=MV, E_ref=E_ref)
    d.update(kw)
    return headroom_params(**d)


def _random_point(rng):
    ub = P.U_base
    Ud_p = ub * rng.uniform(0.2, 1.1) * np.exp(1j * rng.uniform(-np.pi, np.pi))
    Ud_n = ub * rng.uniform(0.0, 0.6) * np.exp(1j * rng.uniform(-np.pi, np.pi))
    Is_p = IB * rng.uniform(0.0, 1.0) * np.exp(1j * rng.uniform(-np.pi, np.pi))
    Is_n = IB * rng.uniform(0.0, 0.2) * np.exp(1j * rng.uniform(-np.pi, np.pi))
    I_dc = IB * rng.uniform(-0.1, 0.35, 3)
    U0 = rng.uniform(-20e3, 20e3)
    E = EN * rng.uniform(0.7, 1.3, 6)
    return Ud_p, Ud_n, Is_p, Is_n, I_dc, U0, E


def _time_domain_check(Ud, Is, idc, U0, Ebar_u, Ebar_l, I, vref, n=720):
    """Exact (time-domain) evaluation of the limiter's arm model for one phase and current I.

    Returns the smallest margins [rating RMS, rating peak, top, bottom, energy low, energy high]
    of the two arms (>= 0 means respected). Independent of the kernel's closed forms: the
    waveforms are sampled and the energy is integrated numerically.
    """
    t = np.arange(n) / n * 2 * np.pi / W
    e = np.exp(1j * W * t)
    Z = P.Z_arm
    res = np.full(6, np.inf)
    for s, Ebar in ((1.0, Ebar_u), (-1.0, Ebar_l)):
        Uh = UDC / 2 - s * U0
        u = Uh - math.sqrt(2) * np.real((s * Ud + Z * I) * e)
        i = idc + math.sqrt(2) * np.real((s * Is / 2 + I) * e)
        p = u * i
        p = p - p.mean()  # the mean is the slow energy drift, not the swing
        E = np.cumsum(p) * (t[1] - t[0])
        E = E - E.mean() + Ebar
        vb = vref if vref > 0 else math.sqrt(2 * Ebar / C)
        # capacitor voltage: exact sqrt of the energy about the arm's mean at vbar
        v = np.sqrt(np.maximum(2 * (E - Ebar + 0.5 * C * vb**2) / C, 0.0))
        res[0] = min(res[0], I_RMS - math.sqrt(np.mean(i**2)))
        res[1] = min(res[1], I_PK - np.max(np.abs(i)))
        res[2] = min(res[2], np.min(v - u) - MV)
        res[3] = min(res[3], np.min(u) - MV)
        res[4] = min(res[4], np.min(E) - E_LO)
        res[5] = min(res[5], E_HI - np.max(E))
    return res


def test_headroom_never_exceeded_time_domain():
    """Any current direction with |I^k| = I_max^k respects every constraint (time domain)."""
    rng = np.random.default_rng(14)
    par = _par(E_ref=0.0)  # measured means, so the check is the exact arm model
    out = np.empty(HEAD_OUT_SIZE)
    n_pos = 0
    for _ in range(300):
        Ud_p, Ud_n, Is_p, Is_n, I_dc, U0, E = _random_point(rng)
        ac_headroom(Ud_p, Ud_n, Is_p, Is_n, I_dc, U0, E, par, out)
        assert np.all(np.isfinite(out)) and np.all(out[0:3] >= 0.0)
        for k in range(3):
            Ud = phase_phasor(Ud_p, Ud_n, k)
            Is = phase_phasor(Is_p, Is_n, k)
            if out[k] <= 0.0:
                continue
            n_pos += 1
            for ang in np.linspace(-np.pi, np.pi, 13)[:-1]:
                I = out[k] * np.exp(1j * ang)
                m = _time_domain_check(Ud, Is, I_dc[k], U0, E[k], E[3 + k], I, 0.0)
                # second order of the sqrt and the 50/100 Hz phase alignment are covered
                # conservatively by the kernel; allow 0.2 % of the quantities' scales
                tol = np.array([2e-3 * I_RMS, 2e-3 * I_PK, 2e-3 * UDC, 1e-6 * UDC,
                                2e-3 * EN, 2e-3 * EN])
                assert np.all(m >= -tol), (k, ang, m, BIND_NAMES[int(out[3 + k])])
    assert n_pos > 200


def test_headroom_yields_in_priority():
    """The AC additive current gets what the grid current, the DC currents and U_diff^0DC leave.

    Where the arm current rating binds, more grid or DC current leaves less AC additive current;
    where the arm voltage binds, more |U_diff^0DC| leaves less; a grid current that takes the
    whole rating leaves none. The limiter changes neither the grid current nor the DC currents
    (it has no output for them), and the U_diff^0DC bound is computed without the AC additive
    current (U_diff^0DC before it).
    """
    par = _par()
    out = np.empty(HEAD_OUT_SIZE)
    E = np.full(6, EN)

    def imax(Ud, Is, Idc, U0):
        ac_headroom(Ud + 0j, 0.05 * P.U_base * np.exp(0.4j), Is + 0j, 0j, np.full(3, Idc), U0,
                    E, par, out)
        return out[0:3].copy(), out[3:6].copy()

    # rating binds (small differential voltage: plenty of voltage headroom)
    lo_v = 0.3 * P.U_base
    base, code = imax(lo_v, 0.5 * IB, 0.2 * IB, 0.0)
    assert np.all(code == 1)
    prev = base
    for Is in (0.6, 0.8, 1.0):
        cur, code = imax(lo_v, Is * IB, 0.2 * IB, 0.0)
        assert np.all(code == 1) and np.all(cur < prev)
        prev = cur
    prev = base
    for Idc in (0.25, 0.3, 0.4):
        cur, code = imax(lo_v, 0.5 * IB, Idc * IB, 0.0)
        assert np.all(code == 1) and np.all(cur < prev)
        prev = cur
    assert np.all(imax(lo_v, 2.0 * I_RMS, 0.0, 0.0)[0] < 1e-6)
    # arm voltage binds (differential voltage near the arm's range)
    hi_v = 1.13 * P.U_base
    prev, code = imax(hi_v, 0.3 * IB, 0.1 * IB, 0.0)
    assert np.all((code == 2) | (code == 3))
    for U0 in (2e3, 4e3, 6e3):
        cur, code = imax(hi_v, 0.3 * IB, 0.1 * IB, U0)
        assert np.all(cur <= prev + 1e-9) and np.any(cur < prev)
        prev = cur
    b = udiff0_bound(UDC, hi_v + 0j, 0j, 0.05 * UDC / 2, UDC)
    assert b > 0.0  # U_diff^0DC keeps its own bound, whatever the AC additive current


def test_headroom_binding_codes_and_rated_point():
    """At the rated point: about 0.15 pu, set by the arm-voltage (top) headroom, below the
    0.19 pu the arm current rating leaves with the worst alignment."""
    par = _par()
    out = np.empty(HEAD_OUT_SIZE)
    from mmcsim.plant.params import OperatingPoint
    from mmcsim.plant.steady import steady_state

    ss = steady_state(P, OperatingPoint())
    E = np.full(6, EN)
    ac_headroom(ss.U_diff, 0j, ss.I_s, 0j, np.full(3, ss.I_dc), 0.0, E, par, out)
    assert np.allclose(out[0:3], out[0])
    rating = math.sqrt(I_RMS**2 - ss.I_dc**2) - abs(ss.I_s) / 2
    assert rating == pytest.approx(0.189 * IB, rel=0.01)
    assert out[3] == 2 and out[0] < rating
    assert 0.12 * IB < out[0] < 0.18 * IB
    # without the voltage margin and with the energy band opened the arm voltage (top) still
    # binds, at a larger current (0.161 against 0.149 pu): the capacitor voltage itself, not
    # its margin, sets the limit at the rated point
    i_rated = out[0]
    par2 = _par(margin_v=0.0, E_lo=0.0, E_hi=1e30)
    ac_headroom(ss.U_diff, 0j, ss.I_s, 0j, np.full(3, ss.I_dc), 0.0, E, par2, out)
    assert out[3] == 2 and out[0] > i_rated
    # with the rating out of reach as well the top voltage binds, far lower: the rating also
    # caps the current in the quadratic terms of the swing (i_cap), which then bound nothing
    par3 = _par(I_arm_rms_max=1e9, i_arm_peak_max=1e9, margin_v=0.0, E_lo=0.0, E_hi=1e30)
    ac_headroom(ss.U_diff, 0j, ss.I_s, 0j, np.full(3, ss.I_dc), 0.0, E, par3, out)
    assert out[3] == 2 and out[0] < i_rated


def test_headroom_never_nan_on_garbage():
    par = _par()
    out = np.empty(HEAD_OUT_SIZE)
    bad = (np.nan, np.inf, -np.inf, 1e300, 0.0, 2.2e-311, 1e-200)  # incl. subnormal, tiny
    rng = np.random.default_rng(1)
    for _ in range(200):
        z = [complex(rng.choice(bad), rng.choice(bad)) for _ in range(4)]
        idc = np.array([rng.choice(bad) for _ in range(3)])
        E = np.array([rng.choice(bad) for _ in range(6)])
        ac_headroom(z[0], z[1], z[2], z[3], idc, float(rng.choice(bad)), E, par, out)
        assert np.all(np.isfinite(out)) and np.all(out[0:3] >= 0.0)


def _ref_inputs(rng, sing=False):
    ub = P.U_base
    Ug_p = ub * rng.uniform(0.3, 1.0) + 0j
    Ug_n = (abs(Ug_p) if sing else ub * rng.uniform(0, 0.8)) * np.exp(1j * rng.uniform(-3, 3))
    Is_p = IB * rng.uniform(0.3, 1.0) * np.exp(1j * rng.uniform(-0.5, 0.5))
    Is_n = 0j
    Ud_p = Ug_p + P.Z_eq * Is_p
    Ud_n = Ug_n
    P_ref = 1e6 * rng.uniform(-80, 80, 3)
    I_dc = IB * rng.uniform(0.05, 0.3, 3)
    U0 = rng.uniform(-10e3, 10e3)
    return Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, P_ref, I_dc, U0


@pytest.mark.parametrize("rule", [RULE_SCALE, RULE_CLIP, RULE_DAMP])
def test_limited_reference_inside_limits(rule):
    rng = np.random.default_rng(7 + rule)
    out = np.empty(REF_OUT_SIZE)
    lam = damping_lambda(44.43, UDC, W)
    for j in range(400):
        Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, P_ref, I_dc, U0 = _ref_inputs(rng, sing=j % 4 == 0)
        I_max = IB * rng.uniform(0.0, 0.5, 3)
        method = j % 5
        limited_reference(method, rule, lam, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, P.Z_arm,
                          P_ref, I_dc, U0, I_max, out)
        assert np.all(np.isfinite(out))
        Ip = complex(out[0], out[1])
        In = complex(out[2], out[3])
        for k in range(3):
            assert abs(phase_phasor(Ip, In, k)) <= I_max[k] * (1 + 1e-12) + 1e-9
        if method in (0, 2, 4):
            assert out[1] == 0.0  # Im I_sum+ = 0 of the 3x3 methods
        assert 0.0 <= out[8] <= 1.0


def test_limited_reference_never_nan_on_garbage():
    out = np.empty(REF_OUT_SIZE)
    bad = (np.nan, np.inf, -np.inf, 1e300, 0.0, 1.0, 2.2e-311, 1e-200)  # incl. subnormal
    rng = np.random.default_rng(3)
    for _ in range(300):
        z = [complex(rng.choice(bad), rng.choice(bad)) for _ in range(7)]
        P_ref = np.array([rng.choice(bad) for _ in range(3)])
        idc = np.array([rng.choice(bad) for _ in range(3)])
        imx = np.array([rng.choice(bad) for _ in range(3)])
        for rule in (0, 1, 2):
            limited_reference(int(rng.integers(-1, 6)), rule, float(rng.choice(bad)), *z,
                              P_ref, idc, float(rng.choice(bad)), imx, out)
            assert np.all(np.isfinite(out))


def test_scale_rule_is_the_library_rule():
    """With equal limits on the phases, RULE_SCALE returns the library kernel's solution."""
    rng = np.random.default_rng(11)
    a = np.empty(8)
    b = np.empty(REF_OUT_SIZE)
    for j in range(200):
        Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, P_ref, I_dc, U0 = _ref_inputs(rng)
        imax = IB * rng.choice([0.05, 0.5, 1e9])
        method = j % 5
        ac_additive_reference(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, P.Z_arm, P_ref, I_dc,
                              U0, imax, a)
        limited_reference(method, RULE_SCALE, 0.0, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n,
                          P.Z_arm, P_ref, I_dc, U0, np.full(3, imax), b)
        scale = max(np.abs(a[0:4]).max(), 1.0)
        np.testing.assert_allclose(b[0:4], a[0:4], rtol=1e-9, atol=1e-9 * scale)
        assert b[5] == pytest.approx(a[5], rel=1e-9)
        assert b[7] == a[7]


def test_tiny_matrix_has_no_authority_only_where_its_reciprocal_is_taken():
    """A matrix whose largest entry is below TINY: the reference kernel (normalising by
    reciprocals, which would overflow) returns no current and flags it singular; the limiter
    (dividing by the scale) solves it like any other."""
    rng = np.random.default_rng(31)
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, P_ref, I_dc, _ = _ref_inputs(rng)
    k = 1e-160 / abs(Ud_p)  # differential voltage scaled so that |M| ~ 1e-160 < TINY
    P_tiny = P_ref * 1e-170 / np.max(np.abs(P_ref))
    a = np.empty(8)
    b = np.empty(REF_OUT_SIZE)
    for method in (2, 3):
        ac_additive_reference(method, Ug_p, Ug_n, Ud_p * k, Ud_n * k, 0j, 0j, 0j, P_tiny,
                              I_dc, 0.0, 1e12, a)
        limited_reference(method, RULE_SCALE, 0.0, Ug_p, Ug_n, Ud_p * k, Ud_n * k, 0j, 0j,
                          0j, P_tiny, I_dc, 0.0, np.full(3, 1e12), b)
        assert a[7] == 1.0 and not np.any(a[0:4]), method
        assert b[7] == 0.0 and b[8] == 1.0 and np.any(b[0:4]), method
        assert 0.0 < b[5] < TINY  # sigma_min, in the units of M
        assert abs(b[9] - 1.0) < 1e-9  # the request is delivered


def test_clip_levers_are_the_identity():
    """g_k = max over the current angle of the power one ampere moves in phase k."""
    rng = np.random.default_rng(5)
    g = np.empty(4)
    M = np.empty((3, 4))
    for method in range(5):
        Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, *_ = _ref_inputs(rng)
        _build_matrix(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, P.Z_arm, M, g)
        _phase_levers(M, g)
        for k in range(3):
            V = phase_phasor(Ug_p, Ug_n, k) if method < 2 else phase_phasor(Ud_p, Ud_n, k)
            Isk = phase_phasor(Is_p, Is_n, k)
            best = 0.0
            for ang in np.linspace(0, 2 * np.pi, 3601):
                I = np.exp(1j * ang)
                Us = -2 * P.Z_arm * I if method == 4 else 0j
                best = max(best, vertical_power_phase(V, Us, I, Isk, 0.0, 0.0))
            assert g[k] == pytest.approx(best, rel=1e-5)


def test_clip_levers_from_the_matrix_are_the_unit_current_powers_bit_for_bit():
    """The levers read off the method matrix's I_sum+ columns are, to the last bit, those of
    the identity evaluated at I_sum+ = 1 and j (the kernel computed them that way before)."""
    rng = np.random.default_rng(11)
    g = np.empty(4)
    M = np.empty((3, 4))
    p1 = np.empty(3)
    pj = np.empty(3)
    for j in range(2000):
        method = j % 5
        Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, *_ = _ref_inputs(rng)
        if j % 7 == 0:  # exact zeros: the signs of zero must not matter either
            Ug_n, Ud_n, Is_n = 0j, 0j, 0j
        _build_matrix(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, P.Z_arm, M, g)
        _phase_levers(M, g)
        _unit_current_powers(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, P.Z_arm, p1, 0, pj, 0)
        np.testing.assert_array_equal(g[0:3], np.sqrt(p1 * p1 + pj * pj))


def test_damped_solution_is_continuous_through_a_singularity():
    """Method 0 across |U+| = |U-|: the damped references stay bounded and vary smoothly,
    the exact solution (scale rule, no limit) blows up."""
    lam = damping_lambda(44.43, UDC, W)
    out = np.empty(REF_OUT_SIZE)
    ub = P.U_base
    P_ref = np.array([30e6, -10e6, -20e6])
    I_dc = np.full(3, 0.2 * IB)
    mags_d, mags_s = [], []
    ratios = np.linspace(0.95, 1.05, 201)
    for r in ratios:
        Ug_p = 0.5 * ub + 0j
        Ug_n = r * 0.5 * ub * np.exp(0.3j)
        for rule, mags in ((RULE_DAMP, mags_d), (RULE_SCALE, mags_s)):
            limited_reference(0, rule, lam, Ug_p, Ug_n, Ug_p, Ug_n, IB + 0j, 0j, P.Z_arm,
                              P_ref, I_dc, 0.0, np.full(3, 1e12), out)
            mags.append(math.hypot(math.hypot(out[0], out[1]), math.hypot(out[2], out[3])))
    mags_d = np.array(mags_d)
    assert mags_d.max() < 1.0 * IB
    assert np.max(np.abs(np.diff(mags_d))) < 0.01 * IB
    assert max(mags_s) > 20 * mags_d.max()


def test_damping_lambda_value():
    # sqrt(3/2) kp U_dc / omega with the default vertical loop (kp = 44.43 1/s)
    assert damping_lambda(44.43, 640e3, 2 * math.pi * 50) == pytest.approx(110.85e3, rel=1e-3)


def test_arm_mean_energies_inverts_the_energy_signals():
    rng = np.random.default_rng(2)
    E = rng.uniform(3e6, 6e6, 6)
    legs = E[0:3] + E[3:6]
    out = np.empty(6)
    arm_mean_energies(E.sum(), legs[0] - legs[1], legs[0] - legs[2], E[0:3] - E[3:6], out)
    np.testing.assert_allclose(out, E, rtol=1e-12)


@pytest.mark.parametrize("name, extra", [
    ("rated", {}),
    ("internal_D", {"vertical_control": False}),
    ("ac_E", {"vertical_control": False}),
])
def test_headroom_model_against_simulation(name, extra):
    """Independent check: the kernel's phasor model of the arm-voltage headroom and of the arm
    energy swing (no AC additive current) against the simulated arms over the last cycle.

    Averaged model, vertical loops off in the sags so that no AC additive current flows and the
    energy offsets left by the inception stay constant. Tolerances: the model's voltage headroom
    is not more than the 3 kV margin above the simulated one (it is a lower bound up to the
    linearisation) nor 15 kV below it; the energy swing (sum of the 50 and 100 Hz amplitudes) is
    an upper bound of the simulated largest deviation from the mean, within 0.04 E_arm,n.
    """
    from mmcsim.studies import paper_scenario

    sc = paper_scenario(name, 4, "averaged", rec_dt=1e-4)
    sc = sc.with_(control=extra, sim={"t_end": 0.3 if name == "rated" else 1.0})
    ds = sc.run().to_xarray()
    i = ds.time.size - 1
    n = 200

    def cx(nm):
        return complex(ds[nm + "_re"].values[i], ds[nm + "_im"].values[i])

    E = np.empty(6)
    arm_mean_energies(float(ds.E_t_f.values[i]), float(ds.E_ab_f.values[i]),
                      float(ds.E_ac_f.values[i]), ds.E_ul_f.values[i].copy(), E)
    par = headroom_params(UDC, C, W, P.Z_arm, 1e9, 1e9, 0.0, 1e30, 0.0, 0.0)
    out = np.empty(HEAD_OUT_SIZE)
    ac_headroom(cx("U_diff_pos"), cx("U_diff_neg"), cx("I_s_pos"), cx("I_s_neg"),
                ds.I_dc_ref.values[i].copy(), float(ds.U0dc.values[i]), E, par, out)
    sl = slice(i - n + 1, i + 1)
    vs = ds.v_sum.values[sl]
    ur = ds.u_ref.values[sl]
    Ea = ds.E_arm.values[sl]
    sim_v = np.minimum(vs - ur, ur).min(axis=0)
    sim_v = np.minimum(sim_v[:3], sim_v[3:])
    assert np.all(out[6:9] <= sim_v + 3e3), (out[6:9], sim_v)
    assert np.all(out[6:9] >= sim_v - 15e3), (out[6:9], sim_v)
    swing_an = np.minimum(E[:3], E[3:]) - out[9:12]
    dev = np.maximum(Ea.max(0) - Ea.mean(0), Ea.mean(0) - Ea.min(0))
    swing_sim = np.maximum(dev[:3], dev[3:])
    assert np.all(swing_an >= swing_sim - 0.005 * EN), (swing_an / EN, swing_sim / EN)
    assert np.all(swing_an <= swing_sim + 0.04 * EN), (swing_an / EN, swing_sim / EN)

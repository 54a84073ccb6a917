"""Plant checks: the arm-averaged engine against an independent solve_ivp reference, and the
validation of the plant and engine parameters (issue 3, "Checks"; ``docs/validation.md``).

The reference side writes the circuit equations of ``mmcsim.plant.circuit`` (module
docstring) again from scratch; it imports nothing from the engine except the parameter
containers and the steady state (which only provides the initial condition and the open-loop
reference phasors, identical for both sides).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mmcsim.control.interface import openloop_controller
from mmcsim.control.openloop import openloop_params
from mmcsim.plant.params import TABLE_III, MMCParams, OperatingPoint
from mmcsim.plant.steady import steady_state
from mmcsim.sim.dataset import to_dataset
from mmcsim.sim.engine import SimConfig, run_engine

ALPHA = np.array([0.0, -2.0 * math.pi / 3.0, 2.0 * math.pi / 3.0])


# --------------------------------------------------------------------------------------------
# independent reference model
# --------------------------------------------------------------------------------------------
def reference_matrix(L6, L_s, L_dc, earthed):
    """Network matrix for the unknowns x = [di_u a,b,c, di_l a,b,c, v_x a,b,c, v_n].

    Rows (written from the KVL of ``plant/circuit.py``, rearranged by hand):

    - upper arm k: U/2 - R_dc i_p - L_dc di_p - u_u - R_u i_u - L_u di_u = v_x
    - lower arm k: v_x - u_l - R_l i_l - L_l di_l = -U/2 + R_dc i_m + L_dc di_m
    - reactor k:   v_x = R_s (i_u - i_l) + L_s (di_u - di_l) + u_g + v_n
    - neutral:     isolated sum_k (di_u - di_l) = 0, earthed v_n = 0
    """
    M = np.zeros((10, 10))
    for k in range(3):
        up, lo, vx = k, 3 + k, 6 + k
        # L_u di_u + L_dc (di_ua + di_ub + di_uc) + v_x = rhs_u
        M[up, up] = L6[up]
        for j in range(3):
            M[up, j] += L_dc
        M[up, vx] = 1.0
        # L_l di_l + L_dc (di_la + di_lb + di_lc) - v_x = rhs_l
        M[lo, lo] = L6[lo]
        for j in range(3, 6):
            M[lo, j] += L_dc
        M[lo, vx] = -1.0
        # L_s di_u - L_s di_l - v_x + v_n = rhs_s
        M[vx, up] = L_s
        M[vx, lo] = -L_s
        M[vx, vx] = -1.0
        M[vx, 9] = 1.0
    if earthed:
        M[9, 9] = 1.0
    else:
        M[9, :3] = 1.0
        M[9, 3:6] = -1.0
    return M


def reference_rhs_vector(i6, u6, ug3, R6, R_s, R_dc, U_dc):
    """Right-hand side matching :func:`reference_matrix`."""
    ip, im = i6[:3].sum(), i6[3:].sum()
    b = np.empty(10)
    b[:3] = U_dc / 2 - R_dc * ip - u6[:3] - R6[:3] * i6[:3]
    b[3:6] = U_dc / 2 - R_dc * im - u6[3:] - R6[3:] * i6[3:]
    b[6:9] = -R_s * (i6[:3] - i6[3:]) - ug3
    b[9] = 0.0
    return b


def grid_abc(U_rms, omega, t):
    """Balanced positive-sequence grid phase voltages sqrt(2) U cos(w t + alpha_k)."""
    return math.sqrt(2.0) * U_rms * np.cos(omega * t + ALPHA)


def openloop_refs(A, U_diff, omega, t):
    """Open-loop arm references A -/+ u_diff^k(t) (upper, lower), written independently."""
    d = math.sqrt(2.0) * np.real(U_diff * np.exp(1j * (omega * t + ALPHA)))
    return np.concatenate((A - d, A + d))


def reference_averaged(p, ss, cfg, n_steps):
    """Integrate the arm-averaged plant with solve_ivp, one plant step at a time.

    The engine's modulator is reproduced: the references are sampled every ``T_s`` and held;
    at the start of every plant step ``m = clip(u_ref / v_sum, 0, 1)`` and m is held over the
    step. State: [i_arm (6), v_sum (6)], with u_arm = m v_sum, dv_sum/dt = m i / C_arm.

    Returns
    -------
    t, i, v : ndarray
        Times at the start of every step and the states there.
    """
    R6, L6 = p.arm_RL()
    Minv = np.linalg.inv(reference_matrix(L6, p.L_s, p.L_dc, p.neutral == "earthed"))
    C = p.C_SM / p.N
    ctrl_every = int(round(cfg.T_s / cfg.dt))
    y = np.concatenate((ss.i_arm0, ss.vsum0))
    atol = np.concatenate((np.full(6, 1e-8), np.full(6, 1e-6)))
    ts, ys = [], []
    uref = None
    for n in range(n_steps):
        t0 = n * cfg.dt
        if n % ctrl_every == 0:
            uref = openloop_refs(ss.A, ss.U_diff, p.omega, t0)
        ts.append(t0)
        ys.append(y.copy())
        m = np.clip(uref / y[6:], 0.0, 1.0)

        def f(t, z, m=m):
            i6, v6 = z[:6], z[6:]
            b = reference_rhs_vector(i6, m * v6, grid_abc(p.U_base, p.omega, t), R6, p.R_s,
                                     p.R_dc, p.U_dc)
            x = Minv @ b
            return np.concatenate((x[:6], m * i6 / C))

        sol = solve_ivp(f, (t0, t0 + cfg.dt), y, method="DOP853", rtol=1e-10, atol=atol)
        assert sol.success
        y = sol.y[:, -1]
    ts, ys = np.array(ts), np.array(ys)
    return ts, ys[:, :6], ys[:, 6:]


CASES = {
    "nominal": dict(),
    "dev10_dc_rl_earthed": dict(arm_z_dev=TABLE_III["dev10"], R_dc=0.5, L_dc=5e-3,
                                neutral="earthed"),
}
#: (arm currents, capacitor sums): 3x the measured figures. The difference is the engine's
#: own RK4 truncation error at dt = 20 us: tightening the reference to rtol = 1e-12 leaves it
#: unchanged to all digits.
SOLVE_IVP_BOUNDS = {"nominal": (1.3e-9, 2.6e-9), "dev10_dc_rl_earthed": (2.6e-8, 5.5e-9)}


@pytest.mark.parametrize("case", list(CASES))
def test_averaged_matches_solve_ivp(case):
    """Arm-averaged engine vs. solve_ivp (DOP853, rtol 1e-10) over 3 cycles.

    dt = 20 us, T_s = 100 us (references held 5 steps), open loop at the rated point.
    Measured (numba 0.68, this machine): max error relative to each signal's peak,
    nominal: currents 4.3e-10, capacitor sums 8.6e-10;
    dev10 + DC R-L + earthed neutral: currents 8.6e-9, capacitor sums 1.8e-9.
    Bounds asserted: 3x these (SOLVE_IVP_BOUNDS). The check discriminates: leaving
    out the T_s hold in the reference gives 7 % / 13 %, using the dev5 arm impedances in the
    reference instead of the nominal ones 4.7 % / 6.5 %.
    """
    p = MMCParams(**CASES[case])
    ss = steady_state(p, OperatingPoint())
    cfg = SimConfig(model="averaged", dt=20e-6, T_s=100e-6, t_end=0.06, rec_dt=20e-6,
                    delay_samples=0)
    sched = np.array([[0.0, p.U_base, 0, 0, 0, 0, 0]])
    out = run_engine(p, cfg, sched,
                     openloop_controller(openloop_params(p.omega, ss.A, ss.U_diff)))
    ds = to_dataset(out, p.N)
    n = ds.sizes["time"]
    t, i_ref, v_ref = reference_averaged(p, ss, cfg, n)
    np.testing.assert_allclose(ds.time.values, t, rtol=0, atol=1e-12)  # same instants
    # the references the engine applied are the independent open-loop formula, held over T_s
    # (the last row is the state at t_end, after the last sample: its reference is that
    # sample's); an identity up to rounding (measured 1.3e-9 V on references of ~300 kV;
    # 1e-6 V allows for other libm implementations of cos at 1e-12 relative)
    t_last_sample = np.floor((cfg.t_end - cfg.dt) / cfg.T_s + 1e-9) * cfg.T_s
    t_held = np.minimum(np.floor(t / cfg.T_s + 1e-9) * cfg.T_s, t_last_sample)
    u_held = np.array([openloop_refs(ss.A, ss.U_diff, p.omega, tt) for tt in t_held])
    np.testing.assert_allclose(ds.u_ref.values, u_held, rtol=0, atol=1e-6)
    ei = np.max(np.abs(ds.i_arm.values - i_ref)) / np.max(np.abs(i_ref))
    ev = np.max(np.abs(ds.v_sum.values - v_ref)) / np.max(np.abs(v_ref))
    print(f"{case}: max rel error currents {ei:.2e}, capacitor sums {ev:.2e}")
    bound_i, bound_v = SOLVE_IVP_BOUNDS[case]
    assert ei < bound_i
    assert ev < bound_v
    # the grid currents follow from the arm currents (i_s = i_u - i_l): at most twice the
    # arm-current error (measured 8.8e-11 / 4.0e-9)
    np.testing.assert_allclose(ds.i_s.values, i_ref[:, :3] - i_ref[:, 3:], rtol=0,
                               atol=2 * bound_i * np.max(np.abs(i_ref)))


# --------------------------------------------------------------------------------------------
# parameter validation
# --------------------------------------------------------------------------------------------
BAD_PARAMS = [
    ("S_n", 0.0), ("S_n", -1e6), ("S_n", float("nan")), ("U_n", float("inf")),
    ("f_n", 0.0), ("U_dc", -640e3), ("U_dc", 300e3), ("C_SM", 0.0), ("C_SM", -1e-3),
    ("N", 0), ("N", 2.5), ("N", True), ("R_dc", -1.0), ("L_dc", float("nan")),
    ("R_on", -1e-3), ("C_tol", -0.1), ("C_tol", 0.5),
    ("z_s_pu", 0.005 - 0.18j), ("z_s_pu", -0.005 + 0.18j), ("z_arm_pu", 0.01 + 0j),
    ("z_arm_pu", complex(float("nan"), 0.15)),
    ("arm_z_dev", (0.0,) * 5), ("arm_z_dev", (0.0, 0, 0, 0, 0, -0.95)),
    ("arm_z_dev", (0.0, 0, 0, 0, 0, float("inf"))),
    ("neutral", "grounded"),
]


@pytest.mark.parametrize(("name", "value"), BAD_PARAMS)
def test_mmcparams_rejects_nonphysical(name, value):
    with pytest.raises(ValueError, match=repr(name)):
        MMCParams(**{name: value})


BAD_OP = [("P", float("nan")), ("P", 2.0), ("Q", -1.6), ("U_g", 0.0), ("U_g", 2.0 + 0j)]


@pytest.mark.parametrize(("name", "value"), BAD_OP)
def test_operating_point_rejects_nonphysical(name, value):
    with pytest.raises(ValueError, match=repr(name)):
        OperatingPoint(**{name: value})


def test_operating_point_rejects_excess_apparent_power():
    with pytest.raises(ValueError, match="'P, Q'"):
        OperatingPoint(P=1.2, Q=1.2)


BAD_CFG = [
    ("model", "detailed"), ("dt", 0.0), ("dt", -20e-6), ("dt", 1e-3), ("dt", float("nan")),
    ("T_s", 30e-6), ("T_s", 0.0), ("t_end", 0.0), ("t_end", float("inf")), ("rec_dt", 10e-6),
    ("rec_dt", 50e-6), ("delay_samples", 2), ("balancing_period", 30e-6),
    ("balancing_period", 0.0), ("v_abort_factor", 1.0),
]


@pytest.mark.parametrize(("name", "value"), BAD_CFG)
def test_simconfig_rejects_invalid(name, value):
    with pytest.raises(ValueError, match=repr(name)):
        SimConfig(**{name: value})


def test_valid_defaults_construct():
    """The defaults are the paper's Table II and the documented engine settings; the derived
    quantities are checked against hand arithmetic: Z_base = 325 kV^2 / 1000 MVA =
    105.625 ohm, U_base = 325 kV / sqrt3 = 187.6388 kV, I_base = 1000 MVA / (sqrt3 325 kV) =
    1776.46 A, R_arm = 0.01 Z_base = 1.05625 ohm, L_arm = 0.15 Z_base / (2 pi 50) =
    50.4322 mH, E_arm,n = 1/2 (9.5 mF / 433) (640 kV)^2 = 4.493303 MJ. Table III dev5 (paper,
    'Arm impedance values for Case study D'): upper a, b, c -5, -1, +2 %, lower a, b, c +3,
    +1.5, +2.5 %; N R_on = 433 x 1 mohm = 0.433 ohm is added to each arm's R."""
    p = MMCParams()
    assert (p.S_n, p.U_n, p.f_n, p.U_dc, p.N, p.C_SM) == (1000e6, 325e3, 50.0, 640e3, 433,
                                                          9.5e-3)
    assert (p.z_s_pu, p.z_arm_pu) == (0.005 + 0.18j, 0.01 + 0.15j)
    assert p.neutral == "isolated" and p.arm_z_dev == (0.0,) * 6
    hand = {"Z_base": 105.625, "U_base": 187638.8, "I_base": 1776.46, "R_arm": 1.05625,
            "L_arm": 50.4322e-3, "E_arm_nom": 4.493303e6}
    for name, value in hand.items():  # hand arithmetic rounded to 6-7 digits
        assert getattr(p, name) == pytest.approx(value, rel=2e-6), name
    q = MMCParams(arm_z_dev=TABLE_III["dev5"], neutral="earthed", R_on=1e-3, C_tol=0.05)
    assert TABLE_III["dev5"] == (-0.05, -0.01, 0.02, 0.03, 0.015, 0.025)
    R, L = q.arm_RL()
    np.testing.assert_allclose(R, [1.05625 * (1 + d) + 0.433 for d in TABLE_III["dev5"]],
                               rtol=1e-12)
    np.testing.assert_allclose(L, [50.4322e-3 * (1 + d) for d in TABLE_III["dev5"]],
                               rtol=2e-6)
    assert q.neutral == "earthed" and q.C_tol == 0.05
    c = q.submodule_capacitances()  # 5 % normal spread (clipping at +-50 % is 10 sigma away)
    # sample of 2598: the standard error of the std is 0.05 / sqrt(2 x 2598) = 7e-4 and of the
    # mean 0.05 / sqrt(2598) = 1e-3; bounds at 3 standard errors (measured 0.0499, 0.9986)
    assert c.shape == (6, 433)
    assert abs(c.std() / 9.5e-3 - 0.05) < 2.1e-3
    assert abs(c.mean() / 9.5e-3 - 1.0) < 3e-3
    cfg = SimConfig()
    assert (cfg.model, cfg.dt, cfg.T_s, cfg.rec_dt, cfg.delay_samples) == (
        "averaged", 20e-6, 100e-6, 100e-6, 1)
    assert cfg.balancing_period is None and cfg.sorting and cfg.v_abort_factor == 3.0
    sm = SimConfig(model="submodule", balancing_period=200e-6, T_s=20e-6, rec_dt=20e-6)
    assert (sm.model, sm.balancing_period, sm.T_s, sm.rec_dt) == ("submodule", 200e-6, 20e-6,
                                                                  20e-6)


# --------------------------------------------------------------------------------------------
# unequal arm impedances, isolated and earthed neutral
# --------------------------------------------------------------------------------------------
def _run_averaged(p, sched, t_end=0.04, dt=20e-6):
    ss = steady_state(p, OperatingPoint())
    cfg = SimConfig(model="averaged", dt=dt, T_s=dt, t_end=t_end, rec_dt=dt, delay_samples=0)
    out = run_engine(p, cfg, np.asarray(sched, dtype=float),
                     openloop_controller(openloop_params(p.omega, ss.A, ss.U_diff)))
    return to_dataset(out, p.N)


def _end_of_step_arm_voltage(ds):
    """Inserted arm voltage at the end of each step, rebuilt from the records.

    The recorded ``u_arm`` is the value at the start of a step; within the step the
    insertion index m = u_arm/v_sum is held, so at the end the arm voltage is m v_sum(t+dt).
    """
    u, v = ds.u_arm.values, ds.v_sum.values
    return u[:-1] * v[1:] / v[:-1]


def loop_residuals(ds, p, R6, L6):
    """KVL residuals of the leg loops and the upper-arm phase-to-phase loops, in V.

    Integrated over each plant step by the trapezoid rule (with the end-of-step arm voltage),
    divided by dt, so a residual is a mean loop voltage over the step:

    - leg k:   U_dc - u_u - u_l - R_u i_u - R_l i_l - L_u di_u/dt - L_l di_l/dt = 0
    - a-b, a-c: (u_u + R_u i_u + L_u di_u/dt + R_s i_s + L_s di_s/dt + u_g)_a - (...)_j = 0
    """
    dt = float(ds.time[1] - ds.time[0])
    i = ds.i_arm.values
    ue = _end_of_step_arm_voltage(ds)
    um = 0.5 * (ds.u_arm.values[:-1] + ue)
    im = 0.5 * (i[:-1] + i[1:])
    di = np.diff(i, axis=0) / dt
    ig = i[:, :3] - i[:, 3:]
    igm = 0.5 * (ig[:-1] + ig[1:])
    dig = np.diff(ig, axis=0) / dt
    ug = ds.u_g.values
    ugm = 0.5 * (ug[:-1] + ug[1:])
    drop = um + R6 * im + L6 * di  # arm voltage drop, per arm
    leg = p.U_dc - drop[:, :3] - drop[:, 3:]
    path = drop[:, :3] + p.R_s * igm + p.L_s * dig + ugm  # DC+ pole to neutral, per phase
    return leg, path[:, [0]] - path[:, 1:]


@pytest.mark.parametrize("dev", ["dev5", "dev10"])
def test_unequal_arms_isolated_neutral(dev):
    """Table III deviations, isolated neutral, open loop at the rated point, 2 cycles.

    Measured: |sum of grid currents| <= 7.2e-15 of the peak current (rounding); loop KVL
    residuals (mean over each step, trapezoid + finite differences of the recorded signals)
    <= 2.6e-6 of U_dc (1.7 V) for dev5 and dev10, while evaluating the same loops with the
    nominal (equal) R and L gives 2.5e-3 (dev5) and 6.3e-3 (dev10) of U_dc, so the per-arm
    impedances are the ones the engine integrates. The recorded neutral voltage v_n (up to
    about 200 V here) agrees with the one solved from the independent reference network to
    5e-17 of U_dc. Asserted: 1e-12 (an identity: rounding only), 7e-6 (2.7x), a factor 350
    (the measured factor is 960 for dev5), 1e-12 (an identity: rounding only).
    """
    p = MMCParams(arm_z_dev=TABLE_III[dev])
    ds = _run_averaged(p, [[0.0, p.U_base, 0, 0, 0, 0, 0]])
    i_peak = np.abs(ds.i_s.values).max()
    s = np.abs(ds.i_s.values.sum(axis=1)).max() / i_peak
    R6, L6 = p.arm_RL()
    leg, pp = loop_residuals(ds, p, R6, L6)
    res = max(np.abs(leg).max(), np.abs(pp).max()) / p.U_dc
    R0, L0 = MMCParams().arm_RL()
    leg0, pp0 = loop_residuals(ds, p, R0, L0)
    res0 = max(np.abs(leg0).max(), np.abs(pp0).max()) / p.U_dc
    # v_n from the reference network, with the recorded (start of step) state
    Minv = np.linalg.inv(reference_matrix(L6, p.L_s, p.L_dc, False))
    vn = np.array([
        (Minv @ reference_rhs_vector(i6, u6, ug, R6, p.R_s, p.R_dc, p.U_dc))[9]
        for i6, u6, ug in zip(ds.i_arm.values, ds.u_arm.values, ds.u_g.values, strict=True)
    ])
    evn = np.abs(vn - ds.v_n.values).max() / p.U_dc
    print(f"{dev}: sum i_s {s:.1e}, KVL {res:.1e} (nominal R, L: {res0:.1e}), v_n {evn:.1e}, "
          f"max |v_n| {np.abs(vn).max():.0f} V")
    assert s < 1e-12  # sum i_s = 0 exactly with an isolated neutral; rounding only
    assert res < 7e-6
    assert res0 > 350 * res
    assert evn < 1e-12  # the same network solved twice; rounding only


def test_zero_sequence_grid_voltage_isolated_vs_earthed():
    """A 0.1 pu zero-sequence grid voltage, applied from t = 0, over 2 cycles.

    Isolated neutral: the arm currents are unchanged to 1e-11 of their peak (the circuit is
    invariant under u_g -> u_g + u0, v_n -> v_n - u0) and v_n moves by exactly -u0(t) (to
    1e-9 of U_dc). Earthed neutral: a zero-sequence current i0 = (i_sa + i_sb + i_sc)/3 flows
    with phasor -U0/(Z_s + Z_arm/2) (the phase of U0 is chosen so that i0(0) = 0 has no DC
    transient); measured error of i0 against that phasor 0.85 % of its amplitude (the half-step
    lag of the held insertion, as for the positive sequence), asserted < 2 %. With a balanced
    grid the earthed neutral carries 4.1e-4 of the peak current (asserted < 1.2e-3). The
    isolated-neutral checks are identities (measured 9e-16, 2e-15 and 9e-17): their bounds
    only allow for rounding.
    """
    p_iso = MMCParams()
    p_e = MMCParams(neutral="earthed")
    I0 = -0.05j * p_iso.I_base  # zero-sequence current phasor aimed at (RMS)
    U0 = -I0 * p_iso.Z_eq
    base = [0.0, p_iso.U_base, 0, 0, 0, 0, 0]
    zs = [0.0, p_iso.U_base, 0, 0, 0, U0.real, U0.imag]
    a = _run_averaged(p_iso, [base])
    b = _run_averaged(p_iso, [zs])
    t = a.time.values
    u0 = math.sqrt(2.0) * np.real(U0 * np.exp(1j * p_iso.omega * t))
    np.testing.assert_allclose(b.i_arm.values, a.i_arm.values, rtol=0,
                               atol=1e-11 * np.abs(a.i_arm.values).max())
    assert np.abs(b.i_s.values.sum(axis=1)).max() < 1e-10 * np.abs(b.i_s.values).max()
    np.testing.assert_allclose(b.v_n.values - a.v_n.values, -u0, rtol=0, atol=1e-9 * p_iso.U_dc)

    e = _run_averaged(p_e, [zs])
    e0 = _run_averaged(p_e, [base])
    # balanced grid, earthed: only the held-insertion deviation (m held, v_sum moving within the
    # step, differently per phase) has a zero-sequence part: measured 4.1e-4 of the peak current
    z0 = np.abs(e0.i_s.values.sum(axis=1)).max() / np.abs(e0.i_s.values).max()
    print(f"earthed, balanced grid: |sum i_s| / peak {z0:.1e}")
    assert z0 < 1.2e-3
    np.testing.assert_allclose(e.v_n.values, 0.0, atol=1e-9)
    i0 = e.i_s.values.sum(axis=1) / 3.0
    i0_ref = math.sqrt(2.0) * np.real(I0 * np.exp(1j * p_e.omega * t))
    err = np.abs(i0 - i0_ref).max() / (math.sqrt(2.0) * abs(I0))
    print(f"earthed zero-sequence current error {err:.2e}")
    assert err < 0.02


def test_steady_state_is_computed_once_per_argument_and_shared_read_only():
    from mmcsim.plant import steady

    p, op = MMCParams(), OperatingPoint(P=0.5, Q=0.0)
    ss = steady.steady_state(p, op)
    assert steady.steady_state(MMCParams(), OperatingPoint(P=0.5, Q=0.0)) is ss
    fresh = steady._checked(p, op, 0.0)  # the computation itself, not stored
    for name in ("i_arm0", "vsum0", "t_ripple", "E_ripple"):
        a = getattr(ss, name)
        assert not a.flags.writeable
        np.testing.assert_array_equal(a, getattr(fresh, name))
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 1.0
    # exact keys: arguments that compare equal but are not the same numbers are not merged
    assert steady.steady_state(p, OperatingPoint(P=0.5, Q=-0.0)) is not ss
    assert steady.steady_state(p, op, t0=1e-3) is not ss
    # an infeasible point raises on every call (it is not stored)
    bad = OperatingPoint(P=0.5, Q=0.0, U_g=0.05)
    for _ in range(2):
        with pytest.raises(ValueError, match="infeasible"):
            steady.steady_state(MMCParams(N=433, C_SM=1e-6), bad)


def test_steady_state_memo_under_threads(monkeypatch):
    # a Dask worker runs tasks in threads: the memo stays consistent and within its size
    import sys
    import threading

    from mmcsim.plant import steady

    monkeypatch.setattr(steady, "_MEMO", {})
    monkeypatch.setattr(steady, "_checked", lambda params, op, t0: (params, op, t0))
    errors = []
    ops = [OperatingPoint(P=0.001 * i, Q=0.0) for i in range(300)]

    def work():
        try:
            for op in ops:
                steady.steady_state(MMCParams(), op)
        except Exception as exc:  # noqa: BLE001 - collected for the assertion below
            errors.append(exc)

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=work) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(old)
    assert not errors and len(steady._MEMO) <= steady._MEMO_SIZE

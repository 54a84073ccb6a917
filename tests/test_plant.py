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

from mmcsim.control.openloop import openloop_params
from mmcsim.plant.params import TABLE_III, MMCParams, OperatingPoint
from mmcsim.plant.steady import steady_state
from mmcsim.sim.engine import SimConfig, run_engine
from mmcsim.sim.results import to_dataset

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


@pytest.mark.parametrize("case", list(CASES))
def test_averaged_matches_solve_ivp(case):
    """Arm-averaged engine vs. solve_ivp (DOP853, rtol 1e-10) over 3 cycles.

    dt = 20 us, T_s = 100 us (references held 5 steps), open loop at the rated point.
    Measured (numba 0.68, this machine): max error relative to each signal's peak,
    nominal: currents 4.3e-10, capacitor sums 8.6e-10;
    dev10 + DC R-L + earthed neutral: currents 8.6e-9, capacitor sums 1.8e-9.
    Bound asserted: 1e-6 (currents), 1e-7 (capacitor sums). The check discriminates: leaving
    out the T_s hold in the reference gives 7 % / 13 %, using the dev5 arm impedances in the
    reference instead of the nominal ones 4.7 % / 6.5 %.
    """
    p = MMCParams(**CASES[case])
    ss = steady_state(p, OperatingPoint())
    cfg = SimConfig(model="averaged", dt=20e-6, T_s=100e-6, t_end=0.06, rec_dt=20e-6,
                    delay_samples=0)
    sched = np.array([[0.0, p.U_base, 0, 0, 0, 0, 0]])
    out = run_engine(p, cfg, sched, 0, np.zeros(1), openloop_params(p.omega, ss.A, ss.U_diff),
                     8, [])
    ds = to_dataset(out, p.N)
    n = ds.sizes["time"]
    t, i_ref, v_ref = reference_averaged(p, ss, cfg, n)
    np.testing.assert_allclose(ds.time.values, t, rtol=0, atol=1e-12)
    # the references the engine applied are the independent open-loop formula, held over T_s
    t_held = np.floor(t / cfg.T_s + 1e-9) * cfg.T_s
    u_held = np.array([openloop_refs(ss.A, ss.U_diff, p.omega, tt) for tt in t_held])
    np.testing.assert_allclose(ds.u_ref.values, u_held, rtol=0, atol=1e-6)
    ei = np.max(np.abs(ds.i_arm.values - i_ref)) / np.max(np.abs(i_ref))
    ev = np.max(np.abs(ds.v_sum.values - v_ref)) / np.max(np.abs(v_ref))
    print(f"{case}: max rel error currents {ei:.2e}, capacitor sums {ev:.2e}")
    assert ei < 1e-6
    assert ev < 1e-7
    # the grid currents follow from the arm currents
    np.testing.assert_allclose(ds.i_s.values, i_ref[:, :3] - i_ref[:, 3:], rtol=0,
                               atol=1e-7 * np.max(np.abs(i_ref)))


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
    MMCParams()
    MMCParams(arm_z_dev=TABLE_III["dev5"], neutral="earthed", R_on=1e-3, C_tol=0.05)
    SimConfig()
    SimConfig(model="submodule", balancing_period=200e-6, T_s=20e-6, rec_dt=20e-6)

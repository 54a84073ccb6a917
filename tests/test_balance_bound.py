"""The physical balance bound (``refcalc.balance_model``, ``balance_relax``, ``balance_bound``).

Checked against things the bound does not use: the paper's identity (``vertical_power_phase``),
an independent time-domain evaluation of the arm waveforms (``tests/bound_reference.py``),
another local solver (scipy trust-constr) where the bound proves that no balanced steady state
exists, and another conic solver (SCS through cvxpy) on the relaxation. The random-sag check
(>= 200 sags, the rings and U- = 0 included) is behind the ``slow`` marker.
"""

from __future__ import annotations

import math

import bound_reference as br
import numpy as np
import pytest

from mmcsim.control.controller import ControlConfig, controller_params
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.refcalc import balance_bound as bb
from mmcsim.refcalc import limiter as L
from mmcsim.refcalc.balance_model import (
    DOF_ALL,
    DOF_METHODS,
    N_STATE,
    ArmLimits,
    BalanceModel,
    state_from_z,
    steady_state_waveforms,
    z_from_state,
)
from mmcsim.refcalc.balance_relax import Relaxation, svec
from mmcsim.refcalc.vertical import vertical_power_phase
from mmcsim.studies.bound import bound_inputs, canonical_sequence, physical_bound

PRM = MMCParams()
OP = OperatingPoint()
CC = ControlConfig()
PAR = np.array(controller_params(PRM, OP, CC)[0]["lim_par"], dtype=float)
LIM = ArmLimits.from_headroom_params(PAR)
#: The map's FRT current (paper's internal type C: 0.24 at 87.75 deg over Z_eq), pu.
I_FRT = 0.24 * np.exp(1j * np.radians(87.75)) / (complex(PRM.z_s_pu) + complex(PRM.z_arm_pu) / 2)
EA = np.exp(1j * np.array([0.0, -2 * np.pi / 3, 2 * np.pi / 3]))


def _inputs(ratio, angle_deg, i_s=I_FRT, u_pos=0.5):
    return bound_inputs(u_pos, u_pos * ratio * np.exp(1j * np.radians(angle_deg)), 0j, i_s,
                        PRM, CC, OP)


def _x(state):
    return {"U0": state.U0, "U_z": state.U_z, "I_pos": state.I_pos, "I_neg": state.I_neg,
            "I_dc": state.I_dc, "J": state.J}


# ----------------------------------------------------------------------------- the model
def test_limits_are_the_limiters():
    # the bound reads the controller's own limiter parameters (one source of each limit)
    assert LIM.I_rms == pytest.approx(1.3 * L.rated_arm_rms_current(PRM.S_n, PRM.U_dc,
                                                                    PRM.I_base))
    assert LIM.E_lo == pytest.approx(PRM.E_arm_nom * 0.6 ** 2)
    assert LIM.E_hi == pytest.approx(PRM.E_arm_nom * 1.3 ** 2)
    assert LIM.margin_v == pytest.approx(2 * PRM.U_dc / PRM.N)
    assert LIM.Z_arm == pytest.approx(PRM.Z_arm)
    with pytest.raises(ValueError, match="finite numbers of headroom_params"):
        ArmLimits.from_headroom_params(np.full(3, 1.0))


def test_model_against_identity_and_time_domain():
    rng = np.random.default_rng(5)
    Ub, Ib = PRM.U_base, PRM.I_base
    for _ in range(5):
        Ud_p = (0.4 + rng.random()) * Ub * np.exp(1j * rng.uniform(-3, 3))
        Ud_n = 0.6 * rng.random() * Ub * np.exp(1j * rng.uniform(-3, 3))
        Is_p = rng.random() * Ib * np.exp(1j * rng.uniform(-3, 3))
        md = BalanceModel(Ud_p, Ud_n, Is_p, 0j, LIM, 48)
        z = np.zeros(N_STATE)
        z[0] = 1.0
        z[1:] = 0.1 * rng.standard_normal(N_STATE - 1)
        st = state_from_z(z, LIM)
        np.testing.assert_allclose(z_from_state(st, LIM), z, atol=1e-14)
        P_v, P_leg = md.powers(z)
        for k in range(3):  # the paper's identity with U_sum = -2 Z I and U_diff + U_z
            Ik = st.I_pos * EA[k] + st.I_neg * np.conj(EA[k])
            Ud = Ud_p * EA[k] + Ud_n * np.conj(EA[k])
            Is = Is_p * EA[k]
            ref = vertical_power_phase(Ud + st.U_z, -2 * LIM.Z_arm * Ik, Ik, Is, st.U0,
                                       st.I_dc[k])
            assert P_v[k] == pytest.approx(ref, rel=1e-12, abs=1e-6 * LIM.S_b)
        wf = br.arm_waveforms(_x(st), Ud_p, Ud_n, Is_p, LIM, n=4800)
        np.testing.assert_allclose(P_v, wf["P_v"], rtol=1e-6, atol=1e-6 * LIM.S_b)
        np.testing.assert_allclose(P_leg, wf["P_leg"], rtol=1e-6, atol=1e-6 * LIM.S_b)
        idx = np.arange(48) * 100
        np.testing.assert_allclose(md.A @ z * LIM.V_b, wf["u"][:, idx], atol=1e-3)
        E = np.einsum("qtij,i,j->qt", md.ME, z, z) * LIM.E_b + LIM.E_ref
        swing = np.max(np.abs(wf["E"] - LIM.E_ref))
        assert np.max(np.abs(E - wf["E"][:, idx])) < 1e-5 * swing
        # the bound's own fine-grid evaluation agrees with the reference's
        own = steady_state_waveforms(st, Ud_p, Ud_n, Is_p, 0j, LIM, n=4800)
        np.testing.assert_allclose(own["E"], wf["E"], atol=1e-5 * swing)
        # gradients of the limits (the local solver uses them)
        g, G = md.slacks_and_jac(z)
        rows = rng.choice(g.size, 300, replace=False)
        g2, G2 = md.rows_slacks_and_jac(z, rows)
        np.testing.assert_allclose(g2, g[rows], atol=1e-14)
        np.testing.assert_allclose(G2, G[rows], atol=1e-14)
        j = int(rng.integers(1, N_STATE))
        zp = z.copy()
        zp[j] += 1e-7
        np.testing.assert_allclose((md.slacks(zp) - g) / 1e-7, G[:, j], atol=2e-5)


def test_leg_power_is_linear_minus_the_arm_losses():
    # the relaxation's leg band rests on this: P_leg^k = linear(z) - alpha (D^2 + |I|^2 + |J|^2)
    md = BalanceModel(1e5 + 2e4j, 3e4 - 1e4j, 800 - 300j, 0j, LIM, 24)
    alpha = 2 * LIM.Z_arm.real * LIM.I_b ** 2 / LIM.S_b
    rng = np.random.default_rng(2)
    for k in range(3):
        for _ in range(5):
            z = np.zeros(N_STATE)
            z[1:] = rng.standard_normal(N_STATE - 1)
            st = state_from_z(np.concatenate([[1.0], z[1:]]), LIM)
            Ik = (st.I_pos * EA[k] + st.I_neg * np.conj(EA[k])) / LIM.I_b
            loss = alpha * ((st.I_dc[k] / LIM.I_b) ** 2 + abs(Ik) ** 2
                            + abs(st.J[k] / LIM.I_b) ** 2)
            assert z @ md.PL[k] @ z == pytest.approx(-loss, rel=1e-12)


# ----------------------------------------------------------------------------- the bound
def test_balanced_state_certified_independently():
    r = physical_bound((0.5, 0.6 * np.exp(2j), I_FRT), margins=False)
    assert r.feasible is True and r.state is not None
    inp = _inputs(1.2, math.degrees(2.0))
    wf = br.arm_waveforms(_x(r.state), inp["Ud_p"], inp["Ud_n"], inp["Is_p"], LIM)
    vio = br.violation(wf, LIM)
    assert vio["worst"] <= 0.0
    assert vio["P_v"] < 1e-3 * LIM.S_b * 1e-3 and vio["P_leg"] < 1e-3 * LIM.S_b * 1e-3


def test_no_balanced_state_with_the_methods_dof_at_ratio_1p5():
    # |U-|/|U+| = 1.5 at 30 deg: one phase's differential voltage peaks at 1.088 U_dc/2
    r = physical_bound((0.5, 0.75 * np.exp(1j * np.radians(30)), I_FRT), dof="methods",
                       margins=False)
    assert r.feasible is False and r.status == "infeasible"
    assert r.info["outer_feasibility"] == "PrimalInfeasible"
    # with every degree of freedom the same sag has a certified balanced steady state
    r_all = physical_bound((0.5, 0.75 * np.exp(1j * np.radians(30)), I_FRT), margins=False)
    assert r_all.feasible is True


def test_zero_sequence_cap():
    # at |U-|/|U+| = 1.5, 30 deg only U_z or the second harmonic balance the converter
    # (above): with |U_z| capped at zero it is the methods' set again (proven infeasible),
    # with a cap above the uncapped state's |U_z| the same state is found, and a state found
    # within a cap respects it (a disk, not the box around it)
    sag = (0.5, 0.75 * np.exp(1j * np.radians(30)), I_FRT)
    dof = ("I", "Idc", "U0", "Uz")
    free = physical_bound(sag, dof=dof, margins=False)
    assert free.feasible is True
    uz = abs(free.state.U_z)
    assert uz > 1e3
    assert physical_bound(sag, dof=dof, margins=False, uz_cap=0.0).feasible is False
    wide = physical_bound(sag, dof=dof, margins=False, uz_cap=10 * uz)
    assert wide.feasible is True and abs(wide.state.U_z - free.state.U_z) < 1e-9 * uz
    # a cap of 0.3 |U_z|: proven infeasible, though its box (half-width 0.3) holds points up to
    # 0.42 |U_z| from the origin; 0.5 |U_z|: a certified state on the cap (a state of the box
    # would lie outside the disk)
    assert physical_bound(sag, dof=dof, margins=False, uz_cap=0.3 * uz).feasible is False
    capped = physical_bound(sag, dof=dof, margins=False, uz_cap=0.5 * uz)
    assert capped.feasible is True
    assert abs(capped.state.U_z) <= 0.5 * uz * (1 + 1e-9)
    with pytest.raises(ValueError, match="uz_cap"):
        physical_bound(sag, dof=dof, margins=False, uz_cap=-1.0)
    # the certificate checks the disk itself: the uncapped state passes with a cap above its
    # |U_z| and fails with one below it that its real and imaginary parts are both within
    inp = _inputs(1.5, 30.0)
    vals = (inp["Ud_p"], inp["Ud_n"], inp["Is_p"], inp["Is_n"])
    z = z_from_state(free.state, LIM)
    part = max(abs(free.state.U_z.real), abs(free.state.U_z.imag))
    assert part < (1 - 1e-3) * uz
    assert bb._certify(z, vals, LIM, "feas", uz_cap=1.01 * uz)[0]
    assert not bb._certify(z, vals, LIM, "feas", uz_cap=0.5 * (part + uz))[0]


def test_certificate_check_rejects_a_wrong_certificate():
    fixed = [j for j in range(1, N_STATE) if j not in (1, 4, 5, 6, 7, 8, 9, 10)]
    inp = _inputs(1.5, 30.0)
    rx = Relaxation(BalanceModel(inp["Ud_p"], inp["Ud_n"], inp["Is_p"], 0j, LIM, 24), fixed)
    eq = list(svec(rx.m.PV)) + list(svec(rx.m.PL))
    r = rx.solve(eq, np.zeros(svec(np.eye(N_STATE)).size), legs_zero=True)
    assert r["certificate"]["proven"]
    # the same certificate against the data of a feasible point (the rated point, same
    # structure) proves nothing: the check is not vacuous
    ok = bound_inputs(1.0, 0j, 0j, None, PRM, CC, OP)
    rx2 = Relaxation(BalanceModel(ok["Ud_p"], ok["Ud_n"], ok["Is_p"], 0j, LIM, 24), fixed)
    eq2 = list(svec(rx2.m.PV)) + list(svec(rx2.m.PL))
    assert rx2.solve(eq2, np.zeros(svec(np.eye(N_STATE)).size), legs_zero=True)[
        "status"] == "Solved"
    d = rx2.assemble(eq2, legs_zero=True)
    fake = rx2.certificate(d["A"], d["b"], r["y"], d["n_eq"], d["n_nn"], d["n_top"])
    assert not fake["proven"]


def test_ring_margin_with_the_methods_dof_is_below_a_megawatt():
    # Method 4/5's ring |U-|/|U+| = 1.0825: with Methods 0-5's unknowns one combination of the
    # vertical energies moves only through losses (docs/theory.md, Method 5); the outer bound
    # (no controller with these unknowns has more) is below 1 MW
    r = physical_bound((0.5, 0.5 * 1.08254267531, I_FRT), dof="methods", refine=0,
                       outer_budget=1)
    lo, hi = r.margin_v
    assert 0.0 < lo <= hi < 1e6
    assert r.margin_h[0] <= r.margin_h[1] * (1 + 1e-9)


@pytest.mark.slow
def test_ring_needs_the_zero_sequence_voltage():
    r_all = physical_bound((0.5, 0.5 * 1.08254267531, I_FRT), refine=2, outer_budget=4)
    assert r_all.status == "survivable" and r_all.margin_v[0] > 50e6
    assert r_all.margin_v[0] <= r_all.margin_v[1] * (1 + 1e-9)


@pytest.mark.slow
def test_outer_margin_is_above_the_inner_one():
    r = physical_bound((1.0, 0j, None), dof="methods", refine=1, outer_budget=2)
    assert r.status == "survivable"
    assert r.margin_v[0] <= r.margin_v[1] * (1 + 1e-9)
    assert r.margin_h[0] <= r.margin_h[1] * (1 + 1e-9)
    assert r.margin_v[1] < 2.0 * r.margin_v[0]  # and not loose by more than a factor 2


@pytest.mark.slow
def test_relaxation_agrees_with_cvxpy():
    # the same convex problem through cvxpy's canonicalisation (12 instants: still a valid
    # relaxation, and small enough for cvxpy)
    inp = _inputs(1.1, 60.0)
    free = [j for d in DOF_METHODS for j in bb.DOF_INDEX[d]]
    fixed = [j for j in range(1, N_STATE) if j not in free]
    rx = Relaxation(BalanceModel(inp["Ud_p"], inp["Ud_n"], inp["Is_p"], 0j, LIM, 12), fixed)
    eq = list(svec(rx.m.PL))
    d = np.array([1.0, -1.0, 0.5]) / math.sqrt(2.25)
    q = -(d @ svec(rx.m.PV))
    mine = rx.solve(eq, q, legs_zero=True)
    ref = br.relaxation_cvxpy(rx, eq, q, legs_zero=True)
    assert mine["status"] == "Solved" and ref["status"] in ("optimal", "optimal_inaccurate")
    assert -mine["obj"] == pytest.approx(-ref["value"], rel=1e-3)


def test_canonical_sequence_relabelling():
    a = canonical_sequence(0.5, 0.4 * np.exp(1j * np.radians(200.0)))
    b = canonical_sequence(0.5j, 0.4j * np.exp(1j * np.radians(80.0)))
    assert a == pytest.approx(b) and a[2] == pytest.approx(80.0)
    assert canonical_sequence(0.5, 0j) == (0.5, 0.0, 0.0)


def test_inputs_refused():
    with pytest.raises(ValueError, match="'dof'"):
        bb.balance_bound(1 + 0j, 0j, 1 + 0j, 0j, PAR, dof=("I",))
    with pytest.raises(ValueError, match="'dof'"):
        physical_bound((1.0, 0j), dof="everything")
    with pytest.raises(ValueError, match="must be finite"):
        bb.balance_bound(complex(math.nan, 0), 0j, 1 + 0j, 0j, PAR)
    earthed = MMCParams(neutral="earthed")
    with pytest.raises(ValueError, match="isolated neutral only"):
        bound_inputs(0.5, 0.2, 0.1, None, earthed, CC, OP)


# ----------------------------------------------------------------------------- random sags
def _random_sags(n, seed):
    rng = np.random.default_rng(seed)
    sags = [(0.5, 0.0, 0.0), (0.5, 1.0, 0.0), (0.5, 1.08254267531, 40.0),
            (0.5, 1.12609476650, 25.2), (0.5, 1.5, 30.0), (1.0, 0.0, 0.0)]
    for ang in (0.0, 60.0, 137.0, 210.0, 300.0):  # the three rings at more angles
        for r in (1.0, 1.08254267531, 1.12609476650):
            sags.append((0.5, r, ang))
    while len(sags) < n:
        sags.append((float(rng.uniform(0.2, 1.0)), float(rng.uniform(0.0, 1.5)),
                     float(rng.uniform(0.0, 360.0))))
    return sags


@pytest.mark.slow
@pytest.mark.parametrize(("ratio", "angle", "dof", "infeasible"), [
    (1.5, 30.0, DOF_METHODS, True), (1.5, 90.0, DOF_METHODS, True),
    (1.2, 60.0, DOF_METHODS, False), (1.5, 30.0, DOF_ALL, False)])
def test_independent_search_agrees(ratio, angle, dof, infeasible):
    # another solver on another evaluation of the same physics (about a minute each)
    inp = _inputs(ratio, angle)
    r = physical_bound((0.5, 0.5 * ratio * np.exp(1j * np.radians(angle)), I_FRT), dof=dof,
                       margins=False)
    worst = br.search_state(inp["Ud_p"], inp["Ud_n"], inp["Is_p"], LIM, dof)
    assert r.feasible is (not infeasible)
    assert (worst > 0.0) is infeasible


#: Proven-infeasible cases of the random-sag test that also get the independent local search
#: (about a minute each); every one gets the SCS check.
N_SEARCH = 8


@pytest.mark.slow
def test_random_sags_against_independent_solves():
    """>= 200 random sags, rings and U- = 0 included: every claim checked independently.

    Certified balanced states: the reference's time-domain evaluation holds every limit and
    the powers are zero. Proven infeasibility (a checked certificate): for the first
    :data:`N_SEARCH` another local solver (SLSQP on the reference's evaluation, 2 starts)
    finds no state within the limits, and where the first relaxation was already infeasible
    the relaxation rebuilt in cvxpy is infeasible too.
    """
    counts = {"feasible": 0, "infeasible": 0, "undecided": 0, "searched": 0}
    for u_pos, ratio, ang in _random_sags(204, 11):
        for dof in (DOF_ALL, DOF_METHODS):
            un = u_pos * ratio * np.exp(1j * np.radians(ang))
            r = physical_bound((u_pos, un, I_FRT), dof=dof, margins=False)
            inp = bound_inputs(u_pos, un, 0j, I_FRT, PRM, CC, OP)
            if r.feasible is True:
                counts["feasible"] += 1
                wf = br.arm_waveforms(_x(r.state), inp["Ud_p"], inp["Ud_n"], inp["Is_p"], LIM,
                                      n=2000)
                vio = br.violation(wf, LIM)
                assert vio["worst"] <= 1e-6, (u_pos, ratio, ang, dof, vio)
                assert max(vio["P_v"], vio["P_leg"]) < 1e-6 * LIM.S_b
            elif r.feasible is False:
                counts["infeasible"] += 1
                if counts["searched"] >= N_SEARCH:
                    continue
                counts["searched"] += 1
                worst = br.search_state(inp["Ud_p"], inp["Ud_n"], inp["Is_p"], LIM, dof)
                assert worst > 0.0, (u_pos, ratio, ang, dof, worst)
                if r.info.get("outer_feasibility") == "PrimalInfeasible":
                    free = [j for d in dof for j in bb.DOF_INDEX[d]]
                    fixed = [j for j in range(1, N_STATE) if j not in free]
                    rx = Relaxation(BalanceModel(inp["Ud_p"], inp["Ud_n"], inp["Is_p"], 0j,
                                                 LIM, 24), fixed)
                    eq = list(svec(rx.m.PV)) + list(svec(rx.m.PL))
                    ref = br.relaxation_cvxpy(rx, eq, np.zeros(svec(np.eye(N_STATE)).size),
                                              legs_zero=True)
                    assert ref["status"] in ("infeasible", "infeasible_inaccurate")
            else:
                counts["undecided"] += 1
    print(counts)
    assert counts["undecided"] <= 0.02 * (counts["feasible"] + counts["infeasible"]
                                          + counts["undecided"]), counts
    assert counts["infeasible"] > 0 and counts["feasible"] > 0, counts

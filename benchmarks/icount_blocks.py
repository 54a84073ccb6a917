"""Block-by-block instruction counts of the compiled loop (``icount.py blocks``).

Each block of one plant step and of the controller is called ``calls`` times from a compiled
driver on the state of a real closed-loop run (the paper's controller at the rated point,
after ``t_end`` simulated seconds), so its count per call is that of the block in the loop up
to inlining effects; the whole loop is counted beside, per plant step, to check the sum.
Drivers of stateful blocks work on copies of the state (the run is not disturbed). Pure
blocks get an input that changes by a rounding-size amount per call, so that the compiler
cannot hoist them out of the driver's loop.

The drivers are compiled without numba's reference counting (``_nrt=False``, as the plant
kernels): a driver that took the arrays out of the plant tuple at every call would otherwise
count its own locked reference-count updates. What the compiled loop spends on those in its
calls shows as the difference between the whole loop and the sum of its blocks.

Arm-averaged model, closed loop: the per-step blocks (grid voltage x3, insertion, network
step, capacitor update and bounds) and, every T_s = 5 steps, the measurement, the controller
and its blocks, the loop's sample bookkeeping and the record row. Per-submodule model: the arm
calls on snapshots taken at a balancing step and at an ordinary step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mmcsim.control.filters import sos_step
from mmcsim.control.grid_side import sequence_phasors
from mmcsim.control.interface import control_step
from mmcsim.control.pi import pi_step, pi_step_lim
from mmcsim.control.pll import pll_step
from mmcsim.control.resonant import pir_step
from mmcsim.faults.schedule import frt_current_at, grid_voltage_abc_rot
from mmcsim.methods.compiled import call_method_at, method_at
from mmcsim.plant.arm_positions import _rebase_exact, _rebase_fast
from mmcsim.plant.arms import arms_balance, arms_charge, arms_insert, arms_measure
from mmcsim.plant.circuit import network_step, neutral_potential
from mmcsim.plant.model import plant_measure, plant_step
from mmcsim.refcalc.conditioning import grid_current_reference
from mmcsim.refcalc.limiter import ac_headroom, arm_mean_energies
from mmcsim.refcalc.sequences import phase_phasor
from mmcsim.refcalc.udiff0 import udiff0_bound, udiff0_estimate
from mmcsim.sim.kernel import _record, _sample_and_control


# ------------------------------------------------------------------------------------------
# drivers (one per block; K calls each)
# ------------------------------------------------------------------------------------------
@njit(cache=True, _nrt=False)
def d_empty(K, x):
    s = 0.0
    for k in range(K):
        s += x[k % 3]
    return s


@njit(cache=True, _nrt=False)
def d_grid(K, sched, out3):
    s = 0.0
    for k in range(K):
        t = 0.01 + 1e-9 * k
        grid_voltage_abc_rot(sched, t, math.cos(1.0 + 1e-12 * k), 0.5, out3)
        s += out3[0]
    return s


@njit(cache=True, _nrt=False)
def d_trig(K, omega):
    s = 0.0
    for k in range(K):
        t = 0.01 + 1e-9 * k
        s += math.cos(omega * t) + math.sin(omega * t)
    return s


@njit(cache=True, _nrt=False)
def d_plant_measure(K, plant, ug, meas):
    for k in range(K):
        plant_measure(plant, 0.01 + 1e-9 * k, ug, meas)
    return meas.v_sum[0]


@njit(cache=True, _nrt=False)
def d_control(K, ctrl, meas, out):
    for k in range(K):
        control_step(ctrl, meas, 0.01 + 1e-9 * k, out)
    return out.u_ref[0]


@njit(cache=True, _nrt=False)
def d_sample_and_control(K, ls, plant, ctrl, ug):
    for k in range(K):
        _sample_and_control(ls, plant, ctrl, 0.01 + 1e-9 * k, ug, 1)
        ls.code = 0
    return ls.held.u_ref[0]


@njit(cache=True, _nrt=False)
def d_insert(K, plant, u_ref):
    st = plant.st[0]
    for _k in range(K):
        arms_insert(st, plant.sm, u_ref, st.i_arm)
    return st.u_arm[0]


@njit(cache=True, _nrt=False)
def d_balance(K, plant):
    for _k in range(K):
        arms_balance(plant.st[0], plant.sm)
    return plant.st[0].v_sum[0]


@njit(cache=True, _nrt=False)
def d_record(K, rec, ls, plant, ug):
    for k in range(K):
        _record(rec[k % rec.shape[0]], ls, plant, 0.01, ug, True)
    return rec[0].t


@njit(cache=True, _nrt=False)
def d_neutral(K, plant, ug):
    s = 0.0
    for _k in range(K):
        s += neutral_potential(plant.net[0], plant.st[0], ug)
    return s


@njit(cache=True, _nrt=False)
def d_network(K, plant, ug0, ug1, ug2, dt):
    st = plant.st[0]
    for _k in range(K):
        network_step(plant.net[0], st, ug0, ug1, ug2, dt)
    return st.i_arm[0]


@njit(cache=True, _nrt=False)
def d_charge(K, plant, q):
    st = plant.st[0]
    for _k in range(K):
        arms_charge(st, plant.sm, q)
    return st.v_sum[0]


@njit(cache=True, _nrt=False)
def d_plant_step(K, plant, ug0, ug1, ug2, dt):
    ok = True
    for _k in range(K):
        ok = plant_step(plant, ug0, ug1, ug2, dt, 1e30, 1e30) and ok
    return ok


@njit(cache=True, _nrt=False)
def d_measure_arms(K, plant, meas):
    for _k in range(K):
        arms_measure(plant.st[0], plant.sm, meas.v_sum, meas.v_max, meas.v_min, meas.E_arm)
    return meas.v_max[0]


# per-submodule arm: every call restores the snapshot first (its cost is counted alone)
@njit(cache=True, _nrt=False)
def _restore(plant, st0, x0, o0):
    plant.st[0] = st0[0]
    x = plant.sm.x
    o = plant.sm.order
    for j in range(x.shape[0]):
        for i in range(x.shape[1]):
            x[j, i] = x0[j, i]
            o[j, i] = o0[j, i]


@njit(cache=True, _nrt=False)
def d_restore(K, plant, st0, x0, o0):
    for _k in range(K):
        _restore(plant, st0, x0, o0)
    return plant.st[0].v_sum[0]


@njit(cache=True, _nrt=False)
def d_rebase(K, plant, st0, x0, o0):
    s = 0
    for _k in range(K):
        _restore(plant, st0, x0, o0)
        for j in range(6):
            s += _rebase_exact(plant.st[0], plant.sm, j)
    return s


@njit(cache=True, _nrt=False)
def d_rebase_fast(K, plant, st0, x0, o0):
    for _k in range(K):
        _restore(plant, st0, x0, o0)
        for j in range(6):
            _rebase_fast(plant.st[0], plant.sm, j)
    return plant.st[0].v_sum[0]


@njit(cache=True, _nrt=False)
def d_balance_r(K, plant, st0, x0, o0):
    for _k in range(K):
        _restore(plant, st0, x0, o0)
        arms_balance(plant.st[0], plant.sm)
    return plant.st[0].v_sum[0]


@njit(cache=True, _nrt=False)
def d_balance_insert_r(K, plant, st0, x0, o0, u_ref):
    for _k in range(K):
        _restore(plant, st0, x0, o0)
        arms_balance(plant.st[0], plant.sm)
        arms_insert(plant.st[0], plant.sm, u_ref, plant.st[0].i_arm)
    return plant.st[0].v_sum[0]


@njit(cache=True, _nrt=False)
def d_insert_r(K, plant, st0, x0, o0, u_ref):
    for _k in range(K):
        _restore(plant, st0, x0, o0)
        arms_insert(plant.st[0], plant.sm, u_ref, plant.st[0].i_arm)
    return plant.st[0].v_sum[0]


# controller blocks (arguments as controller_step passes them)
@njit(cache=True, _nrt=False)
def d_seq(K, cs, cp, x3, theta):
    s = 0.0
    ct = math.cos(theta)  # once per sample in controller_step (the "cos+sin of theta" block)
    st = math.sin(theta)
    for _k in range(K):
        a, b, c = sequence_phasors(cs.sync.u_g, cp.sync.seq, x3[0], x3[1], x3[2], ct, st,
                                   cs.sync.out)
        s += a.real
    return s


@njit(cache=True, _nrt=False)
def d_pll(K, cs, cp, re, im):
    for k in range(K):
        pll_step(cs.sync.pll, cp.sync.pll, re, im + 1e-12 * k)
    return cs.sync.pll[0]


@njit(cache=True, _nrt=False)
def d_current_ref(K, cp, frt, u_pos):
    s = 0.0
    for k in range(K):
        t = 0.01 + 1e-9 * k
        r = grid_current_reference(cp.P_ref, cp.Q_ref, u_pos + 1e-9 * k, cp.U_min, cp.i_lim,
                                   3.0, frt_current_at(frt, t) * cp.I_base)
        s += r.real
    return s


@njit(cache=True, _nrt=False)
def d_pir_cc(K, cs, cp, e):
    s = 0.0
    for _k in range(K):
        s += pir_step(cs.i_s.alpha, cp.i_s.pir, e)
    return s


@njit(cache=True, _nrt=False)
def d_notch(K, cs, cp, x):
    s = 0.0
    for k in range(K):
        s += sos_step(cs.E_f.E_t, cp.E.notch, x + 1e-3 * k)
    return s


@njit(cache=True, _nrt=False)
def d_pi(K, cs, cp, e):
    s = 0.0
    for _k in range(K):
        s += pi_step(cs.E.E_ab, cp.E.pi_h, e)
    return s


@njit(cache=True, _nrt=False)
def d_cossin(K, theta):
    s = 0.0
    for k in range(K):
        th = theta + 1e-12 * k
        s += complex(math.cos(th), math.sin(th)).real
    return s


@njit(cache=True, _nrt=False)
def d_leg_power(K, Ud_p, Ud_n, Ud_0, Is_p, Is_n):
    s = 0.0
    for k in range(K):
        for ph in range(3):
            Udk = phase_phasor(Ud_p + 1e-9 * k, Ud_n, ph) + Ud_0
            Isk = phase_phasor(Is_p, Is_n, ph)
            s += (Udk * Isk.conjugate()).real
    return s


@njit(cache=True, _nrt=False)
def d_u0_bound(K, U_dc, Ud_p, Ud_n, margin, vs):
    s = 0.0
    for k in range(K):
        s += udiff0_bound(U_dc, Ud_p + 1e-9 * k, Ud_n, margin, vs)
    return s


@njit(cache=True, _nrt=False)
def d_refcalc(K, fn, m_in, m_par, m_state, m_out):
    # the controller's reference block: the method's kernel through its function pointer, on
    # the input record of the last update (the grid voltage nudged so no call is the same)
    ug = m_in.Ug_p
    for k in range(K):
        m_in.Ug_p = ug + 1e-9 * k
        call_method_at(fn, m_in, m_par, m_state, m_out)
    m_in.Ug_p = ug
    return m_out.Isum_p.real


@njit(cache=True, _nrt=False)
def d_headroom(K, cs, cp, Ud_p, Ud_n, Is_p, Is_n, I_dc, Et, Eab, Eac, Eul):
    hd = cs.refcalc.head
    for k in range(K):
        arm_mean_energies(Et + 1e-9 * k, Eab, Eac, Eul, cs.refcalc.E_bar)
        ac_headroom(Ud_p, Ud_n, Is_p, Is_n, I_dc, cs.U0.U0, cs.refcalc.E_bar, cp.lim_par, hd)
    return hd[0]


@njit(cache=True, _nrt=False)
def d_u0(K, cs, cp, P_ul, I_dc, U0max):  # the U_diff^0DC loop's records
    s = 0.0
    for k in range(K):
        e0 = udiff0_estimate(P_ul, I_dc, cp.I_dc_min)
        s += pi_step_lim(cs.pi, cp.pi, e0 + 1e-9 * k, -U0max, U0max)
    return s


@njit(cache=True, _nrt=False)
def d_pir_ac(K, cs, cp, e):
    s = 0.0
    for _k in range(K):
        s += pir_step(cs.i_sum.pir[0], cp.i_sum.pir, e)
    return s


# ------------------------------------------------------------------------------------------
# the programme
# ------------------------------------------------------------------------------------------
def _copy_ctrl(ctrl):
    return ctrl._replace(st=ctrl.st.copy(), par=ctrl.par.copy(), m_in=ctrl.m_in.copy(),
                         m_state=ctrl.m_state.copy(), m_out=ctrl.m_out.copy())


def _copy_plant(plant):
    sm = plant.sm
    if sm is not None:
        sm = sm._replace(**{f: getattr(sm, f).copy() for f in sm._fields})
    return plant._replace(st=plant.st.copy(), sm=sm)


def _measure_loop(cnt, label, lc, plant, ctrl, sched, rec, ls, stop):
    """The whole loop from the present state to ``stop``, on copies (every repeat of a wall
    clock measurement starts from the same state)."""
    from mmcsim.sim.kernel import run_loop

    def fresh():
        return (lc, _copy_plant(plant), _copy_ctrl(ctrl), sched, rec.copy(), ls.copy(), stop)

    if hasattr(cnt, "times"):  # wall clock: copy inside (microseconds against milliseconds)
        cnt.measure(label, lambda: run_loop(*fresh()))
    else:
        cnt.measure(label, run_loop, *fresh())


class _Warm:
    """Call a driver once with K = 1, uncounted (the first call loads it from the numba
    cache, millions of instructions), then count the K calls."""

    def __init__(self, cnt):
        self.cnt = cnt

    def measure(self, label, fn, K, *args):
        if hasattr(fn, "py_func"):
            fn(1, *args)
        return self.cnt.measure(label, fn, K, *args)


def run_blocks(args, cnt) -> None:
    """Count the blocks (inside valgrind; natively the counts are no-ops)."""
    from icount_setup import loop_setup, loop_state

    from mmcsim.sim.kernel import run_loop

    K = args.calls
    raw = cnt
    cnt = _Warm(cnt)
    p, cfg, sched, ctrl, _ = loop_setup("averaged", 433, args.t_end + 0.1, "paper")
    plant, lc, rec, ls, n_steps = loop_state(p, cfg, sched, ctrl)
    warm = int(round(args.t_end / cfg.dt))
    run_loop(lc, plant, ctrl, sched, rec, ls, warm)
    _measure_loop(raw, f"loop averaged (whole) steps={n_steps - warm}", lc, plant, ctrl, sched,
                  rec, ls, n_steps)
    ug = ls["ug0"].copy()
    meas = ls["meas"]
    sig = ls["out"]["sig"]
    x3 = np.array([1.0, 2.0, 3.0])
    cnt.measure(f"driver overhead calls={K}", d_empty, K, x3)
    cnt.measure(f"grid voltage (3 per step) calls={K}", d_grid, K, sched, np.zeros(3))
    cnt.measure(f"cos+sin of omega t calls={K}", d_trig, K, p.omega)
    pl = _copy_plant(plant)
    cnt.measure(f"arms_insert calls={K}", d_insert, K, pl, ls["held"]["u_ref"].copy())
    pl = _copy_plant(plant)
    cnt.measure(f"network_step (RK4) calls={K}", d_network, K, pl, ug, ug, ug, cfg.dt)
    pl = _copy_plant(plant)
    cnt.measure(f"arms_charge calls={K}", d_charge, K, pl, pl.st[0]["q"].copy() * 0.0)
    pl = _copy_plant(plant)
    cnt.measure(f"plant_step (network + charge + bounds) calls={K}", d_plant_step, K, pl, ug,
                ug, ug, cfg.dt)
    pl = _copy_plant(plant)
    m2 = ls["meas"].copy()
    cnt.measure(f"plant_measure calls={K}", d_plant_measure, K, pl, ug, m2)
    c2 = _copy_ctrl(ctrl)
    o2 = ls["out"].copy()
    cnt.measure(f"control_step (whole controller) calls={K}", d_control, K, c2, meas.copy(), o2)
    ls2 = ls.copy()
    pl = _copy_plant(plant)
    cnt.measure(f"_sample_and_control (measure + controller + ZOH) calls={K}",
                d_sample_and_control, K, ls2, pl, _copy_ctrl(ctrl), ug)
    ls2 = ls.copy()
    r2 = rec.copy()
    cnt.measure(f"_record (incl. neutral potential) calls={K}", d_record, K, r2, ls2,
                _copy_plant(plant), ug)
    cnt.measure(f"neutral_potential calls={K}", d_neutral, K, _copy_plant(plant), ug)
    # controller blocks
    cs_ctrl = _copy_ctrl(ctrl)
    cs, cp = cs_ctrl.st[0], cs_ctrl.par[0]
    theta = float(sig["theta"])
    Ug_p = complex(sig["U_g_pos_re"], sig["U_g_pos_im"])
    Is_p = complex(sig["I_s_pos_re"], sig["I_s_pos_im"])
    Is_n = complex(sig["I_s_neg_re"], sig["I_s_neg_im"])
    Ud_p = complex(sig["U_diff_pos_re"], sig["U_diff_pos_im"])
    Ud_n = complex(sig["U_diff_neg_re"], sig["U_diff_neg_im"])
    P_ul = sig["P_ul_ref"].copy()
    I_dc = sig["I_dc_ref"].copy()
    cnt.measure(f"ctrl: sequence extraction (x3 per sample) calls={K}", d_seq, K, cs, cp,
                meas["u_g"].copy(), theta)
    cnt.measure(f"ctrl: PLL calls={K}", d_pll, K, cs, cp, Ug_p.real, Ug_p.imag)
    cnt.measure(f"ctrl: grid current reference + FRT lookup calls={K}", d_current_ref, K,
                cp["I_s_ref"], cs_ctrl.frt, abs(Ug_p))
    cnt.measure(f"ctrl: cos+sin of theta calls={K}", d_cossin, K, theta)
    cnt.measure(f"ctrl: PR grid current (x2 per sample) calls={K}", d_pir_cc, K, cs, cp, 1.0)
    cnt.measure(f"ctrl: notch cascade (x6 per sample) calls={K}", d_notch, K, cs, cp,
                float(meas["E_arm"].sum()))
    cnt.measure(f"ctrl: energy PI (x6 per sample) calls={K}", d_pi, K, cs, cp, 1.0)
    cnt.measure(f"ctrl: leg AC powers (3 phases) calls={K}", d_leg_power, K, Ud_p, Ud_n, 0j,
                Is_p, Is_n)
    cnt.measure(f"ctrl: U_diff0 bound calls={K}", d_u0_bound, K, cp["U_dc"], Ud_p, Ud_n,
                cp["U0"]["margin"], float(meas["v_sum"].mean()))
    cnt.measure(f"ctrl: reference method ({method_at(cs_ctrl.method).name}) calls={K}", d_refcalc,
                K, cs_ctrl.method, cs_ctrl.m_in[0], cs_ctrl.m_par, cs_ctrl.m_state,
                cs_ctrl.m_out[0])
    cnt.measure(f"ctrl: limiter headroom (mean arm energies + per-phase I_max) calls={K}",
                d_headroom, K, cs, cp, Ud_p, Ud_n, Is_p, Is_n, I_dc, float(sig["E_t_f"]),
                float(sig["E_ab_f"]), float(sig["E_ac_f"]), sig["E_ul_f"].copy())
    cnt.measure(f"ctrl: U_diff0 estimate + PI calls={K}", d_u0, K, cs["U0"], cp["U0"], P_ul,
                I_dc, float(sig["U0dc_max"]))
    cnt.measure(f"ctrl: PR additive current (x3 per sample) calls={K}", d_pir_ac, K, cs, cp,
                1.0)
    if args.submodule:
        _submodule_blocks(args, raw)


def _submodule_blocks(args, raw) -> None:
    from icount_setup import loop_setup, loop_state

    from mmcsim.sim.kernel import run_loop

    K = max(1, args.calls // 10)
    for n in args.submodule:
        p, cfg, sched, ctrl, _ = loop_setup("submodule", n, args.t_end + 0.02, "paper")
        plant, lc, rec, ls, n_steps = loop_state(p, cfg, sched, ctrl)
        warm = int(round(args.t_end / cfg.dt))
        # stop just before a balancing step (its measurement and balance not yet done)
        run_loop(lc, plant, ctrl, sched, rec, ls, warm)
        u_ref = ls["held"]["u_ref"].copy()
        m2 = ls["meas"].copy()
        _measure_loop(raw, f"sm N={n}: loop (whole) steps=1000", lc, plant, ctrl, sched, rec, ls,
                      warm + 1000)
        for fn, a in ((d_measure_arms, (m2,)), (d_balance, ()), (d_insert, (u_ref,)),
                      (d_charge, (u_ref,))):  # load from the cache, uncounted
            fn(1, _copy_plant(plant), *a)
        base = _copy_plant(plant)
        raw.measure(f"sm N={n}: arms_measure calls={K}", d_measure_arms, K, base, m2)
        snap = (plant.st.copy(), plant.sm.x.copy(), plant.sm.order.copy())
        for label, fn, extra in (
                ("restore a snapshot (subtracted below)", d_restore, ()),
                ("exact rebase pass of the six arms", d_rebase, ()),
                ("rebase of the inserted runs", d_rebase_fast, ()),
                ("arms_balance", d_balance_r, ()),
                ("arms_balance + arms_insert", d_balance_insert_r, (u_ref,))):
            wk = _copy_plant(plant)
            fn(1, wk, *snap, *extra)
            raw.measure(f"sm N={n}: {label} calls={K}", fn, K, wk, *snap, *extra)
        raw.measure(f"sm N={n}: arms_insert, unchanged insertion calls={K * 10}", d_insert,
                    K * 10, _copy_plant(plant), u_ref)
        raw.measure(f"sm N={n}: arms_charge calls={K * 10}", d_charge, K * 10,
                    _copy_plant(plant), u_ref * 0.0)
        # an ordinary step: the one after the balancing step
        run_loop(lc, plant, ctrl, sched, rec, ls, warm + 1)
        snap = (plant.st.copy(), plant.sm.x.copy(), plant.sm.order.copy())
        u1 = ls["held"]["u_ref"].copy()
        wk = _copy_plant(plant)
        d_insert_r(1, wk, *snap, u1)
        raw.measure(f"sm N={n}: restore + arms_insert, ordinary step calls={K}", d_insert_r,
                    K, wk, *snap, u1)

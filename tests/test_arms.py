"""The per-submodule arm against an independent, straightforward reference, step by step.

``StraightArm`` below is a TEST REFERENCE ONLY: the per-submodule update mmcsim used before
issue 12, written again in numpy. Every plant step it sums the inserted voltages and
elastances and adds q/C_i to every inserted capacitor; at every balancing instant it sorts each
arm stably by voltage (ties keep their previous order). The engine's arm
(:mod:`mmcsim.plant.arms`) instead keeps a charge accumulator per arm, materialises voltages
only when the insertion changes or at a balancing instant, and keeps running sums; the two must
agree to rounding: the same insertion decisions, the same order after every sort, the same
inserted voltage and elastance, the same per-submodule voltages, and the same measurement
(sum, energy, exact highest and lowest voltage).

The engine is stepped one plant step at a time (``run_loop`` continues from its loop state
with bit-identical results, the way ``run_engine`` runs chunks); the reference takes only what
an arm receives from outside: the held arm voltage reference, the arm current at the start of
the step (charging or discharging) and the charge of the step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmcsim.control.controller import ControlConfig
from mmcsim.control.interface import openloop_controller, paper_controller
from mmcsim.control.openloop import openloop_params
from mmcsim.plant.arms import submodule_voltages
from mmcsim.plant.model import build_plant
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.plant.steady import steady_state
from mmcsim.sim.engine import SimConfig, loop_records
from mmcsim.sim.kernel import run_loop


class StraightArm:
    """TEST REFERENCE: the straightforward per-submodule arm (O(N) per step), numpy."""

    def __init__(self, v: np.ndarray, C: np.ndarray, sorting: bool):
        self.v = v.astype(float).copy()  # by submodule index
        self.C = C.astype(float).copy()
        self.S = 1.0 / self.C
        self.N = v.shape[1]
        self.order = np.tile(np.arange(self.N), (6, 1))
        self.sorting = sorting
        self.ins = [np.zeros(0, dtype=np.int64)] * 6

    def balance(self) -> None:
        if self.sorting:
            for j in range(6):
                o = self.order[j]
                self.order[j] = o[np.argsort(self.v[j, o], kind="stable")]

    def insert(self, u_ref, i_arm):
        """NLC level and the inserted set; returns n, inserted voltage, elastance."""
        n_out, u_out, s_out = np.zeros(6, int), np.zeros(6), np.zeros(6)
        for j in range(6):
            vbar = self.v[j].sum() / self.N
            n = int(math.floor(u_ref[j] / vbar + 0.5)) if vbar > 0 else 0
            n = min(max(n, 0), self.N)
            o = self.order[j]
            self.ins[j] = o[:n] if i_arm[j] >= 0.0 else o[self.N - n:]
            n_out[j] = n
            u_out[j] = self.v[j, self.ins[j]].sum()
            s_out[j] = self.S[j, self.ins[j]].sum()
        return n_out, u_out, s_out

    def charge(self, q) -> None:
        for j in range(6):
            self.v[j, self.ins[j]] += q[j] * self.S[j, self.ins[j]]

    def measure(self):
        """v_sum, v_max, v_min, E_arm of the six arms."""
        return (self.v.sum(axis=1), self.v.max(axis=1), self.v.min(axis=1),
                0.5 * (self.C * self.v**2).sum(axis=1))


def _loop(p: MMCParams, cfg: SimConfig, ctrl):
    """The plant and the loop records, as ``run_engine`` builds them."""
    plant = build_plant(p, cfg.model, cfg.sorting, ss=steady_state(p, OperatingPoint()))
    lc, ls, rec = loop_records(p, cfg)
    n_steps = int(lc[0]["n_steps"])
    # one step more than is run: the loop's closing row (a re-insertion at the stop) never
    # happens, so that after every step the plant shows the insertion of that step
    lc[0]["n_steps"] = n_steps + 1
    return plant, lc[0], rec, ls[0], n_steps


def lockstep(p: MMCParams, cfg: SimConfig, closed_loop: bool, v_every: int = 50) -> dict:
    """Run the engine step by step beside the reference arm; return the largest differences.

    Insertion decisions and orders must agree exactly (asserted here, with the step); the
    continuous quantities are returned relative to their scale.
    """
    ss = steady_state(p, OperatingPoint())
    if closed_loop:
        ctrl = paper_controller(p, OperatingPoint(), ControlConfig(T_s=cfg.T_s), ss, None,
                                cfg.delay_samples)
    else:
        ctrl = openloop_controller(openloop_params(p.omega, ss.A, ss.U_diff))
    sched = np.array([[0.0, p.U_base, 0.0, 0.0, 0.0, 0.0, 0.0]])
    plant, lc, rec, ls, n_steps = _loop(p, cfg, ctrl)
    st, sm = plant.st[0], plant.sm
    ref = StraightArm(submodule_voltages(st, sm), sm.C, cfg.sorting)
    ctrl_every, bal_every = int(lc["ctrl_every"]), int(lc["bal_every"])
    vs = float(ref.v.mean())  # voltage scale of one submodule
    d = {"v_sm": 0.0, "u_arm": 0.0, "S": 0.0, "v_sum": 0.0, "v_max": 0.0, "v_min": 0.0,
         "E_arm": 0.0}
    Sscale = p.N / p.C_SM
    Escale = p.E_arm_nom
    for step in range(n_steps):
        i0 = st["i_arm"].copy()
        run_loop(lc, plant, ctrl, sched, rec, ls, step + 1)
        assert int(ls["code"]) == 0, (step, int(ls["code"]))
        if step % ctrl_every == 0:  # the measurement of this step (before its balancing)
            m = ls["meas"]
            for k, r in zip(("v_sum", "v_max", "v_min", "E_arm"), ref.measure(), strict=True):
                sc = Escale if k == "E_arm" else vs * (p.N if k == "v_sum" else 1)
                d[k] = max(d[k], float(np.abs(m[k] - r).max()) / sc)
        if step % bal_every == 0:
            ref.balance()
            assert np.array_equal(ref.order, sm.order), f"order differs after step {step}"
        n, u, s = ref.insert(ls["held"]["u_ref"], i0)
        assert np.array_equal(n, st["n_ins"]), (step, n, st["n_ins"])
        for j in range(6):  # the same submodules inserted
            eng = np.sort(sm.order[j, st["lo"][j]:st["hi"][j]])
            assert np.array_equal(np.sort(ref.ins[j]), eng), (step, j)
        d["u_arm"] = max(d["u_arm"], float(np.abs(u - st["u_arm"]).max()) / (p.N * vs))
        d["S"] = max(d["S"], float(np.abs(s - st["S"]).max()) / Sscale)
        ref.charge(st["q"])
        if step % v_every == 0 or step == n_steps - 1:
            dv = np.abs(submodule_voltages(st, sm) - ref.v).max()
            d["v_sm"] = max(d["v_sm"], float(dv) / vs)
    d["v_sm_abs_V"] = d["v_sm"] * vs
    return d


# every difference is round-off: the accumulator applies the same charges in another order of
# floating-point operations (a few products per insertion span instead of one per step)
ROUNDING = 1e-12


@pytest.mark.parametrize(("N", "closed_loop", "t_end"), [(50, True, 0.1), (433, True, 0.04),
                                                         (50, False, 0.06)])
def test_arm_matches_straight_reference(N, closed_loop, t_end):
    """Sorting at every controller sample (default), equal capacitances.

    Measured (relative to a submodule voltage, its arm sum, the arm elastance, E_arm,n): all
    differences below 1e-14; the same insertion and order at every step.
    """
    p = MMCParams(N=N)
    cfg = SimConfig(model="submodule", t_end=t_end)
    d = lockstep(p, cfg, closed_loop)
    print(f"N={N} closed={closed_loop}: " + ", ".join(f"{k} {v:.1e}" for k, v in d.items()))
    for k in ("v_sm", "u_arm", "S", "v_sum", "v_max", "v_min", "E_arm"):
        assert d[k] < ROUNDING, k


@pytest.mark.parametrize(("C_tol", "period"), [(0.05, 400e-6), (0.0, 400e-6), (0.0, 10e-3)])
def test_arm_tolerances_and_slow_balancing(C_tol, period):
    """Balancing every 4 (100) controller samples, closed loop, N = 50, R_on = 1 mohm; with
    C_tol = 5 % the capacitances differ per submodule, so every inserted capacitor gains q/C_i
    of its own (the reference applies exactly that, every step).

    The measurements between balancing instants exercise the three ways to the extremes: the
    scan of an arm whose inserted voltages are held as w + Q/C_i (C_tol > 0), the ends of
    the pieces between the recorded insertion edges (equal C, 400 us: up to 5 edges) and,
    with 10 ms, the scan once the list of edges has overflowed (measured: at 36 % of the
    samples; the list is at its capacity of 32 edges or beyond)."""
    p = MMCParams(N=50, C_tol=C_tol, R_on=1e-3, seed=3)
    cfg = SimConfig(model="submodule", t_end=0.06, balancing_period=period)
    d = lockstep(p, cfg, True)
    print(f"C_tol {C_tol}, balancing {period}: " + ", ".join(f"{k} {v:.1e}" for k, v in d.items()))
    for k in ("v_sm", "u_arm", "S", "v_sum", "v_max", "v_min", "E_arm"):
        assert d[k] < ROUNDING, k


def test_arm_sorting_off():
    """No sorting: the positions keep the submodule order; the open loop spreads the arm."""
    p = MMCParams(N=50)
    cfg = SimConfig(model="submodule", t_end=0.04, sorting=False, T_s=20e-6, rec_dt=20e-6)
    d = lockstep(p, cfg, False)
    print("sorting off: " + ", ".join(f"{k} {v:.1e}" for k, v in d.items()))
    for k in ("v_sm", "u_arm", "S", "v_sum", "v_max", "v_min", "E_arm"):
        assert d[k] < ROUNDING, k


def test_natural_merge_sort_is_the_stable_sort():
    """The merge sort of the balancing against numpy's stable argsort: random keys with many
    ties (quantised), already sorted, reversed, all equal, a shifted block (the typical
    balancing input), runs interleaving by blocks of equal values, single elements; the order
    of equal keys is the previous order."""
    from mmcsim.plant.merge_sort import natural_merge_sort

    rng = np.random.default_rng(12)
    cases = [rng.integers(0, 5, 40).astype(float), np.arange(30.0), np.arange(30.0)[::-1],
             np.ones(17), np.array([1.0]), np.array([2.0, 1.0])]
    for n in (7, 50, 433):
        base = np.sort(rng.uniform(0.0, 16.0, n))
        k = n // 2
        shifted = base.copy()
        shifted[:k] += 15.0  # the inserted lowest run charged by one balancing period
        cases += [shifted, np.round(shifted), rng.uniform(0, 1, n)]
        # runs that interleave by blocks of equal values (the merge copies blocks whole):
        # ties within and across runs, blocks of one to many values
        blocks = [np.sort(rng.integers(0, 9, rng.integers(1, n + 1))).astype(float)
                  for _ in range(4)]
        cases += [np.concatenate(blocks), np.concatenate([np.repeat(blocks[0], 3), blocks[1]])]
    for keys in cases:
        ix = rng.permutation(keys.size).astype(np.int64)  # previous order (tie breaker)
        x = keys.copy()
        ix0 = ix.copy()
        n = keys.size
        natural_merge_sort(x, ix, np.zeros(n), np.zeros(n, np.int64), np.zeros(n + 2, np.int64))
        perm = np.argsort(keys, kind="stable")
        np.testing.assert_array_equal(x, keys[perm])
        np.testing.assert_array_equal(ix, ix0[perm])


def test_natural_merge_sort_terminates_on_nan():
    """A NaN makes the comparisons inconsistent; the sort must still end with a permutation
    of its input (the merge by blocks takes at least one value per block)."""
    from mmcsim.plant.merge_sort import natural_merge_sort

    rng = np.random.default_rng(3)
    for n in (5, 50, 433):
        for _ in range(20):
            keys = np.sort(rng.uniform(0.0, 10.0, n))
            keys[: n // 2] += 3.0
            keys[rng.integers(0, n, 1 + n // 50)] = np.nan
            x = keys.copy()
            ix = np.arange(n, dtype=np.int64)
            natural_merge_sort(x, ix, np.zeros(n), np.zeros(n, np.int64),
                               np.zeros(n + 2, np.int64))
            np.testing.assert_array_equal(np.sort(ix), np.arange(n))
            np.testing.assert_array_equal(x, keys[ix])

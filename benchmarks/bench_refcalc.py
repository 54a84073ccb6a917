"""Benchmark of the vectorised reference path (10^6 operating points, one core).

Run:  PYTHONPATH=src python benchmarks/bench_refcalc.py [--n 1000000] [--methods 0 1 2 3 4 5 6]

Method 5 (``mmcsim.refcalc.method5``) runs on the same points with per-phase limits I_max and a
U_diff^0DC bound; it is also timed on constrained (limits active, deliverable) and infeasible
subsets, whose per-point cost is reported separately.

Method 6 (``mmcsim.methods.whole``) exists only as a reference method: it is timed through the
interface kernels, beside Method 5's interface kernel on the same input records (the points
above in SI units of Table II, 1/3 of them with their request 30x larger), each update
starting from the previous allocation of that point's first pass.

Compile (or cache load) time is measured separately from the timed runs. Results are written
to benchmarks/bench_refcalc.json next to this file.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from numba import njit

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from mmcsim._machine import machine_info  # noqa: E402
from mmcsim.refcalc.method5 import OUT5_SIZE, SCALE_PU, method5_loop  # noqa: E402
from mmcsim.refcalc.vertical import OUT_SIZE, ac_additive_reference_loop  # noqa: E402


def operating_points(n: int, seed: int = 0) -> tuple:
    rng = np.random.default_rng(seed)

    def c(scale):
        return (rng.normal(scale=scale, size=n) + 1j * rng.normal(scale=scale, size=n))

    Ug_p = 1.0 + c(0.1)
    Ug_n = c(0.2)
    Is_p = 0.95 - 0.31j + c(0.1)
    Z_eq = 0.005 + 0.18j + (0.01 + 0.15j) / 2
    Ud_p = Ug_p + Z_eq * Is_p
    Ud_n = Ug_n.copy()
    Is_n = np.zeros(n, complex)
    Z_arm = np.full(n, 0.01 + 0.15j)
    P = rng.normal(scale=0.02, size=(n, 3))
    Idc = 0.28 + 0.02 * rng.normal(size=(n, 3))
    U0 = 0.01 * rng.normal(size=n)
    Imax = np.full(n, 0.5)
    return Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P, Idc, U0, Imax


def method5_args(pts: tuple, P_scale: float = 1.0, imax: float = 0.5, u0max: float = 0.02):
    """Method 5 inputs from the common points: per-phase limits (N, 3) and U0 bound (N,)."""
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P, Idc, _U0, _Imax = pts
    n = Ug_p.shape[0]
    return (Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, np.ascontiguousarray(P * P_scale), Idc,
            np.full((n, 3), imax), np.full(n, u0max), SCALE_PU)


def bench_method5(pts: tuple, n: int, repeat: int) -> dict:
    out = np.empty((n, OUT5_SIZE))
    small = tuple(a[:10] for a in method5_args(pts)[:11]) + (SCALE_PU,)
    t0 = time.perf_counter()
    method5_loop(*small, np.empty((10, OUT5_SIZE)))
    compile_s = time.perf_counter() - t0
    res = {"compile_or_cache_load_s": compile_s}
    # typical points (as for Methods 0-4), then demands 30x and 300x larger on a subset:
    # the limits are active (deliverable) or the demand cannot be delivered (infeasible)
    for label, fac, m in (("typical", 1.0, n), ("large_demand_x30", 30.0, min(n, 20000)),
                          ("infeasible_x300", 300.0, min(n, 20000))):
        args = tuple(a[:m] for a in method5_args(pts, fac)[:11]) + (SCALE_PU,)
        o = out[:m]
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            method5_loop(*args, o)
            times.append(time.perf_counter() - t0)
        st = o[:, 14].astype(int)
        res[label] = {"n_points": m, "best_s": min(times), "median_s": float(np.median(times)),
                      "ns_per_point": 1e9 * min(times) / m,
                      "fraction_fast_path": float((st == 0).mean()),
                      "fraction_newton": float((st == 1).mean()),
                      "fraction_interior_point": float((st == 4).mean()),
                      "fraction_iteration_cap": float((st == 2).mean()),
                      "fraction_limited": float(o[:, 4].mean()),
                      "mean_iterations": float(o[:, 13].mean()),
                      "max_iterations": float(o[:, 13].max()),
                      "all_finite": bool(np.isfinite(o).all())}
        r = res[label]
        print(f"method 5 [{label}]: best {r['best_s']:.3f} s for {m} points "
              f"({r['ns_per_point']:.0f} ns/point), fast path {r['fraction_fast_path']:.1%}, "
              f"Newton {r['fraction_newton']:.1%}, interior point "
              f"{r['fraction_interior_point']:.1%}, cap {r['fraction_iteration_cap']:.2%}")
    res.update({k: res["typical"][k] for k in ("best_s", "median_s", "ns_per_point",
                                               "fraction_limited", "all_finite")})
    return res


@njit(cache=True)
def _rows(kernel, inputs, par, state, outputs):
    for i in range(inputs.shape[0]):
        kernel(inputs[i], par, state, outputs[i])


def interface_records(pts: tuple, n: int):
    """The points as METHOD_INPUT records in SI units of Table II (every third request 30x)."""
    from mmcsim.methods import METHOD_INPUT
    from mmcsim.plant.params import MMCParams
    from mmcsim.refcalc.udiff0 import udiff0_bound

    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P, Idc, _U0, Imax = (a[:n] for a in pts)
    p = MMCParams()
    Ub, Ib = p.U_base, p.I_base
    rec = METHOD_INPUT.zeros(n)
    rec["Ug_p"], rec["Ug_n"] = Ug_p * Ub, Ug_n * Ub
    rec["Ud_p"], rec["Ud_n"] = Ud_p * Ub, Ud_n * Ub
    rec["Is_p"], rec["Is_n"] = Is_p * Ib, Is_n * Ib
    rec["Z_arm"] = p.Z_arm
    big = np.arange(n) % 3 == 0
    rec["P_ul"] = P * p.S_n * np.where(big, 30.0, 1.0)[:, None]
    rec["I_dc"] = Idc * Ib
    rec["I_max"] = (Imax * Ib)[:, None]
    rec["U0_max"] = [udiff0_bound(p.U_dc, complex(a), complex(b), 0.05 * p.U_dc / 2, p.U_dc)
                     for a, b in zip(rec["Ud_p"], rec["Ud_n"], strict=True)]
    rec["v_sum"] = p.U_dc
    rec["U_dc"], rec["omega"], rec["T"] = p.U_dc, p.omega, 1e-4
    return rec


def interface_method(m: int, rec):
    """(kernel, par, state, input, output) of built-in ``m`` for a second pass over ``rec``.

    A first pass from zero gives each point its previous allocation (and Method 6 its
    previous U_z, in the output records); the second pass is the one measured.
    """
    from mmcsim.control.interface import method_params
    from mmcsim.methods import METHOD_OUTPUT, resolve_method
    from mmcsim.plant.params import MMCParams
    from mmcsim.studies.paper import paper_scenario

    sc = paper_scenario("internal_C", m, "averaged")
    meth = resolve_method(m)
    par = method_params(meth, MMCParams(), sc.op, sc.control)
    state = np.zeros(meth.state_size)
    out = METHOD_OUTPUT.zeros(rec.shape[0])
    _rows(meth.kernel_at(par), rec, par, state, out)
    inp = rec.copy()
    inp["Isum_p_prev"], inp["Isum_n_prev"], inp["U0"] = out["Isum_p"], out["Isum_n"], out["U0"]
    return meth.kernel_at(par), par, state, inp, out


def bench_interface(pts: tuple, n: int, repeat: int) -> dict:
    """Methods 5 and 6 through their interface kernels on the same records (ns per update)."""
    rec = interface_records(pts, n)
    res = {}
    for m in (5, 6):
        kernel, par, state, inp, out = interface_method(m, rec)
        times = []
        for _ in range(repeat):
            o = out.copy()
            t0 = time.perf_counter()
            _rows(kernel, inp, par, state, o)
            times.append(time.perf_counter() - t0)
        res[str(m)] = {"n_points": n, "best_s": min(times), "median_s": float(np.median(times)),
                       "ns_per_update": 1e9 * min(times) / n,
                       "fraction_limited": float(o["limited"].mean())}
        print(f"method {m} (interface): {res[str(m)]['ns_per_update']:.0f} ns/update, limited "
              f"{res[str(m)]['fraction_limited']:.1%}")
    res["6_minus_5_ns"] = res["6"]["ns_per_update"] - res["5"]["ns_per_update"]
    print(f"method 6 - method 5: {res['6_minus_5_ns']:.0f} ns/update")
    return res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--methods", type=int, nargs="*", default=[0, 1, 2, 3, 4, 5, 6])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    small = operating_points(10)
    out = np.empty((10, OUT_SIZE))
    t0 = time.perf_counter()
    ac_additive_reference_loop(4, *small, out)
    compile_s = time.perf_counter() - t0  # compile, or load from the numba cache

    pts = operating_points(args.n)
    out = np.empty((args.n, OUT_SIZE))
    results = {}
    for m in args.methods:
        if m == 5:
            results["5"] = bench_method5(pts, args.n, args.repeat)
            continue
        if m == 6:
            results["interface_5_6"] = bench_interface(pts, min(args.n, 200_000), args.repeat)
            continue
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            ac_additive_reference_loop(m, *pts, out)
            times.append(time.perf_counter() - t0)
        results[str(m)] = {
            "best_s": min(times), "median_s": float(np.median(times)),
            "ns_per_point": 1e9 * min(times) / args.n,
            "fraction_limited": float(out[:, 4].mean()),
            "fraction_singular": float(out[:, 7].mean()),
            "all_finite": bool(np.isfinite(out).all()),
        }
        print(f"method {m}: best {min(times):.3f} s for {args.n} points "
              f"({results[str(m)]['ns_per_point']:.0f} ns/point), "
              f"limited {results[str(m)]['fraction_limited']:.3%}")
    print(f"first call (compile or cache load): {compile_s:.2f} s")
    data = {"n_points": args.n, "repeat": args.repeat, "compile_or_cache_load_s": compile_s,
            "threads": 1, "methods": results, "machine": machine_info()}
    path = Path(__file__).with_name("bench_refcalc.json")
    path.write_text(json.dumps(data, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

"""The batched engine against the single loop: eight runs side by side or one after the other.

Eight arm-averaged runs (1 s, fault from 0.2 s to 0.8 s: sequence sags at |U+| = 0.5 pu, |U-|
from 0 to 1.4 |U+| at eight angles, records every 1 ms as the maps) are run one by one through
:func:`mmcsim.sim.engine.run_engine` and together through :func:`mmcsim.sim.batch.run_batch`,
alternated for ``--rounds`` rounds; the figure is the loop's time per run and plant step (the
start states are built before the clock starts). ``--controller openloop`` runs the open-loop
reference generator instead of the paper's controller at the rated point, unfaulted (the plant's
share alone: eight copies of one run). Every batched
run is checked to give the bits of its run alone. Writes ``benchmarks/results/batch.json``.

``--asm`` instead counts the packed (vector) and scalar double-precision arithmetic instructions
in the machine code of the batch's plant kernels (``_plant_step``, ``_insert``), compiled afresh
for this CPU: the check that LLVM vectorised them.

Usage::

    PYTHONPATH=src python benchmarks/bench_batch.py [--rounds 5] [--method 4]
        [--controller paper|openloop] [--asm]
"""

from __future__ import annotations

import argparse
import cmath
import json
import math
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_engine import source_revision, trim_openloop  # noqa: E402

from mmcsim._machine import machine_info  # noqa: E402
from mmcsim.control.interface import openloop_controller  # noqa: E402
from mmcsim.control.openloop import openloop_params  # noqa: E402
from mmcsim.sim.batch import run_batch  # noqa: E402
from mmcsim.sim.engine import run_engine  # noqa: E402
from mmcsim.sim.simulate import prepare_run  # noqa: E402
from mmcsim.studies.scenario import scenario_from_dict  # noqa: E402

SAGS = [(0.2, 0), (1.0825, 30), (1.4, 70), (0.0, 0), (0.6, 120), (0.8, 200), (1.2, 300),
        (0.9, 10)]


def scenarios(method: int, faults: bool) -> list:
    out = []
    for ratio, angle in SAGS:
        un = ratio * 0.5 * cmath.exp(1j * math.radians(angle))
        d = {"sim": {"model": "averaged", "t_end": 1.0, "rec_dt": 1e-3},
             "control": {"method": method}}
        if faults:
            d["fault"] = {"kind": "sequence", "u_pos": [0.5, 0.0], "u_neg": [un.real, un.imag],
                          "t_start": 0.2, "t_clear": 0.8}
        out.append(scenario_from_dict(d))
    return out


def starts(scs: list, openloop) -> list:
    out = []
    for sc in scs:
        s = prepare_run(**sc.simulate_kwargs())
        if openloop is not None:
            s = s._replace(ctrl=openloop_controller(openloop_params(*openloop)))
        out.append(s)
    return out


def count_vector_ops() -> dict:
    """Packed and scalar double arithmetic instructions of the batch's plant kernels."""
    import re

    import numpy as np
    from numba import njit

    import mmcsim.sim.batch_kernel as bk

    X = np.zeros(bk.ROWS * bk.LANES)
    out = {}
    for name, args in (("_plant_step", (X, 2e-5)), ("_insert", (X,))):
        f = njit(_nrt=False, error_model="numpy")(getattr(bk, name).py_func)  # not cached
        f(*args)
        asm = next(iter(f.inspect_asm().values()))
        ops = re.findall(r"\bv(?:add|sub|mul|div)(pd|sd)\b[^\n]*?%([xyz]mm)", asm)
        out[name] = {"packed_zmm": sum(1 for k, r in ops if k == "pd" and r == "zmm"),
                     "packed_other": sum(1 for k, r in ops if k == "pd" and r != "zmm"),
                     "scalar": sum(1 for k, _ in ops if k == "sd")}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--method", type=int, default=4)
    ap.add_argument("--controller", choices=("paper", "openloop"), default="paper")
    ap.add_argument("--json", type=Path, default=HERE / "results" / "batch.json")
    ap.add_argument("--asm", action="store_true", help=count_vector_ops.__doc__)
    args = ap.parse_args()
    if args.asm:
        for name, c in count_vector_ops().items():
            print(f"{name}: {c['packed_zmm']} packed (zmm), {c['packed_other']} packed "
                  f"(xmm/ymm), {c['scalar']} scalar double add/sub/mul/div")
        return
    scs = scenarios(args.method, args.controller == "paper")
    openloop = None
    if args.controller == "openloop":
        p, cfg = scs[0].params, replace(scs[0].sim, t_end=1.0)
        A, Ud, _ = trim_openloop(p, cfg)
        openloop = (p.omega, A, Ud)
    n_steps = int(round(scs[0].sim.t_end / scs[0].sim.dt))
    # compile or load both loops, and check the bits once
    single = [run_engine(s.params, s.sim, s.table, s.ctrl, op=s.op, plant=s.plant,
                         raise_on_bound=False) for s in starts(scs, openloop)]
    batched = run_batch(starts(scs, openloop))
    same = all(a.rec.tobytes() == b.rec.tobytes() and a.status == b.status
               for a, b in zip(single, batched, strict=True))
    t_single, t_batch, load = [], [], []
    for _ in range(args.rounds):
        load.append(os.getloadavg()[0])
        ss = starts(scs, openloop)
        t0 = time.perf_counter()
        for s in ss:
            run_engine(s.params, s.sim, s.table, s.ctrl, op=s.op, plant=s.plant,
                       raise_on_bound=False)
        t_single.append((time.perf_counter() - t0) / len(ss))
        ss = starts(scs, openloop)
        t0 = time.perf_counter()
        run_batch(ss)
        t_batch.append((time.perf_counter() - t0) / len(ss))
    ratios = [a / b for a, b in zip(t_single, t_batch, strict=True)]
    rec = {
        "machine": machine_info(), "revision": source_revision(),
        "controller": args.controller, "method": args.method, "runs": len(scs),
        "plant_steps_per_run": n_steps, "rounds": args.rounds, "bit_identical": same,
        "single_ns_per_step": [1e9 * t / n_steps for t in t_single],
        "batched_ns_per_lane_step": [1e9 * t / n_steps for t in t_batch],
        "ratio_per_round": ratios, "ratio_median": statistics.median(ratios),
        "loadavg_1min_per_round": load,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rec, indent=1))
    for a, b, r in zip(rec["single_ns_per_step"], rec["batched_ns_per_lane_step"], ratios,
                       strict=True):
        print(f"single {a:6.1f} ns per step   batched {b:6.1f} ns per lane step   {r:.2f}x")
    print(f"median {rec['ratio_median']:.2f}x, bit-identical: {same}; wrote {args.json}")


if __name__ == "__main__":
    main()

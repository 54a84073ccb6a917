"""Side by side with the TU Delft MOOC's ``MMC.py``: the same open-loop MMC in one process.

The IEEE IES MOOC *Control and protection of HVDC/AC electrical grids* (TU Delft) publishes a
Python model of an MMC, ``Python/MMC.py`` in
https://github.com/control-protection-grids-tudelft/Control-and-protection-of-HVDC-AC-electrical-grids-IEEE-IES-MOOC
(MIT licence): twelve states (the Σ/Δ arm currents and capacitor voltages of the three legs,
one equivalent capacitor per arm), fixed modulation indices m^Σ = 1, m^Δ = -0.8 cos(ωt - 2πk/3)
applied continuously, integrated from zero by ``scipy.integrate.solve_ivp`` (RK45, default
tolerances) for 1.1 s with 20,000 output points. mmcsim does not ship that file; pass the path
of your copy with ``--mooc``. The benchmark executes the file's statements up to its
``solve_ivp`` call (its parameters and its right-hand side ``dxdt``; its plotting is not run)
and times, in this process and alternated round by round:

- ``MMC.py`` as published: ``solve_ivp(dxdt, (0, 1.1), x0, t_eval=linspace(0, 1.1, 20000))``;
- the same right-hand side at a tighter tolerance (``--rtol``, default 1e-6, ``atol`` 1 A and
  1 V);
- the same right-hand side with RK45 limited to mmcsim's 20 us step (``max_step``);
- mmcsim's arm-averaged open loop on the same circuit (N, arm capacitance, arm and phase
  reactor impedances, DC and grid voltage of ``MMC.py``), 20 us RK4, references sampled every
  100 us with a one-sample delay, every signal recorded every 60 us, from the steady state of
  the rated point (P = 0.95 pu, Q = 0.31 pu) trimmed as in ``bench_engine.py``;
- the same with the per-submodule model (N = 400 submodules per arm, sorting every 100 us).

The models are not the same: ``MMC.py`` has no modulator sampling, no controller and starts a
charging transient from zero; mmcsim's runs are at a steady operating point. The comparison is
of the cost of simulating one second of an open-loop MMC at each tool's own accuracy. For
``MMC.py`` the error of each run is measured against a solve of its own equations at
rtol = 1e-10 (largest deviation over the last 0.1 s, in pu of its own bases ``Ibase`` and
``vdc``); mmcsim's accuracy against ``solve_ivp`` is in ``docs/validation.md``.

Usage::

    PYTHONPATH=src python benchmarks/bench_mooc.py --mooc path/to/MMC.py [--rounds 3]
        [--rtol 1e-6] [--output benchmarks/results/mooc.json]
"""

from __future__ import annotations

import argparse
import ast
import json
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_engine import grid_table, source_revision, trim_openloop  # noqa: E402

from mmcsim._machine import machine_info  # noqa: E402
from mmcsim.control.interface import openloop_controller  # noqa: E402
from mmcsim.control.openloop import openloop_params  # noqa: E402
from mmcsim.plant.params import MMCParams  # noqa: E402
from mmcsim.sim.engine import SimConfig, run_engine  # noqa: E402

RESULTS = HERE / "results" / "mooc.json"
T_END = 1.1      # the span MMC.py simulates
N_EVAL = 20000   # its output points


def load_mooc(path: Path) -> dict:
    """The namespace of ``MMC.py`` after its definitions, without running its solve or plots.

    Executes the file's top-level statements up to (not including) the first one that calls
    ``solve_ivp``.
    """
    src = path.read_text()
    tree = ast.parse(src, filename=str(path))
    head = []
    for stmt in tree.body:
        calls = [n for n in ast.walk(stmt) if isinstance(n, ast.Call)
                 and getattr(n.func, "id", getattr(n.func, "attr", "")) == "solve_ivp"]
        if calls:
            break
        head.append(stmt)
    else:
        raise SystemExit(f"{path}: no solve_ivp call found; is this the MOOC's MMC.py?")
    ns: dict = {"__name__": "mooc_mmc", "__file__": str(path)}
    exec(compile(ast.Module(head, type_ignores=[]), str(path), "exec"), ns)
    missing = [k for k in ("dxdt", "x0", "N", "Carm", "Rarm", "Larm", "Rf", "Lf", "f", "vdc",
                           "Vm", "Sbase", "Ibase") if k not in ns]
    if missing:
        raise SystemExit(f"{path}: {', '.join(missing)} not defined before its solve_ivp call")
    return ns


def mooc_params(ns: dict) -> MMCParams:
    """mmcsim's parameters of the circuit of ``MMC.py`` (its ``Carm`` is the arm's capacitance)."""
    U_n = ns["Vm"] * math.sqrt(3.0 / 2.0)       # Vm: peak phase voltage -> line-to-line RMS
    Z_base = U_n**2 / ns["Sbase"]
    w = 2.0 * math.pi * ns["f"]
    return MMCParams(S_n=ns["Sbase"], U_n=U_n, f_n=ns["f"], U_dc=ns["vdc"],
                     z_s_pu=complex(ns["Rf"], w * ns["Lf"]) / Z_base,
                     z_arm_pu=complex(ns["Rarm"], w * ns["Larm"]) / Z_base,
                     N=int(ns["N"]), C_SM=ns["Carm"] * ns["N"])


def mooc_error(sol, ref, ns: dict) -> float:
    """Largest deviation from the reference over the last 0.1 s, in pu (Ibase, vdc)."""
    keep = sol.t >= T_END - 0.1
    scale = np.array([ns["Ibase"]] * 6 + [ns["vdc"]] * 6)[:, None]
    return float(np.max(np.abs(sol.y[:, keep] - ref.y[:, keep]) / scale))


def main(argv=None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mooc", type=Path, required=True, help="path of the MOOC's MMC.py")
    ap.add_argument("--rounds", type=int, default=3, help="alternated rounds (best is kept)")
    ap.add_argument("--rtol", type=float, default=1e-6, help="tolerance of the tight MMC.py run")
    ap.add_argument("--output", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    if not args.mooc.is_file():
        ap.error(f"--mooc {args.mooc}: no such file")
    if args.rounds < 1:
        ap.error("--rounds must be at least 1")
    os.environ.setdefault("MPLBACKEND", "Agg")   # MMC.py imports pylab
    ns = load_mooc(args.mooc)
    dxdt, x0 = ns["dxdt"], ns["x0"]
    t_eval = np.linspace(0.0, T_END, N_EVAL)
    atol = np.array([1.0] * 6 + [1.0] * 6)
    ref = solve_ivp(dxdt, (0.0, T_END), x0, t_eval=t_eval, rtol=1e-10, atol=1e-4 * atol)

    p = mooc_params(ns)
    base = SimConfig(t_end=T_END, rec_dt=60e-6)
    trims = {m: trim_openloop(p, replace(base, model=m)) for m in ("averaged", "submodule")}

    def mmcsim_run(model):
        A, Ud, _ = trims[model]
        out = run_engine(p, replace(base, model=model), grid_table(p),
                         openloop_controller(openloop_params(p.omega, A, Ud)),
                         raise_on_bound=False)
        return out.wall_time, {"status": out.status_text, "simulated_s": out.stop_time,
                               "steps": int(round(out.stop_time / base.dt))}

    def mooc_run(**kw):
        t0 = time.perf_counter()
        sol = solve_ivp(dxdt, (0.0, T_END), x0, t_eval=t_eval, **kw)
        wall = time.perf_counter() - t0
        return wall, {"status": int(sol.status), "simulated_s": float(sol.t[-1]),
                      "rhs_evaluations": int(sol.nfev), "error_pu": mooc_error(sol, ref, ns)}

    cases = {
        "MMC.py as published (RK45, rtol 1e-3)": lambda: mooc_run(),
        f"MMC.py, rtol {args.rtol:g}": lambda: mooc_run(rtol=args.rtol, atol=atol),
        "MMC.py, max_step 20 us": lambda: mooc_run(max_step=base.dt),
        "mmcsim arm-averaged open loop": lambda: mmcsim_run("averaged"),
        f"mmcsim per submodule open loop, N = {p.N}": lambda: mmcsim_run("submodule"),
    }
    mmcsim_run("averaged")   # compile or load the cache outside the timing
    mmcsim_run("submodule")
    walls: dict = {k: [] for k in cases}
    info: dict = {}
    load_before = os.getloadavg()
    for _ in range(args.rounds):
        for name, run in cases.items():
            w, info[name] = run()
            walls[name].append(w)
    load_after = os.getloadavg()
    rows = []
    for name in cases:
        best = min(walls[name])
        rows.append({"case": name, "wall_s": best, "wall_s_median": float(np.median(walls[name])),
                     "realtime_factor": T_END / best, **info[name]})
    import mmcsim

    result = {"machine": machine_info(), "source": {"revision": source_revision(),
                                                    "mmcsim": mmcsim.__file__},
              "mooc_file": str(args.mooc.resolve()), "t_end": T_END, "rounds": args.rounds,
              "loadavg_before": list(load_before), "loadavg_after": list(load_after),
              "params": {"N": p.N, "C_SM": p.C_SM, "U_n": p.U_n, "U_dc": p.U_dc,
                         "z_s_pu": [p.z_s_pu.real, p.z_s_pu.imag],
                         "z_arm_pu": [p.z_arm_pu.real, p.z_arm_pu.imag]},
              "rows": rows}
    m = result["machine"]
    print(f"machine: {m['cpu_model']}, nproc {m['nproc']}; {args.rounds} rounds alternated, "
          f"load {load_before[0]:.2f} -> {load_after[0]:.2f}")
    print(f"{'case':45s} {'wall s':>8s} {'median':>8s} {'x real':>7s} {'RHS evals':>9s} "
          f"{'error pu':>9s}")
    for r in rows:
        ev = r.get("rhs_evaluations", "")
        err = f"{r['error_pu']:.1e}" if "error_pu" in r else ""
        print(f"{r['case']:45s} {r['wall_s']:8.3f} {r['wall_s_median']:8.3f} "
              f"{r['realtime_factor']:7.1f} {ev!s:>9s} {err:>9s}")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2, default=float) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Speed benchmark of the compiled engine.

Runs 7 simulated seconds at the paper's ratings (Table II, N = 433, dt = 20 us, T_s = 100 us,
one-sample delay) for the arm-averaged and the per-submodule model and reports wall time,
simulated seconds per wall second (``realtime_factor``), plant steps per second, compile time
(cold compile and cached load, each first call vs. second call, in fresh processes) and peak
memory; then the per-submodule cost against N. Prints a table and writes JSON
(``benchmarks/results/engine.json``).

Every timed run stores the load average before and after it (the machine is shared); the
source revision of the benchmarked mmcsim goes with the results. Instruction counts, which
do not depend on the load, come from ``benchmarks/icount.py``.

Usage::

    PYTHONPATH=src python benchmarks/bench_engine.py [--controller paper|openloop]
        [--t-end 7] [--sweep-t-end 1] [--sweep-n 50 100 200 433 1000] [--no-compile]
        [--output results/engine.json] [--label TEXT] [--methods 4 5]

``--controller paper`` (default): the closed-loop controller of the paper
(``mmcsim.control.controller``, default ``ControlConfig``: Method 4), built exactly as
:func:`mmcsim.sim.simulate.simulate` builds it and run through
:func:`mmcsim.sim.engine.run_engine` from the steady state of the rated point, recording all
controller signals.

``--controller openloop``: the references of the phasor steady state have no energy or
circulating-current control, so the small O(dt) biases of the sampled modulator
(``docs/validation.md``, check 4) would charge the arms until the solver guard stops the run
after about 0.8 s. The benchmark
therefore trims the open loop before timing: the U_diff phasor is advanced by the
modulator's delay w (dt/2 + T_s/2 + delay T_s) and then, with a few 0.3 s runs (chord
iteration), the DC part A and the phase are corrected so that the mean DC circulating
current equals I_dc and the stored energy does not drift. This changes only two numbers of
the reference, not the cost of a step.

``--methods 4 5`` (default) also times the closed loop with each listed reference method in the
same process, on the rated point (averaged and per-submodule, ``--t-end``) and through the
internal singular sag D (averaged, short timing: fault 0.5-2.0 s, run to 3 s, recorded every
1 ms, through :meth:`mmcsim.studies.scenario.Scenario.run`, wall time of the compiled loop), and
reports each method's cost per controller sample relative to the first (the target:
Method 5 at most 1 us more than Method 4). ``--methods`` with no value skips it.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np

from mmcsim._machine import machine_info
from mmcsim.control.interface import Controller, openloop_controller
from mmcsim.control.openloop import openloop_params
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.plant.steady import steady_state
from mmcsim.sim.engine import SimConfig, run_engine

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "engine.json"


def source_revision() -> str:
    """The git commit of the benchmarked mmcsim (``+dirty`` with uncommitted changes)."""
    import mmcsim

    pkg = Path(mmcsim.__file__).parent
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True, cwd=pkg).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "."], capture_output=True,
                               text=True, check=True, cwd=pkg).stdout.strip()
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"



def grid_table(p: MMCParams) -> np.ndarray:
    """Balanced rated grid, one segment."""
    return np.array([[0.0, p.U_base, 0.0, 0.0, 0.0, 0.0, 0.0]])


def paper_controller(p: MMCParams, cfg: SimConfig, **control) -> Controller:
    """Closed-loop controller of the paper, built as ``simulate`` does.

    Returns
    -------
    Controller
        Default ``ControlConfig`` (Method 4) unless ``control`` overrides fields; balanced
        grid, steady-state start at the rated point.
    """
    from mmcsim.control.controller import ControlConfig
    from mmcsim.control.interface import paper_controller as make

    cc = ControlConfig(T_s=cfg.T_s, **control)
    op = OperatingPoint()
    return make(p, op, cc, steady_state(p, op), None, cfg.delay_samples)


def _openloop_run(p, cfg, A, U_diff, t_end=None):
    c = cfg if t_end is None else replace(cfg, t_end=t_end)
    return run_engine(p, c, grid_table(p), openloop_controller(openloop_params(p.omega, A, U_diff)),
                      raise_on_bound=False)


def _drift(p, cfg, ss, A, phi, t_trim):
    """Mean DC-current error (relative) and stored-energy slope (W) over the last half."""
    out = _openloop_run(p, cfg, A, ss.U_diff * np.exp(1j * phi), t_end=t_trim)
    rec = out.rec
    half = rec.shape[0] // 2
    ia = rec["i_arm"][half:]
    ic = 0.5 * (ia[:, :3] + ia[:, 3:]).mean()
    slope = np.polyfit(rec["t"][half:], rec["E_arm"][half:].sum(axis=1), 1)[0]
    return np.array([ic / ss.I_dc - 1.0, slope / p.S_n])


def trim_openloop(p: MMCParams, cfg: SimConfig, iters: int = 3, t_trim: float = 0.3):
    """Trim the open-loop references so that the run neither drifts nor charges the arms.

    A chord (fixed-Jacobian Newton) iteration on the DC part A and the phase advance of
    U_diff, zeroing the mean DC circulating-current error and the slope of the stored energy
    over the second half of short runs; the Jacobian comes from finite differences.

    Parameters
    ----------
    p : MMCParams
        Plant.
    cfg : SimConfig
        Engine settings of the timed run.
    iters : int
        Number of chord iterations.
    t_trim : float
        Length of each trim run in s.

    Returns
    -------
    A, U_diff : float, complex
        Trimmed DC part and differential voltage phasor.
    info : dict
        Residual DC-current error (relative) and energy slope (W) of the last trim run.
    """
    ss = steady_state(p, OperatingPoint())
    x = np.array([ss.A, p.omega * (0.5 * cfg.dt + 0.5 * cfg.T_s
                                   + cfg.delay_samples * cfg.T_s)])
    h = np.array([20.0, 2e-3])
    # the Jacobian from the arm-averaged model (smooth); the NLC quantisation of the
    # per-submodule model makes its finite differences unreliable
    avg = replace(cfg, model="averaged")
    f = _drift(p, avg, ss, x[0], x[1], t_trim)
    J = np.empty((2, 2))
    for j in range(2):
        xj = x.copy()
        xj[j] += h[j]
        J[:, j] = (_drift(p, avg, ss, xj[0], xj[1], t_trim) - f) / h[j]
    if cfg.model != "averaged":
        for _ in range(iters):  # converge on the averaged model first
            x = x - np.linalg.solve(J, f)
            f = _drift(p, avg, ss, x[0], x[1], t_trim)
        f = _drift(p, cfg, ss, x[0], x[1], t_trim)
    for _ in range(iters):
        x = x - np.linalg.solve(J, f)
        f = _drift(p, cfg, ss, x[0], x[1], t_trim)
    info = {"A_shift_V": float(x[0] - ss.A), "phase_advance_rad": float(x[1]),
            "i_dc_error": float(f[0]), "energy_slope_W": float(f[1] * p.S_n)}
    return float(x[0]), ss.U_diff * np.exp(1j * x[1]), info


REPEATS = 5


def timed_run(p: MMCParams, cfg: SimConfig, controller: str, **control) -> dict:
    """Time one run (kernels already compiled) and measure its peak memory."""
    if controller == "paper":
        def make():
            return paper_controller(p, cfg, **control)
        trim = {}
    else:
        A, Ud, trim = trim_openloop(p, cfg)

        def make():
            return openloop_controller(openloop_params(p.omega, A, Ud))
    # timed without tracemalloc: numba's runtime allocates through the raw Python allocator,
    # which tracemalloc hooks, so the closed loop's small per-call arrays would be traced and
    # the run would be about 3x slower; the memory is measured in a second, untimed run
    # best of REPEATS runs: the shared virtual machine's timing noise is one-sided (other
    # tenants only ever slow a run down), so the minimum estimates the code's cost; the
    # median is reported beside it
    walls = []
    load_before = os.getloadavg()
    for _ in range(REPEATS):
        ctrl = make()
        t0 = time.perf_counter()
        out = run_engine(p, cfg, grid_table(p), ctrl, raise_on_bound=False)
        wall_total = time.perf_counter() - t0
        walls.append(out.wall_time)
    wall = min(walls)
    load_after = os.getloadavg()
    tracemalloc.start()
    run_engine(p, cfg, grid_table(p), make(), raise_on_bound=False)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    n_steps = int(round(out.stop_time / cfg.dt))
    Et = out.rec["E_arm"].sum(axis=1)
    return {
        "model": cfg.model,
        "N": p.N,
        "t_end": cfg.t_end,
        "simulated_s": out.stop_time,
        "status": out.status_text,
        "wall_s": wall,
        "wall_s_median": float(np.median(walls)),
        "repeats": REPEATS,
        "wall_s_incl_python": wall_total,
        "realtime_factor": out.stop_time / wall,
        "realtime_factor_median": out.stop_time / float(np.median(walls)),
        "steps_per_s": n_steps / wall,
        "us_per_step": 1e6 * wall / n_steps,
        "peak_traced_MB": peak / 2**20,
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "record_MB": out.rec.nbytes / 2**20,
        "E_t_end_over_start": float(Et[-1] / Et[0]) if Et.size else float("nan"),
        "trim": trim,
        "loadavg_before": list(load_before),
        "loadavg_after": list(load_after),
    }


def _scenario_run(name: str, method: int) -> dict:
    """Best of REPEATS runs of a paper scenario (averaged, short timing) with ``method``."""
    from mmcsim.studies.paper import paper_scenario

    sc = paper_scenario(name, method, "averaged", rec_dt=1e-3)
    walls, ds = [], None
    for _ in range(REPEATS):
        ds = sc.run().to_xarray()
        walls.append(float(ds.attrs["wall_time_s"]))
    t_sim = float(ds.attrs["stop_time_s"])
    n_steps = int(round(t_sim / sc.sim.dt))
    return {"model": "averaged", "N": sc.params.N, "simulated_s": t_sim,
            "status": str(ds.attrs["status"]), "wall_s": min(walls),
            "wall_s_median": float(np.median(walls)), "repeats": REPEATS,
            "realtime_factor": t_sim / min(walls), "us_per_step": 1e6 * min(walls) / n_steps}


def method_costs(p: MMCParams, base: SimConfig, methods: list[int]) -> dict:
    """Each method's closed-loop cost on the rated point and through internal singular D."""
    ctrl_every = int(round(base.T_s / base.dt))
    out: dict = {}
    cases = {"rated averaged": lambda m: timed_run(p, replace(base, model="averaged"), "paper",
                                                   method=m),
             "rated submodule": lambda m: timed_run(p, replace(base, model="submodule"),
                                                    "paper", method=m),
             "internal_D averaged": lambda m: _scenario_run("internal_D", m)}
    for case, run in cases.items():
        per = {str(m): run(m) for m in methods}
        ref = per[str(methods[0])]
        for r in per.values():
            r["us_per_sample_vs_first"] = ctrl_every * (r["us_per_step"] - ref["us_per_step"])
        out[case] = per
    return out


def compile_probe(model: str, controller: str = "paper") -> None:
    """Child process: time the first and the second call of a short run, print JSON."""
    p = MMCParams()
    ss = steady_state(p, OperatingPoint())
    cfg = SimConfig(model=model, t_end=0.01)
    res = {}
    for label in ("first_call_s", "second_call_s"):
        t0 = time.perf_counter()
        if controller == "paper":
            run_engine(p, cfg, grid_table(p), paper_controller(p, cfg))
        else:
            run_engine(p, cfg, grid_table(p),
                       openloop_controller(openloop_params(p.omega, ss.A, ss.U_diff)))
        res[label] = time.perf_counter() - t0
    print(json.dumps(res))


def measure_compile(model: str, controller: str = "paper") -> dict:
    """Cold compile (empty NUMBA_CACHE_DIR) and cached load, each in a fresh process.

    Both use the same temporary cache folder: the second process loads what the first
    compiled (numba's default folder in the source tree would make the first model's
    "cached" figure a second cold compile).
    """
    res = {}
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        for label in ("cold", "cached"):
            e = dict(env)
            e["NUMBA_CACHE_DIR"] = tmp
            out = subprocess.run([sys.executable, __file__, "--_compile-probe", model,
                                  "--controller", controller],
                                 capture_output=True, text=True, env=e, check=True)
            res[label] = json.loads(out.stdout.strip().splitlines()[-1])
    return res


def main(argv=None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--controller", choices=("openloop", "paper"), default="paper")
    ap.add_argument("--t-end", type=float, default=7.0, help="simulated s per model")
    ap.add_argument("--sweep-t-end", type=float, default=1.0,
                    help="simulated s per N of the per-submodule sweep")
    ap.add_argument("--sweep-n", type=int, nargs="*", default=[50, 100, 200, 433, 1000])
    ap.add_argument("--no-compile", action="store_true", help="skip the compile-time probes")
    ap.add_argument("--output", type=Path, default=RESULTS)
    ap.add_argument("--label", default="", help="free text stored with the results")
    ap.add_argument("--methods", type=int, nargs="*", default=[4, 5],
                    help="reference methods timed against each other (first = reference)")
    ap.add_argument("--_compile-probe", dest="probe", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.probe:
        compile_probe(args.probe, args.controller)
        return 0

    p = MMCParams()
    base = SimConfig(t_end=args.t_end)

    import mmcsim

    result = {"machine": machine_info(), "controller": args.controller,
              "source": {"revision": source_revision(), "mmcsim": mmcsim.__file__,
                         "label": args.label},
              "config": {"dt": base.dt, "T_s": base.T_s, "rec_dt": base.rec_dt,
                         "delay_samples": base.delay_samples, "balancing": "every T_s",
                         "sorting": True},
              "compile": {}, "models": {}, "submodule_vs_N": []}
    if not args.no_compile:
        for model in ("averaged", "submodule"):
            result["compile"][model] = measure_compile(model, args.controller)
    # warm up in this process (loads the cache)
    for model in ("averaged", "submodule"):
        warm = replace(base, model=model, t_end=0.001)
        if args.controller == "paper":
            run_engine(p, warm, grid_table(p), paper_controller(p, warm))
        else:
            _openloop_run(p, warm, steady_state(p, OperatingPoint()).A,
                          steady_state(p, OperatingPoint()).U_diff)
    for model in ("averaged", "submodule"):
        result["models"][model] = timed_run(p, replace(base, model=model), args.controller)
    result["methods"] = method_costs(p, base, args.methods) if args.methods else {}
    for n in args.sweep_n:
        pn = MMCParams(N=n)
        r = timed_run(pn, replace(base, model="submodule", t_end=args.sweep_t_end),
                      args.controller)
        result["submodule_vs_N"].append(r)

    print(f"machine: {result['machine']['cpu_model']}, nproc {result['machine']['nproc']}, "
          f"numba {result['machine']['numba']}; controller {args.controller}")
    for model, c in result["compile"].items():
        print(f"compile {model:9s}: cold first {c['cold']['first_call_s']:.2f} s, second "
              f"{c['cold']['second_call_s']:.3f} s; cached first "
              f"{c['cached']['first_call_s']:.2f} s, second {c['cached']['second_call_s']:.3f} s")
    print(f"source {result['source']['revision']} ({result['source']['mmcsim']})")
    hdr = (f"{'model':9s} {'N':>5s} {'sim s':>6s} {'wall s':>7s} {'x real':>7s} {'median':>7s} "
           f"{'steps/s':>9s} {'us/step':>8s} {'peakMB':>7s} {'rssMB':>7s} {'E_end/E0':>8s} "
           f"{'load':>5s} status")
    print(hdr)
    rows = list(result["models"].values()) + result["submodule_vs_N"]
    for r in rows:
        print(f"{r['model']:9s} {r['N']:5d} {r['simulated_s']:6.2f} {r['wall_s']:7.3f} "
              f"{r['realtime_factor']:7.2f} {r['realtime_factor_median']:7.2f} "
              f"{r['steps_per_s']:9.0f} {r['us_per_step']:8.3f} "
              f"{r['peak_traced_MB']:7.1f} {r['peak_rss_MB']:7.0f} "
              f"{r['E_t_end_over_start']:8.3f} {r['loadavg_before'][0]:5.2f} {r['status']}")
    for case, per in result["methods"].items():
        for m, r in per.items():
            line = (f"method {m} {case:20s}: {r['us_per_step']:.3f} us/step, "
                    f"{r['realtime_factor']:.1f}x ({r['status']})")
            if m != str(args.methods[0]):
                line += (f"; per controller sample {r['us_per_sample_vs_first']:+.3f} us "
                         f"against Method {args.methods[0]}")
            print(line)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2, default=float) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Instruction counts of the compiled engine under callgrind (repeatable whatever the load).

Wall-clock timings on the shared 2-core machine vary by up to 1.5x with the other tenants'
load; the number of instructions a run executes does not. This script counts them with
``valgrind --tool=callgrind`` and callgrind's client requests (a tiny C helper compiled on the
fly with ``gcc`` against ``valgrind/callgrind.h``): collection is off at start and switched on
only around the measured call, so the import, the numba cache load and the set-up of the run
are not counted.

Usage (re-executes itself under valgrind)::

    PYTHONPATH=src python benchmarks/icount.py loop --model averaged --t-end 0.05
    PYTHONPATH=src python benchmarks/icount.py loop --model submodule --n 50 433 1000
    PYTHONPATH=src python benchmarks/icount.py blocks          # averaged closed loop, per block
    PYTHONPATH=src python benchmarks/icount.py refcalc         # reference library, per point
    PYTHONPATH=src python benchmarks/icount.py methods         # Methods 5 and 6, per update

``loop`` counts the compiled loop (``run_loop``) of a closed-loop run (``--controller paper``,
default) or of the open loop with the steady-state references (``--controller openloop``) and
reports instructions per plant step. The first ``--warm`` seconds are run uncounted first (the
start is not typical: the per-submodule arms all start at the same voltage).

``refcalc`` counts the vectorised reference kernels of Methods 0-5 on ``--points`` of the
typical operating points of ``bench_refcalc.py`` (the same generator), per point.

``methods`` counts the interface kernels of Methods 5 and 6 per update on the same points as
records (``bench_refcalc.interface_records``: every third request 30x larger), each update
from the allocation of an uncounted first pass.

``blocks`` measures the averaged closed loop block by block (``docs/benchmarks.md``): each block
of the loop and of the controller is called ``--calls`` times from a compiled driver on the
state of a real run, and its count per call is reported beside the count of the whole loop
per controller period.
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import json
import math
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

_C = r"""
#include <valgrind/callgrind.h>
void cg_toggle(void){ CALLGRIND_TOGGLE_COLLECT; }
void cg_dump(const char *s){ CALLGRIND_DUMP_STATS_AT(s); }
void cg_zero(void){ CALLGRIND_ZERO_STATS; }
int cg_running(void){ return RUNNING_ON_VALGRIND; }
"""


def helper_library(folder: Path) -> Path:
    """Compile the client-request helper (gcc, valgrind headers) into ``folder``."""
    src = folder / "cgreq.c"
    lib = folder / "libcgreq.so"
    src.write_text(_C)
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    return lib


class Counter:
    """Client requests of callgrind: count the instructions of a segment of this process."""

    def __init__(self, lib: Path):
        self.lib = ctypes.CDLL(str(lib))
        self.lib.cg_dump.argtypes = [ctypes.c_char_p]
        self.labels: list[str] = []

    def measure(self, label: str, fn, *args):
        """Run ``fn(*args)`` with collection on; the count goes to a dump named ``label``."""
        self.lib.cg_zero()
        self.lib.cg_toggle()
        out = fn(*args)
        self.lib.cg_toggle()
        self.lib.cg_dump(label.encode())
        self.labels.append(label)
        return out


class WallCounter:
    """The same segments timed natively (best of ``repeats`` runs, wall clock), for
    ``--wall``: what the instruction counts miss (mispredicted branches, latency chains,
    locked instructions) shows here, with the machine's noise."""

    def __init__(self, repeats: int = 7):
        self.repeats = repeats
        self.times: dict[str, float] = {}

    def measure(self, label: str, fn, *args):
        import time

        best = math.inf
        out = None
        for _ in range(self.repeats):
            t0 = time.perf_counter()
            out = fn(*args)
            best = min(best, time.perf_counter() - t0)
        self.times[label] = best
        return out


def read_dumps(prefix: str) -> dict[str, dict[str, int]]:
    """Event counts (Ir; with --branch-sim also Bc, Bcm, Bi, Bim) of every dump of a callgrind
    run, by its client-request label."""
    res = {}
    for f in sorted(glob.glob(prefix + "*")):
        text = Path(f).read_text(errors="replace")
        m = re.search(r"^desc: Trigger: Client Request: (.*)$", text, re.M)
        ev = re.search(r"^events: (.*)$", text, re.M)
        s = re.search(r"^(?:summary|totals): ([\d ]+)$", text, re.M)
        if m and s and ev:
            res[m.group(1).strip()] = dict(zip(ev.group(1).split(),
                                               (int(v) for v in s.group(1).split()),
                                               strict=False))
    return res


#: valgrind 3.19 shows the guest a Haswell CPU (AVX2, no AVX-512), and numba keys its cache on
#: the CPU name and features: the counted code is compiled for that target, natively and into
#: a cache folder of its own, before the count (otherwise numba would recompile every kernel
#: under valgrind, which takes tens of minutes).
CPU_NAME = "haswell"
CPU_FEATURES = ("+64bit,+aes,+avx,+avx2,+bmi,+bmi2,+cmov,+crc32,+cx16,+cx8,+f16c,+fma,+fxsr,"
                "+invpcid,+lzcnt,+mmx,+movbe,+pclmul,+popcnt,+rdrnd,+rdseed,+sahf,+sse,+sse2,"
                "+sse3,+sse4.1,+sse4.2,+ssse3,+xsave")


def _drop_stale_drivers(cache: Path) -> None:
    """The drivers of ``icount_blocks`` inline mmcsim's kernels, but numba keys their cache on
    their own file only: drop their cache when mmcsim's compiled sources change (the package
    guards its own functions, :mod:`mmcsim._jitcache`)."""
    from mmcsim._jitcache import source_fingerprint

    fp = source_fingerprint() + str((HERE / "icount_blocks.py").stat().st_mtime)
    stamp = cache / "icount-drivers.stamp"
    try:
        if stamp.read_text() == fp:
            return
    except OSError:
        pass
    for f in cache.rglob("icount_blocks*"):
        f.unlink()
    cache.mkdir(parents=True, exist_ok=True)
    stamp.write_text(fp)


def under_valgrind(argv: list[str], script: str | None = None,
                   branch_sim: bool = False) -> dict[str, dict[str, int]]:
    """Re-run this script under callgrind with ``argv`` and return the labelled counts.

    The same program runs natively first (it compiles the kernels for the pinned target if
    its cache is stale; the client requests are no-ops outside valgrind)."""
    with tempfile.TemporaryDirectory() as tmp:
        lib = helper_library(Path(tmp))
        prefix = str(Path(tmp) / "cg.out")
        cache = os.environ.get("ICOUNT_CACHE_DIR", str(HERE.parent / ".numba_cache_icount"))
        env = dict(os.environ, ICOUNT_LIB=str(lib), NUMBA_CPU_NAME=CPU_NAME,
                   NUMBA_CPU_FEATURES=CPU_FEATURES, NUMBA_CACHE_DIR=cache)
        script = script or __file__
        _drop_stale_drivers(Path(cache))
        subprocess.run([sys.executable, script, *argv], env=env, check=True,
                       stdout=subprocess.DEVNULL)
        cmd = ["valgrind", "--tool=callgrind", "--collect-atstart=no",
               f"--callgrind-out-file={prefix}", "--dump-instr=no",
               *(["--branch-sim=yes"] if branch_sim else []), sys.executable, script, *argv]
        r = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if r.returncode != 0:
            sys.stderr.write(r.stdout + r.stderr)
            raise SystemExit(r.returncode)
        sys.stderr.write(r.stdout)
        return read_dumps(prefix)


# ------------------------------------------------------------------------------------------
# the measured programs (run inside valgrind)
# ------------------------------------------------------------------------------------------
def prog_loop(args) -> None:
    from icount_setup import loop_setup, loop_state

    from mmcsim.sim.kernel import run_loop

    cnt = Counter(Path(os.environ["ICOUNT_LIB"]))
    for n in args.n:
        p, cfg, sched, ctrl, _ = loop_setup(args.model, n, args.warm + args.t_end, args.controller,
                                        method=args.method)
        plant, lc, rec, ls, n_steps = loop_state(p, cfg, sched, ctrl)
        warm = int(round(args.warm / cfg.dt))
        run_loop(lc, plant, ctrl, sched, rec, ls, warm)
        cnt.measure(f"loop {args.model} N={n} method={args.method} steps={n_steps - warm}",
                    run_loop, lc, plant,
                    ctrl, sched, rec, ls, n_steps)
        assert int(ls["code"]) == 0 and int(ls["step"]) == n_steps, ls["code"]


def prog_refcalc(args) -> None:
    import numpy as np

    sys.path.insert(0, str(HERE))
    from bench_refcalc import method5_args, operating_points

    from mmcsim.refcalc.method5 import OUT5_SIZE, method5_loop
    from mmcsim.refcalc.vertical import OUT_SIZE, ac_additive_reference_loop

    cnt = Counter(Path(os.environ["ICOUNT_LIB"]))
    n = args.points
    pts = operating_points(n)
    out = np.empty((n, OUT_SIZE))
    out5 = np.empty((n, OUT5_SIZE))
    m5 = method5_args(pts)
    for m in args.methods:  # warm (compiled or loaded) outside the count
        if m == 5:
            method5_loop(*m5, out5)
            cnt.measure(f"refcalc method 5 calls={n}", method5_loop, *m5, out5)
        else:
            ac_additive_reference_loop(m, *pts, out)
            cnt.measure(f"refcalc method {m} calls={n}", ac_additive_reference_loop, m, *pts,
                        out)


def prog_methods(args) -> None:
    sys.path.insert(0, str(HERE))
    from bench_refcalc import _rows, interface_method, interface_records, operating_points

    cnt = Counter(Path(os.environ["ICOUNT_LIB"]))
    n = args.points
    rec = interface_records(operating_points(n), n)
    for m in (5, 6):
        kernel, par, state, inp, out = interface_method(m, rec)
        cnt.measure(f"method {m} interface calls={n}", _rows, kernel, inp, par, state, out)


def report(counts: dict[str, dict[str, int]]) -> dict:
    """Print the counts per plant step (label ``steps=n``) or per call (``calls=n``)."""
    out = {}
    for label, ev in counts.items():
        m = re.search(r"steps=(\d+)", label)
        calls = re.search(r"calls=(\d+)", label)
        div = int(m.group(1)) if m else int(calls.group(1)) if calls else 1
        unit = "per plant step" if m else "per call" if calls else "total"
        ir = ev["Ir"]
        extra = (f"  {ev['Bcm'] / div:9.1f} mispredicted branches"
                 if "Bcm" in ev else "")
        print(f"{label:60s} {ir:14d} Ir  {ir / div:12.1f} {unit}{extra}")
        out[label] = {"Ir": ir, "per": ir / div, "unit": unit, "events": ev}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    lp = sub.add_parser("loop")
    lp.add_argument("--model", default="averaged")
    lp.add_argument("--n", type=int, nargs="*", default=[433])
    lp.add_argument("--t-end", type=float, default=0.05)
    lp.add_argument("--warm", type=float, default=0.02)
    lp.add_argument("--controller", choices=("paper", "openloop"), default="paper")
    lp.add_argument("--method", default="4",
                    help="reference method of the paper controller (0-5 or an import path)")
    bp = sub.add_parser("blocks")
    bp.add_argument("--calls", type=int, default=2000)
    bp.add_argument("--t-end", type=float, default=0.05)
    bp.add_argument("--submodule", type=int, nargs="*", default=[433],
                    help="also count the per-submodule arm calls at these N")
    bp.add_argument("--wall", action="store_true",
                    help="time the blocks natively (best of 7) instead of counting")
    rp = sub.add_parser("refcalc")
    rp.add_argument("--points", type=int, default=20000)
    rp.add_argument("--methods", type=int, nargs="*", default=[0, 1, 2, 3, 4, 5])
    mp = sub.add_parser("methods")
    mp.add_argument("--points", type=int, default=3000)
    for p in (lp, bp, rp, mp):
        p.add_argument("--json", type=Path, default=None)
        p.add_argument("--branch-sim", action="store_true",
                       help="also simulate branch prediction (mispredicted branches)")
    args = ap.parse_args(argv)
    if getattr(args, "wall", False):  # natively, wall clock
        from icount_blocks import run_blocks

        wc = WallCounter()
        _drop_stale_drivers(Path(os.environ.get("NUMBA_CACHE_DIR", HERE.parent / ".numba_cache")))
        run_blocks(args, wc)
        out = {}
        for label, t in wc.times.items():
            m = re.search(r"(?:steps|calls)=(\d+)", label)
            per = t / int(m.group(1)) if m else t
            print(f"{label:60s} {1e9 * per:10.1f} ns per {'step' if 'steps=' in label else 'call'}")
            out[label] = {"wall_s": t, "ns_per": 1e9 * per}
        out["loadavg"] = os.getloadavg()
        print(f"load average {out['loadavg']}")
        if args.json:
            args.json.write_text(json.dumps(out, indent=2) + "\n")
        return 0
    if os.environ.get("ICOUNT_LIB"):  # inside valgrind
        {"loop": prog_loop, "blocks": prog_blocks, "refcalc": prog_refcalc,
         "methods": prog_methods}[args.cmd](args)
        return 0
    argv = sys.argv[1:] if argv is None else argv
    counts = under_valgrind([a for a in argv if a != "--branch-sim"],
                            branch_sim="--branch-sim" in argv)
    out = report(counts)
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


def prog_blocks(args) -> None:
    from icount_blocks import run_blocks

    run_blocks(args, Counter(Path(os.environ["ICOUNT_LIB"])))


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    sys.exit(main())

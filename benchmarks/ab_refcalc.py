"""A/B wall clock of the reference kernels of two source trees, alternated on the same host.

The shared host's speed drifts by more than a kernel change is worth, so two versions are
timed in alternating fresh processes (each with its own numba cache folder), several rounds,
and the best of each round is printed. Typical use: a git worktree of the previous commit
against the working tree::

    git worktree add /tmp/prev HEAD~1
    python benchmarks/ab_refcalc.py /tmp/prev/src src --methods 0 2 4 1 --rounds 4

Uses the typical operating points of ``bench_refcalc.py``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

_CHILD = r"""
import sys, time
sys.path.insert(0, {src!r}); sys.path.insert(0, {here!r})
import numpy as np
from mmcsim.refcalc.vertical import OUT_SIZE, ac_additive_reference_loop
from bench_refcalc import operating_points
pts = operating_points({points})
out = np.empty(({points}, OUT_SIZE))
res = []
for m in {methods}:
    ac_additive_reference_loop(m, *pts, out)
    best = 1e9
    for _ in range({repeat}):
        t = time.perf_counter()
        ac_additive_reference_loop(m, *pts, out)
        best = min(best, time.perf_counter() - t)
    res.append(f"M{{m}} {{best * 1e9 / {points}:.0f}}")
print(" ".join(res))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src_a", help="first source tree (the folder holding mmcsim/)")
    ap.add_argument("src_b", help="second source tree")
    ap.add_argument("--methods", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--points", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    caches = {s: tempfile.mkdtemp(prefix="ab_numba_") for s in (args.src_a, args.src_b)}
    for r in range(args.rounds):
        for src in (args.src_a, args.src_b):
            code = _CHILD.format(src=str(Path(src).resolve()), here=str(HERE),
                                 points=args.points, methods=list(args.methods),
                                 repeat=args.repeat)
            env = dict(os.environ, NUMBA_CACHE_DIR=caches[src], NUMBA_NUM_THREADS="1")
            line = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                                  capture_output=True, text=True).stdout.strip()
            print(f"round {r + 1}  {src}: {line} ns/point", flush=True)


if __name__ == "__main__":
    main()

"""A/B wall clock of the closed loop of two source trees, alternated on the same host.

The shared host's speed drifts by more than a kernel change is worth, so the two versions run
in alternating fresh processes (each with its own numba cache folder), several rounds; each
round prints the best and median of ``--repeat`` runs of each version. Typical use: a git
worktree of the previous commit against the working tree::

    git worktree add /tmp/prev HEAD~1
    python benchmarks/ab_engine.py /tmp/prev/src src --model submodule --n 433 --rounds 6

The case is ``bench_engine.py``'s: the paper's controller at the rated point, no fault.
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
from dataclasses import replace
from bench_engine import grid_table, paper_controller
from mmcsim.plant.params import MMCParams
from mmcsim.sim.engine import SimConfig, run_engine
p = MMCParams(N={n})
cfg = SimConfig(t_end={t_end}, model={model!r})
run_engine(p, replace(cfg, t_end=0.001), grid_table(p), paper_controller(p, cfg))
walls = []
for _ in range({repeat}):
    ctrl = paper_controller(p, cfg)
    t = time.perf_counter()
    r = run_engine(p, cfg, grid_table(p), ctrl)
    walls.append(time.perf_counter() - t)
steps = round({t_end} / cfg.dt)
walls.sort()
print(f"best {{walls[0] / steps * 1e6:.3f}} us/step ({{{t_end} / walls[0]:.2f}}x), "
      f"median {{walls[len(walls) // 2] / steps * 1e6:.3f}}")
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src_a", help="first source tree (the folder holding mmcsim/)")
    ap.add_argument("src_b", help="second source tree")
    ap.add_argument("--model", choices=("averaged", "submodule"), default="submodule")
    ap.add_argument("--n", type=int, default=433, help="submodules per arm")
    ap.add_argument("--t-end", type=float, default=1.0, help="simulated s per run")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    caches = {s: tempfile.mkdtemp(prefix="ab_numba_") for s in (args.src_a, args.src_b)}
    for r in range(args.rounds):
        for src in (args.src_a, args.src_b):
            code = _CHILD.format(src=str(Path(src).resolve()), here=str(HERE), n=args.n,
                                 t_end=args.t_end, model=args.model, repeat=args.repeat)
            env = dict(os.environ, NUMBA_CACHE_DIR=caches[src])
            line = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                                  capture_output=True, text=True).stdout.strip()
            print(f"round {r + 1}  {src}: {line}", flush=True)


if __name__ == "__main__":
    main()

"""Wall time of the averaged closed loop per plant step, for comparing builds and CPU targets.

``python benchmarks/bench_loop_target.py .`` times ``run_loop`` on the state ``icount.py``
counts (rated point, Method 4, N = 433, 1.5 s), best of 3 by process time. Run it with
``NUMBA_CPU_NAME``/``NUMBA_CPU_FEATURES`` (and a separate ``NUMBA_CACHE_DIR``) to time another
code-generation target, and with ``PYTHONPATH=<other tree>/src`` and that tree's folder as the
argument to time another version of the code.
"""

import sys
import time

sys.path.insert(0, sys.argv[1] + "/benchmarks")
try:
    from icount_setup import loop_setup as setup
    from icount_setup import loop_state as state
except ImportError:  # older trees keep them in icount.py
    from icount import _loop_state as state
    from icount import _setup as setup

from mmcsim.sim.kernel import run_loop

p, cfg, sched, ctrl, _ = setup("averaged", 433, 1.5, "paper")
plant, lc, rec, ls, n = state(p, cfg, sched, ctrl)
run_loop(lc, plant, ctrl, sched, rec, ls, 1000)
best = 1e9
for _ in range(3):
    plant, lc, rec, ls, n = state(p, cfg, sched, ctrl)
    t0 = time.process_time()
    run_loop(lc, plant, ctrl, sched, rec, ls, n)
    best = min(best, time.process_time() - t0)
print(f"{sys.argv[1]}: {best / n * 1e9:.0f} ns/step over {n} steps, code {int(ls['code'])}")

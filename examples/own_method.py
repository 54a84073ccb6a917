"""
Your own reference method beside the paper's
=============================================

A reference method is one numba function with the signature ``kernel(inp, par, state, out)``
(``docs/methods.md``): it receives what the controller knows at each reference update (the
sequence phasors, the energy loops' power requests, the DC additive currents, the limiter's
allowed current per phase, its previous output) and returns the AC additive current
references. ``examples/my_methods.py`` holds one: damped least squares on Method 4's voltage
model, over all four real unknowns. This runs it through the AC-grid singular sag C beside
the paper's Method 4, selected by its import path exactly as a built-in is selected by its
number, and compares the energies.

From the shell (in ``examples/``, or with ``PYTHONPATH=examples``)::

    mmcsim run ac_C --method my_methods:damped_ls
    mmcsim score my_methods:damped_ls            # the standard bench: cases, map, cost
    python examples/own_method.py --short        # this page (the tests and the docs build)

It writes ``own_method.png`` and ``own_method_metrics.csv`` into ``--out`` (default
``out/examples``).
"""

# %%
import argparse
import os
import sys
from pathlib import Path

import matplotlib.pyplot as plt

from mmcsim import plots
from mmcsim.io import write_metrics_csv
from mmcsim.results import Result
from mmcsim.studies import paper_scenario

ap = argparse.ArgumentParser(description="A method of one's own beside Method 4.")
ap.add_argument("--short", action="store_true", default=bool(os.environ.get("MMCSIM_SHORT")))
ap.add_argument("--out", default="out/examples")
args, _ = ap.parse_known_args()
out = Path(args.out)
# the module of the method must import: here it sits beside this script (sphinx-gallery runs
# the script in its own folder without ``__file__``)
here = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
sys.path.insert(0, str(here))

# %%
# The method, checked before any run
# ----------------------------------
# :func:`mmcsim.sim.check_method` compiles the kernel (or loads it from numba's cache) and
# calls it twice at the rated point, with numba's bounds checks and guard cells around its
# arrays: a kernel that does not compile, writes outside its state or returns a NaN is refused
# here, with its name, before any simulation.
from mmcsim.sim import check_method  # noqa: E402

m = check_method("my_methods:damped_ls")
print(f"{m.name}: state of {m.state_size} entries, sets {m.sets or 'nothing optional'}")

# %%
# Two runs
# --------
# The same scenario with Method 4 and with the new method; ``method`` takes a number, an
# import path, or the function object itself.
runs, rows = {}, []
for method in (4, "my_methods:damped_ls"):
    sc = paper_scenario("ac_C", method=method, model="averaged", rec_dt=5e-4)
    if args.short:
        sc = sc.with_(sim={"t_end": 1.0}, fault={"t_start": 0.1, "t_clear": 0.8})
    res = Result.run(sc)
    print(res.summary())
    runs[m.label if method != 4 else "Method 4"] = res
    rows.append({"scenario": sc.name, "method": method, **res.metrics()})
write_metrics_csv(rows, out / "own_method_metrics.csv")
for r in rows:
    print(f"{r['method']}: drift at clearance {r['drift_at_clear_rel']:.3f} E_arm,n, "
          f"peak |E_u->l| {r['peak_E_ul_rel']:.2f}, peak |E_a->b| {r['peak_E_ab_rel']:.2f}, "
          f"status {r['status']}")

# %%
# The figure
# ----------
# Vertical and horizontal energy imbalances and U_diff^0DC of both methods.
with plots.house_style():
    fig, axs = plt.subplots(3, 1, figsize=(9, 8), layout="constrained", sharex=True)
plots.plot_method_comparison(runs, ax=axs[0], quantity="vertical")
plots.plot_method_comparison(runs, ax=axs[1], quantity="horizontal")
plots.plot_method_comparison(runs, ax=axs[2], quantity="udiff0")
fig.suptitle("AC-grid singular sag C: Method 4 and damped least squares (my_methods.py)",
             fontsize=10)
out.mkdir(parents=True, exist_ok=True)
fig.savefig(out / "own_method.png", dpi=110)
print(f"wrote {out / 'own_method.png'} and {out / 'own_method_metrics.csv'}")

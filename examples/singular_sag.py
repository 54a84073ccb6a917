"""
Methods 0-5 through an AC-grid singular sag
===========================================

An AC-grid singular sag of type C (retained voltage V = 0, so that :math:`|U_g^+| =
|U_g^-|`) makes the matrix of Methods 0 and 1, which use the grid voltage, singular: they
cannot correct the vertical energy offset that the inception leaves and keep it through the
fault (drift), while Methods 2-5 bring it back. With the default AC additive current limiter
(the arms' headroom) the singular methods no longer trip the converter; with
``control.limiter = "fixed"`` (0.5 pu, the kind of limit of the paper) Methods 0 and 1 trip.
This runs all six methods through the same sag and compares their energies; it draws the
README figure.

From the shell::

    python examples/singular_sag.py            # 3 s runs (fault 0.5-2.0 s)
    python examples/singular_sag.py --short    # 0.3 s runs (the tests and the docs build)
    python examples/singular_sag.py --readme   # also writes docs/figures/readme.png

It writes ``singular_sag.png`` and ``singular_sag_metrics.csv`` into ``--out`` (default
``out/examples``).
"""

# %%
import argparse
import os
from pathlib import Path

import matplotlib.pyplot as plt

from mmcsim import plots
from mmcsim.io import write_metrics_csv
from mmcsim.results import Result
from mmcsim.studies import paper_scenario

ap = argparse.ArgumentParser(description="AC-grid singular sag C: Methods 0-5 side by side.")
ap.add_argument("--short", action="store_true", default=bool(os.environ.get("MMCSIM_SHORT")))
ap.add_argument("--out", default="out/examples")
ap.add_argument("--readme", action="store_true", help="also write docs/figures/readme.png")
args, _ = ap.parse_known_args()
out = Path(args.out)

# %%
# Six runs
# --------
# The built-in scenario ``ac_C`` with each method; the short form moves the fault to
# 0.1-0.2 s and stops at 0.3 s. Each run's metrics go into one table.
runs, rows = {}, []
for method in range(6):
    sc = paper_scenario("ac_C", method=method, model="averaged", rec_dt=5e-4)
    if args.short:
        sc = sc.with_(sim={"t_end": 0.3}, fault={"t_start": 0.1, "t_clear": 0.2})
    res = Result.run(sc)
    print(res.summary())
    runs[f"Method {method}"] = res
    rows.append({"scenario": sc.name, "method": method, **res.metrics()})
write_metrics_csv(rows, out / "singular_sag_metrics.csv")

# %%
# The figure
# ----------
# Left: grid voltage and current at the fault inception (Method 4). Right: the vertical and
# horizontal energy imbalances of the six methods (crosses: trips).
ref = runs["Method 4"]
t0, t1 = ref.fault_window
with plots.house_style():
    fig = plt.figure(figsize=(11, 6.2), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=(1, 1.35))
    ax_u = fig.add_subplot(gs[0, 0])
    ax_i = fig.add_subplot(gs[1, 0], sharex=ax_u)
    ax_v = fig.add_subplot(gs[0, 1])
    ax_h = fig.add_subplot(gs[1, 1], sharex=ax_v)
zoom = (t0 - 0.03, t0 + 0.08)
plots.plot_grid_voltage(ref, ax=ax_u, tlim=zoom)
plots.plot_grid_current(ref, ax=ax_i, tlim=zoom)
ax_u.set_title("Grid voltage, sag C", loc="left", fontsize=10, fontweight="bold")
ax_i.set_title("Grid current, Method 4", loc="left", fontsize=10, fontweight="bold")
plots.plot_method_comparison(runs, ax=ax_v, quantity="vertical")
plots.plot_method_comparison(runs, ax=ax_h, quantity="horizontal")
fig.suptitle("mmcsim: energy balancing of an MMC through an AC-grid singular sag "
             "(1000 MVA, 640 kV, arm-averaged model)", fontsize=11, fontweight="bold",
             x=0.01, ha="left")

# %%
# Save
# ----
if args.readme:
    fig.savefig("docs/figures/readme.png", dpi=130)
    print("wrote docs/figures/readme.png")
plots.save_figure(fig, out / "singular_sag.png")
print("wrote singular_sag.png and singular_sag_metrics.csv")

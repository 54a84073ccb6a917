"""
Method 5 against Method 4 through an internal singular sag
==========================================================

In the internal singular sag D the paper's Method 4 rides through, but with the arm-headroom
limiter it cannot bring back the vertical energy offset that the inception leaves: the
direction that would correct it is a weak one of its matrix, which the damped limiter does not
use. Method 5 (not from the paper) allocates the vertical power over I_sum+, I_sum- and
U_diff^0DC at once, within the same per-phase limits, and brings the offset back. This runs
both through the same sag and compares their energies and U_diff^0DC
(``docs/theory.md`` section 12, ``docs/reproduction.md``). The last panel shows U_diff^0DC,
which Method 5 uses where the AC currents have little authority; its allocation carries a
proximal term (``docs/theory.md`` section 12.7), so U_diff^0DC moves smoothly even while the
currents are at their limits (with ``control.method5_rho = 0`` it jumps between its bounds from
one sample to the next, section 12.6).

From the shell::

    python examples/method5_internal_sag.py            # 3 s runs (fault 0.5-2.0 s)
    python examples/method5_internal_sag.py --short    # 1 s runs (the tests and the docs build)

It writes ``method5_internal_sag.png`` and ``method5_internal_sag_metrics.csv`` into ``--out``
(default ``out/examples``).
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

ap = argparse.ArgumentParser(description="Method 5 against Method 4 in internal singular sag D.")
ap.add_argument("--short", action="store_true", default=bool(os.environ.get("MMCSIM_SHORT")))
ap.add_argument("--out", default="out/examples")
args, _ = ap.parse_known_args()
out = Path(args.out)

# %%
# Two runs
# --------
# The built-in scenario ``internal_D`` (the sag with its fault-ride-through current set-point)
# with each method, default limiter; the short form moves the fault to 0.1-0.8 s and stops at
# 1 s.
runs, rows = {}, []
for method in (4, 5):
    sc = paper_scenario("internal_D", method=method, model="averaged", rec_dt=5e-4)
    if args.short:
        sc = sc.with_(sim={"t_end": 1.0}, fault={"t_start": 0.1, "t_clear": 0.8})
    res = Result.run(sc)
    print(res.summary())
    runs[f"Method {method}"] = res
    rows.append({"scenario": sc.name, "method": method, **res.metrics()})
write_metrics_csv(rows, out / "method5_internal_sag_metrics.csv")

# %%
# What the metrics say
# --------------------
# The vertical imbalance left at clearance (mean of ``max_k |E_u->l^k|`` over the 0.2 s before it,
# in nominal arm energies) is Method 4's drift; Method 5 has none.
for r in rows:
    print(f"Method {r['method']}: drift at clearance {r['drift_at_clear_rel']:.3f} E_arm,n, "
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
fig.suptitle("Internal singular sag D: Method 4 (paper) and Method 5 (joint allocation)",
             fontsize=11, fontweight="bold", x=0.01, ha="left")

# %%
# Save
# ----
plots.save_figure(fig, out / "method5_internal_sag.png")
print("wrote method5_internal_sag.png and method5_internal_sag_metrics.csv")

"""
Balanced rated operation
========================

Run the converter at its rated point (P = 0.95 pu, Q = 0.31 pu, no fault) and look at what a
run returns: labelled signals (xarray, pandas), metrics and figures in the house style.

From the shell::

    python examples/rated_point.py            # 1 s at the rated point
    python examples/rated_point.py --short    # 0.2 s (the tests and the docs build use it)

It writes ``rated_point.png`` and ``rated_point.nc`` into ``--out`` (default
``out/examples``).
"""

# %%
# Options: ``--short`` for a quick run, ``--out`` for the output folder. ``MMCSIM_SHORT=1``
# in the environment also selects the short run.
import argparse
import os
from pathlib import Path

import matplotlib.pyplot as plt

from mmcsim import plots
from mmcsim.results import Result
from mmcsim.studies import paper_scenario

ap = argparse.ArgumentParser(description="Balanced rated operation of the MMC.")
ap.add_argument("--short", action="store_true", default=bool(os.environ.get("MMCSIM_SHORT")))
ap.add_argument("--out", default="out/examples")
args, _ = ap.parse_known_args()
out = Path(args.out)

# %%
# Run
# ---
# The built-in ``rated`` scenario on the arm-averaged model, recorded every 0.1 ms.
sc = paper_scenario("rated", model="averaged", rec_dt=1e-4).with_(
    sim={"t_end": 0.2 if args.short else 1.0})
res = Result.run(sc)
print(res.summary())

# %%
# Labelled signals
# ----------------
# Every signal is an :class:`xarray.DataArray` with its unit; :meth:`Result.to_pandas
# <mmcsim.results.result.Result.to_pandas>` gives a table indexed by time.
i_s = res["i_s"]
print(f"grid current: dims {i_s.dims}, units {i_s.attrs['units']}, "
      f"peak {float(abs(i_s).max()) / 1e3:.2f} kA")
df = res.to_pandas(["i_dc", "v_mean:ua"])
print(df.describe().loc[["mean", "min", "max"]].round(1))

# %%
# A custom figure
# ---------------
# The plotting functions of :mod:`mmcsim.plots` draw into axes you give them.
fig, axs = plt.subplots(2, 2, figsize=(10, 5.5), layout="constrained")
tl = (sc.sim.t_end - 0.04, sc.sim.t_end)
plots.plot_grid_current(res, ax=axs[0, 0], tlim=tl)
plots.plot_arm_currents(res, ax=axs[0, 1], tlim=tl)
plots.plot_arm_voltages(res, ax=axs[1, 0], tlim=tl, which="v_sum")
plots.plot_energies(res, ax=axs[1, 1], kind="all")

# %%
# Save
# ----
# :func:`~mmcsim.plots.save_figure` writes atomically (and closes the figure);
# :meth:`Result.save <mmcsim.results.result.Result.save>` writes the netCDF result file.
plots.save_figure(fig, out / "rated_point.png")
res.save(out / "rated_point.nc")
print("wrote rated_point.png and rated_point.nc")

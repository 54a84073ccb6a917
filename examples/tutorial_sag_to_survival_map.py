"""
Tutorial: from one sag to a survival map
========================================

This walks from a single simulated voltage sag to a *survival map*: which reference method
rides through which sag. Every step uses the public API: :func:`mmcsim.run` for one run,
:class:`~mmcsim.results.result.Result` for what it returns, and :mod:`mmcsim.sweep` for a grid
of runs and its map. Runs are short (0.5 s, arm-averaged model) and the grid is coarse, so the
whole tutorial takes a few seconds after the one-time compilation.

From the shell (as a script; the cells are ``# %%`` blocks, so it also opens as a notebook in
editors that read them)::

    python examples/tutorial_sag_to_survival_map.py --out out/tutorial

``--short`` is accepted (the tests and the docs build pass it); the tutorial is short anyway.
"""

# %%
# Setup
# -----
import argparse
import os
import shutil
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import mmcsim
from mmcsim import plots
from mmcsim.sweep import run_sweep, study_from_dict
from mmcsim.sweep.maps import make_maps

ap = argparse.ArgumentParser(description="Tutorial: from one sag to a survival map.")
ap.add_argument("--short", action="store_true", default=bool(os.environ.get("MMCSIM_SHORT")))
ap.add_argument("--out", default="out/tutorial")
args, _ = ap.parse_known_args()
out = Path(args.out)

#: Shortened timing for every run: fault from 0.1 s to 0.35 s, end at 0.5 s.
TIMING = {"sim": {"t_end": 0.5, "rec_dt": 5e-4}, "fault": {"t_start": 0.1, "t_clear": 0.35}}

# %%
# 1. One sag
# ----------
# ``ac_C`` is a built-in scenario: a Bollen type C sag with retained voltage V = 0 (an
# *AC-grid singular* sag: :math:`|U_g^+| = |U_g^-|`). ``overrides`` changes any section of
# the scenario; here only the timing. Method 4 is the paper's improved reference.
res = mmcsim.run("ac_C", method=4, model="averaged", overrides=TIMING)
print(res.summary())

# %%
# The result carries every recorded signal with its unit, the configuration and the
# metrics. Its ``plot`` method draws the standard figures.
print(f"{len(res.signals)} signals, e.g. E_ul_f: {res['E_ul_f'].dims}, "
      f"{res['E_ul_f'].attrs['units']}")
m = res.metrics()
print(f"tripped: {m['tripped']}, peak vertical imbalance {m['peak_E_ul_rel']:.3f} pu")
fig = res.plot("energies")

# %%
# 2. The same sag, another method
# -------------------------------
# Method 0 computes the additive current references from the grid voltage. At this sag its
# matrix is singular: during the fault it cannot correct the vertical energy offset that the
# inception leaves. The limiter keeps its currents inside the arms' headroom, so the converter
# does not trip, and the offset is corrected once the fault clears (the summary's "recovered").
res0 = mmcsim.run("ac_C", method=0, model="averaged", overrides=TIMING)
print(res0.summary())

fig, ax = plt.subplots(figsize=(7, 3.2), layout="constrained")
plots.plot_method_comparison({"Method 0": res0, "Method 4": res}, ax=ax, quantity="vertical")

# %%
# 3. A grid of sags
# -----------------
# A study is a base scenario plus axes; every grid point is one run. The same table as a
# TOML study file would go to ``mmcsim sweep`` (see :doc:`/sweeps`). Here: the paper's Methods
# 0-4 and mmcsim's Method 5, type C sags with retained voltages from 0 to 0.8 pu, the symmetric
# phase a, b or c.
study = study_from_dict({
    "study": {"name": "tutorial", "description": "Methods 0-5, Bollen C sags"},
    "base": {"sim": {"model": "averaged", "t_end": 0.5, "rec_dt": 1e-3},
             "fault": {"kind": "bollen", "sag_type": "C", "t_start": 0.1, "t_clear": 0.35}},
    "axes": {"control.method": [0, 1, 2, 3, 4, 5],
             "fault.V": [0.0, 0.05, 0.1, 0.2, 0.4, 0.8],
             "fault.phase": ["a", "b", "c"]},
})
print(f"{study.size} runs, axes {list(study.axes)}")

# %%
# ``run_sweep`` streams one row per run into ``results.csv`` (``backend="joblib"`` uses all
# cores; serial is plenty for this grid). A finished folder is not overwritten, so start
# afresh.
sweep_dir = out / "sweep"
shutil.rmtree(sweep_dir, ignore_errors=True)
sweep = run_sweep(study, sweep_dir, backend="serial", progress=False)
table = sweep.table()
print(f"{sweep.n_run} runs in {sweep.wall_s:.1f} s")
print(table.groupby("control.method")["outcome"].value_counts().unstack(fill_value=0))

# %%
# 4. The survival map
# -------------------
# Each cell is one run, coloured by outcome. No run trips. With a fault of only 0.25 s, a deep
# sag (small V) ends with the vertical energy offset of its inception not yet corrected at
# clearance, a *drift*: for Methods 0 and 1 (grid-voltage methods, singular at V = 0, where the
# grid voltage's sequences have equal magnitude) at V = 0 on every phase and up to V = 0.1 on
# phases a and c; for Methods 2-4 (differential-voltage methods) on phases a and c only, up to
# V = 0.05 or 0.1. Method 5 corrects the offset within the fault at every point of this grid.
# The table above counts the same.
codes = {"survives": 0, "drifts": 1, "trips": 2, "blow-up": 3, "error": 4}
colours = ["#4caf50", "#ffb300", "#e53935", "#8e24aa", "#9e9e9e"]
Vs = sorted(table["fault.V"].unique())
fig, axes = plt.subplots(1, 6, figsize=(12, 2.8), sharey=True, layout="constrained")
for method, ax in zip(range(6), axes, strict=True):
    sub = table[table["control.method"] == method]
    grid = sub.pivot(index="fault.phase", columns="fault.V", values="outcome").map(codes.get)
    ax.imshow(grid.to_numpy(float), cmap=plt.matplotlib.colors.ListedColormap(colours),
              vmin=-0.5, vmax=4.5, aspect="auto")
    ax.set_xticks(np.arange(len(Vs)), [f"{v:g}" for v in Vs], fontsize=8)
    ax.set_yticks(np.arange(3), [f"phase {p}" for p in grid.index], fontsize=8)
    ax.set_title(f"Method {method}", fontsize=10)
    ax.set_xlabel("V (pu)", fontsize=8)
handles = [plt.matplotlib.patches.Patch(color=c, label=k) for k, c in zip(
    codes, colours, strict=True)]
fig.legend(handles=handles, loc="outside right center", fontsize=8, frameon=False)
fig.suptitle("Survival of Bollen type C sags (0.25 s fault)", fontsize=11)

# %%
# ``make_maps`` draws the same map in the house style, with the analytic conditioning of each
# method's matrix beside it (the trips should sit where the conditioning is dark), and counts
# the outcomes per method in ``map_summary.csv``. It writes files; here one of them is shown.
files = make_maps(sweep_dir)
print("wrote", ", ".join(p.name for p in files))
img = plt.imread(files[0])
# (drawn at the file's own resolution, so that the page shows it as readable as the file)
fig, ax = plt.subplots(figsize=(img.shape[1] / 100, img.shape[0] / 100), dpi=100,
                       layout="constrained")
ax.imshow(img)
ax.set_axis_off()

# %%
# Next steps: finer grids and the built-in presets (``mmcsim map --preset sequence``), other
# axes (``op.P``, ``control.I_sum_max``, ``params.arm_z_dev``, ...) and the Dask backend are
# described in :doc:`/sweeps`.

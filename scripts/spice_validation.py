"""The per-submodule plant against ngspice: the figures of docs/validation.md.

Runs the replay cases of :mod:`mmcsim.validation.replay` (N = 20, ac_C Method 4, 0.3 s, fault
at 0.1 s: nominal; C_tol 0.1, R_on, Table III +-10 %; earthed neutral with R_dc, L_dc), the
deviations case again with half ngspice's step (its own convergence), prints the table,
writes the summaries as JSON and draws the figure.

Usage::

    PYTHONPATH=src python scripts/spice_validation.py \
        [--json benchmarks/results/spice_validation.json] \
        [--figure docs/figures/validation_spice.png] [--quick]

``--quick``: N = 10 and 0.14 s (the default test's cases).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from mmcsim._machine import cpu_model
from mmcsim.validation.netlist import SpiceOptions
from mmcsim.validation.replay import DEVIATIONS, EARTHED_DC_RL, NOMINAL, Replay, replay

ROOT = Path(__file__).resolve().parents[1]


def figure(runs: list[Replay], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = runs[1]  # the deviations case
    t = r.t * 1e3
    fig, ax = plt.subplots(3, 1, figsize=(8.0, 8.6), sharex=True)
    every = max(1, len(t) // 300)
    for j, (name, c) in enumerate((("ua", "C0"), ("la", "C3"))):
        jj = 0 if name == "ua" else 3
        ax[0].plot(t, r.mmcsim["i_arm"][:, jj] / 1e3, color=c, lw=1.0,
                   label=f"i_{name}, mmcsim")
        ax[0].plot(t[::every], r.spice["i_arm"][::every, jj] / 1e3, ".", color=c, ms=2.5,
                   label=f"i_{name}, ngspice")
        del j
    ax[0].set_ylabel("arm current (kA)")
    ax[0].set_title(f"{r.case.name}: N = {r.case.N}, ac_C Method {r.case.method}, "
                    f"fault at {r.case.t_fault * 1e3:.0f} ms")
    ax[0].legend(ncol=2, fontsize=8, loc="lower left")
    for j in range(r.case.N):
        ax[1].plot(t, r.mmcsim["v_sm"][:, 0, j] / 1e3, lw=0.6)
    ax[1].plot(t[::every], r.spice["v_sm"][::every, 0, :].max(axis=1) / 1e3, "k.", ms=1.5,
               label="ngspice, highest and lowest")
    ax[1].plot(t[::every], r.spice["v_sm"][::every, 0, :].min(axis=1) / 1e3, "k.", ms=1.5)
    ax[1].set_ylabel("v_sm, arm ua (kV)")
    ax[1].legend(fontsize=8, loc="upper left")
    for rr, style in zip(runs, ("-", "--", ":"), strict=False):
        for g, c in (("i_arm", "C0"), ("v_sm", "C2"), ("i_s", "C1")):
            a, b = rr.mmcsim[g], rr.spice[g]
            d = np.abs(b - a).reshape(len(rr.t), -1).max(axis=1) / np.abs(a).max()
            ax[2].semilogy(rr.t * 1e3, np.maximum(d, 1e-12), style, color=c, lw=0.7,
                           label=f"{g}, {rr.case.name}")
        ax[2].axhline(rr.bound["total"], color="k", ls=style, lw=0.8)
    ax[2].set_ylim(1e-9, 1e-1)
    ax[2].set_ylabel("|mmcsim - ngspice| / peak")
    ax[2].set_xlabel("time (ms)")
    ax[2].legend(fontsize=6.5, ncol=3, loc="upper left")
    ax[2].text(t[-1], runs[0].bound["total"] * 1.3, "a-priori bounds (black)", ha="right",
               fontsize=7)
    for a in ax:
        a.axvline(r.case.t_fault * 1e3, color="0.6", lw=0.6)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks/results/spice_validation.json")
    ap.add_argument("--figure", type=Path, default=ROOT / "docs/figures/validation_spice.png")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    cases = [NOMINAL, DEVIATIONS, EARTHED_DC_RL]
    if args.quick:
        cases = [replace(c, N=10, t_end=0.14) for c in cases]
    runs = [replay(c) for c in cases]
    half = replay(cases[1], SpiceOptions(max_step=SpiceOptions().max_step / 2))
    print(f"machine: {cpu_model()}, {runs[0].info['ngspice_version']}")
    print("| case | bound | v_sm | i_arm | i_dc | i_s | sorting | ngspice | mmcsim |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in [*runs, half]:
        e = r.errors
        label = r.case.name + (", ngspice step / 2" if r is half else "")
        print(f"| {label} | {r.bound['total']:.1e} | {e['v_sm']:.1e} | {e['i_arm']:.1e} | "
              f"{e['i_dc']:.1e} | {e['i_s']:.1e} | {r.sorting_violation:.1e} | "
              f"{r.info['ngspice_wall_s']:.0f} s, {r.info['ngspice_points']} points | "
              f"{r.info['mmcsim_wall_s']:.1f} s |")
    d = {k: np.abs(half.spice[k] - runs[1].spice[k]).max() / np.abs(runs[1].mmcsim[k]).max()
         for k in runs[1].errors}
    print("ngspice against itself at half its step: "
          + ", ".join(f"{k} {v:.1e}" for k, v in d.items()))
    if args.json:
        args.json.write_text(json.dumps({
            "machine": cpu_model(), "runs": [r.summary() for r in runs],
            "half_step": half.summary(), "ngspice_self": d}, indent=1) + "\n")
    if args.figure:
        figure(runs, args.figure)


if __name__ == "__main__":
    main()

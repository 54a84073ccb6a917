"""Refined inner and outer margins of the balance bound at selected sags (docs/theory.md §13).

    PYTHONPATH=src python scripts/physical_bound_margins.py [--budget 16] [--out FILE.csv]

The sags: the rated point, |U+| = 0.5 pu with the map's FRT current at ratio 0 and on the
three singular rings (1, 1.0825, 1.1261) at 0, 40 and 80 deg (a third of the 120 deg period
of the relabelling symmetry apart), and ratio 1.5 at 0 and 30 deg. For each, the bound over
all degrees of freedom and over those of Methods 0-5, with the inner polytope refined (8
facets) and the outer bound by branch-and-bound over (U_0, U_z) with ``--budget`` relaxations
at the weakest direction. Prints a markdown table, writes the CSV.
"""

from __future__ import annotations

import argparse
import csv
import math
import time

import numpy as np

from mmcsim.plant.params import MMCParams
from mmcsim.studies.bound import physical_bound


def sags():
    prm = MMCParams()
    i_frt = 0.24 * np.exp(1j * np.radians(87.75)) / (complex(prm.z_s_pu)
                                                      + complex(prm.z_arm_pu) / 2)
    out = [("rated (no sag)", 1.0, 0j, None)]
    out.append(("ratio 0", 0.5, 0j, i_frt))
    for ring in (1.0, 1.08254267531, 1.12609476650):
        for ang in (0, 40, 80):
            out.append((f"ratio {ring:.4g} at {ang} deg", 0.5,
                        0.5 * ring * np.exp(1j * np.radians(ang)), i_frt))
    for ang in (0, 30):
        out.append((f"ratio 1.5 at {ang} deg", 0.5, 0.75 * np.exp(1j * np.radians(ang)), i_frt))
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--budget", type=int, default=12)
    p.add_argument("--out", default=None)
    p.add_argument("--only", default=None, help="substring of the sag labels to run")
    a = p.parse_args()
    rows = []
    print("| sag | DOF | status | vertical margin MW (inner / outer) | horizontal margin MW "
          "(inner / outer) | relaxations | s |")
    print("|---|---|---|---|---|---|---|")
    for label, up, un, i_s in sags():
        if a.only and a.only not in label:
            continue
        for dof in ("all", "methods"):
            t0 = time.time()
            r = physical_bound((up, un, i_s), dof=dof, refine=8, outer_budget=a.budget)
            dt = time.time() - t0
            mv, mh = r.margin_v, r.margin_h
            row = {"sag": label, "dof": dof, "status": r.status,
                   "mv_in_MW": mv[0] / 1e6, "mv_out_MW": mv[1] / 1e6,
                   "mh_in_MW": mh[0] / 1e6, "mh_out_MW": mh[1] / 1e6,
                   "relaxations": r.info.get("solves_outer", 0), "seconds": round(dt, 1)}
            rows.append(row)

            def f(x):
                return "-" if not math.isfinite(x) else f"{x:.3g}"
            print(f"| {label} | {dof} | {r.status} | {f(row['mv_in_MW'])} / "
                  f"{f(row['mv_out_MW'])} | {f(row['mh_in_MW'])} / {f(row['mh_out_MW'])} | "
                  f"{row['relaxations']} | {dt:.0f} |", flush=True)
    if a.out:
        with open(a.out, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

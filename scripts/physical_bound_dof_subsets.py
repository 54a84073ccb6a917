"""Which degree of freedom the physical bound needs where Methods 0-5's cannot balance.

    PYTHONPATH=src python scripts/physical_bound_dof_subsets.py [--table FILE]

(default table: docs/bound/seq_dense_bound.csv)

For every distinct sag of a bound table that the bound over Methods 0-5's degrees of freedom
proves infeasible, the balanced steady state is sought again with one more degree of freedom
each: U_z (the zero-sequence differential voltage) or the second-harmonic additive currents.
Prints how many become feasible (certified), stay infeasible (proven) or are undecided.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np
import pandas as pd

from mmcsim.studies.bound import physical_bound
from mmcsim.sweep.bound import normalise_status

SETS = {"methods + U_z": ("I", "Idc", "U0", "Uz"), "methods + I2": ("I", "Idc", "U0", "I2")}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--table", default="docs/bound/seq_dense_bound.csv")
    a = p.parse_args()
    t = normalise_status(pd.read_csv(a.table))
    rows = t[t["methods_status"] == "infeasible"]
    count = {k: collections.Counter() for k in SETS}
    for _, r in rows.iterrows():
        un = r["u_neg"] * np.exp(1j * np.radians(r["angle_deg"]))
        i_s = complex(r["i_s_re"], r["i_s_im"])
        for name, dof in SETS.items():
            b = physical_bound((r["u_pos"], un, i_s), dof=dof, margins=False)
            key = {True: "feasible", False: "infeasible", None: "undecided"}[b.feasible]
            count[name][key] += 1
        print(f"ratio {r['u_neg'] / r['u_pos']:.4f} angle {r['angle_deg']:.0f}: "
              + ", ".join(f"{k} {dict(v)}" for k, v in count.items()), flush=True)
    print(f"\n{len(rows)} distinct sags infeasible with Methods 0-5's degrees of freedom:")
    for name, c in count.items():
        print(f"- {name}: {dict(c)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

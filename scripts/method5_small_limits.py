"""Method 5 with a small but non-zero phase limit against Clarabel (docs/theory.md 12.4).

The 486 points of the slow 10^4-point check (seed 2024) that have a phase allowed no current,
with that limit set instead to each value given (pu). Per value: iteration caps, the largest
amount by which the kernel's objective exceeds Clarabel's answer made feasible, and the count of
lexicographic gaps above 1e-6.

Run:  PYTHONPATH=src python scripts/method5_small_limits.py 1e-9 1e-8 3e-8 1e-7 1e-6
"""

import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from method5_reference import compare, random_points  # noqa: E402

from mmcsim.refcalc.method5 import SCALE_PU, STATUS_CAP, solve_method5  # noqa: E402


def main(values: list[float]) -> None:
    warnings.filterwarnings("ignore")
    pts = [p for p in random_points(10_000, seed=2024, singular_fraction=0.1)
           if (p[3] == 0).any()]
    for small in values:
        caps, fg, lg = 0, [], []
        for op, P, idc, Im, U0 in pts:
            Im = np.where(Im == 0, small, Im)
            r = solve_method5(op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], op["Z_arm"], P, idc,
                              Im, U0, SCALE_PU)
            caps += r.status == STATUS_CAP
            c = compare(r, op, P, idc, Im, U0, SCALE_PU)
            if c["kind"] != "trivial":
                fg.append(c["f_gap"])
                lg.append(c["obj_gap"])
        fg, lg = np.array(fg), np.array(lg)
        print(f"limit {small:g} pu ({len(pts)} points): caps {caps}, kernel above Clarabel made "
              f"feasible: max {fg.max():.2e} ({(fg > 1e-6).sum()} above 1e-6); lexicographic "
              f"gaps above 1e-6: {(lg > 1e-6).sum()}")


if __name__ == "__main__":
    main([float(v) for v in sys.argv[1:]] or [1e-9, 1e-8, 1e-7, 1e-6])

"""Smoothness of a method's allocation in the paper's cases (``docs/theory.md`` 12.6-12.7).

For each case (arm-averaged model by default, the paper's short timing, recorded at T_s) it
reports, over the fault window:

- U_diff^0DC: RMS and largest change from one controller sample to the next, sign changes,
  largest magnitude; the same changes of the zero-sequence U_z (Method 6; zero otherwise);
- the circulating-current content above 1 kHz (RMS, FFT of the 10 kHz record, largest phase);
- peak horizontal and vertical energy deviation, drift at clearance (``Result.metrics``);
- the largest horizontal and vertical deviation in the late fault (1.2-2.0 s by default).

Run::

    PYTHONPATH=src python scripts/method5_smoothness.py                      # Method 5, defaults
    PYTHONPATH=src python scripts/method5_smoothness.py --set method5_rho=0  # no proximal term
    PYTHONPATH=src python scripts/method5_smoothness.py --method 4 --cases internal_D ac_C
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from mmcsim.results import Result
from mmcsim.studies import paper_scenario

CASES = ["internal_C", "internal_D", "internal_E", "internal_F", "internal_G",
         "internal_D_dev5", "internal_D_dev10", "ac_C", "ac_D", "ac_E", "ac_F", "ac_G"]


def smoothness(res: Result, late: tuple[float, float]) -> dict:
    """The figures above for one result recorded at the controller rate."""
    t = res.time
    t0, t1 = res.fault_window
    sel = (t >= t0) & (t <= t1)
    u0 = res["U0dc"].values[sel]
    du = np.abs(np.diff(u0))
    uz = res["U_z_re"].values[sel] + 1j * res["U_z_im"].values[sel]
    duz = np.abs(np.diff(uz))
    ia = res["i_arm"].values
    isum = 0.5 * (ia[:, :3] + ia[:, 3:])
    dt = float(t[1] - t[0])
    ripple = 0.0
    for ph in range(3):
        x = isum[sel, ph] - isum[sel, ph].mean()
        X = np.fft.rfft(x)
        hi = np.fft.rfftfreq(x.size, dt) > 1000.0
        ripple = max(ripple, float(np.sqrt(2.0 * np.sum(np.abs(X[hi]) ** 2)) / x.size))
    En = res.params.E_arm_nom
    w = (t > late[0]) & (t < late[1])
    horiz = np.maximum(abs(res["E_ab_f"].values), abs(res["E_ac_f"].values)) / En
    vert = np.abs(res["E_ul_f"].values).max(axis=1) / En
    m = res.metrics()
    return {
        "status": res.status,
        "dU0_rms_kV": float(np.sqrt(np.mean(du ** 2))) / 1e3,
        "dU0_max_kV": float(du.max()) / 1e3,
        "U0_sign_changes": int(np.sum(np.diff(np.sign(u0)) != 0)),
        "U0_max_kV": float(np.abs(u0).max()) / 1e3,
        "dUz_rms_kV": float(np.sqrt(np.mean(duz ** 2))) / 1e3,
        "dUz_max_kV": float(duz.max()) / 1e3,
        "Uz_max_kV": float(np.abs(uz).max()) / 1e3,
        "ripple_above_1kHz_A": ripple,
        "peak_E_ab_rel": m["peak_E_ab_rel"],
        "peak_E_ul_rel": m["peak_E_ul_rel"],
        "drift_at_clear_rel": m["drift_at_clear_rel"],
        "late_horizontal_rel": float(horiz[w].max()) if w.any() else float("nan"),
        "late_vertical_rel": float(vert[w].max()) if w.any() else float("nan"),
    }


def main(argv=None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description="Smoothness of a method's allocation.")
    ap.add_argument("--method", type=int, default=5)
    ap.add_argument("--model", default="averaged", choices=("averaged", "submodule"))
    ap.add_argument("--cases", nargs="+", default=CASES)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="control override, e.g. method5_rho=0 (value read as JSON)")
    ap.add_argument("--late", type=float, nargs=2, default=(1.2, 2.0))
    a = ap.parse_args(argv)
    control = {}
    for kv in a.set:
        k, v = kv.split("=", 1)
        try:
            control[k] = json.loads(v)
        except json.JSONDecodeError:
            control[k] = v
    for case in a.cases:
        sc = paper_scenario(case, method=a.method, model=a.model, rec_dt=1e-4)
        if control:
            sc = sc.with_(control=control)
        r = smoothness(Result.run(sc), tuple(a.late))
        print(case, " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                             for k, v in r.items()), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""
Mechanism figures of the fault-inception transient
==================================================

The timelines of ``docs/transients.md``.
For internal singular D, E and F and AC-grid singular C this runs the named case (arm-averaged
model, recorded every 100 us) with the fixed limiter (``control.limiter="fixed"``:
0.5 pu, whole solution scaled) and with the default headroom limiter, and draws them side by
side (:func:`mmcsim.studies.transients.mechanism_figure`): extracted sequences, conditioning of
the method's matrix, AC additive currents against their limit, vertical power references,
arm-voltage headroom, energies and arm capacitor voltages, from 20 ms before inception. Two
more figures: internal D with the vertical loops off (both limiters), and the point
``|U-|/|U+| = 1.5`` at 270 deg of the sequence grid (vertical loops off against the default), a
trip that the shared physics decides.

Run::

    PYTHONPATH=src python examples/plot_transients.py      # docs/figures/transients_*.png
    PYTHONPATH=src python examples/plot_transients.py --short --out /tmp/tr   # one case, 0.25 s

``--out`` is the output folder (default: ``docs/figures`` of this repository).
"""

from __future__ import annotations

import argparse
import cmath
import math
from pathlib import Path

from mmcsim.studies import FaultSpec
from mmcsim.studies.paper import paper_scenario
from mmcsim.studies.transients import mechanism_figure, mechanism_signals

FIXED = {"limiter": "fixed"}
DEFAULT: dict = {}
OFF = {"vertical_control": False}
#: the paper's internal-singular FRT current (0.24 at 87.75 deg / Z_eq), as in the sequence map
I_FRT = complex(0.940453598092, -6.98815735473e-05)
#: (file tag, scenario, method, columns [(control overrides)], time window after inception)
CASES = [
    ("internal_D_m4", "internal_D", 4, [FIXED, DEFAULT], (-0.02, 0.2)),
    ("internal_D_m4_vc_off", "internal_D", 4, [{**FIXED, **OFF}, OFF], (-0.02, 0.2)),
    ("internal_E_m0", "internal_E", 0, [FIXED, DEFAULT], (-0.02, 0.2)),
    ("internal_F_m4", "internal_F", 4, [FIXED, DEFAULT], (-0.02, 0.2)),
    ("ac_C_m0", "ac_C", 0, [FIXED, DEFAULT], (-0.02, 0.2)),
    # ``|U-|/|U+| = 1.5`` at 270 deg, |U+| = 0.5 pu (the sequence grid's outer ring): trips with
    # the vertical loops off too, the shared physics (phase c's voltage beyond the arm range)
    ("seq_r1.5_a270_m4", "seq_r1.5_a270", 4, [OFF, DEFAULT], (-0.02, 0.32)),
    # Method 2 on its own singular ring (|U_diff+| = |U_diff-|, ratio 1.1261) at 210 deg: with
    # the clip rule the currents stay inside the headroom but chatter and the method's model
    # error drives the drift into a trip; the damped default does not; fault cleared 1.0 s after
    # inception as in the sequence grid
    ("seq_r1.1261_a210_m2", "seq_r1.1260947665_a210", 2, [OFF, {"limit_rule": "clip"}, DEFAULT],
     (-0.02, 1.2)),
]


def scenario(name: str, method: int):
    if name.startswith("seq_"):
        # seq_r<|U-|/|U+|>_a<angle of U- in deg>, |U+| = 0.5 pu, fault 0.5 s -> 1.5 s
        r, a = name[5:].split("_a")
        sc = paper_scenario("rated", method, "averaged", rec_dt=1e-4)
        u_neg = 0.5 * float(r) * cmath.exp(1j * math.radians(float(a)))
        return sc.with_(fault=FaultSpec(kind="sequence", u_pos=0.5 + 0j, u_neg=u_neg,
                                        i_s_pos=I_FRT, t_start=0.5, t_clear=1.5))
    return paper_scenario(name, method, "averaged", rec_dt=1e-4)


def run_case(name: str, method: int, control: dict, t_after: float):
    sc = scenario(name, method)
    return sc.with_(control=control, sim={"t_end": sc.fault.t_start + t_after}).run().to_xarray()


def _col_name(control: dict) -> str:
    lim = "'fixed' limiter (0.5 pu)" if control.get("limiter") == "fixed" else (
        f"headroom limiter, rule {control['limit_rule']}" if "limit_rule" in control else
        "default (headroom, damp)")
    return lim + (", vertical control off" if control.get("vertical_control") is False else "")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="Mechanism figures of the fault-inception transient.")
    ap.add_argument("--short", action="store_true", help="one case, 0.1 s after inception")
    ap.add_argument("--out", default=None,
                    help="output folder (default: docs/figures of the repository)")
    a = ap.parse_args(argv)
    # the default needs __file__, which sphinx-gallery does not set (it always passes --out)
    out = Path(a.out) if a.out else Path(__file__).resolve().parents[1] / "docs" / "figures"
    out.mkdir(parents=True, exist_ok=True)
    cases = CASES[:1] if a.short else CASES
    for tag, name, method, columns, tlim in cases:
        t_after = 0.1 if a.short else tlim[1]
        sigs = [mechanism_signals(run_case(name, method, c, t_after)) for c in columns]
        title = f"{name}, Method {method}: " + " | ".join(_col_name(c) for c in columns)
        fig = mechanism_figure(sigs, title, (tlim[0], t_after))
        path = out / f"transients_{tag}.png"
        fig.savefig(path, dpi=110)
        print(f"wrote {Path(path).name}")


if __name__ == "__main__":
    main()

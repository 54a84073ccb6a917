"""Plant errors in mmcsim and check that the ngspice comparison fails (docs/validation.md).

Each mutant is a copy of ``src/mmcsim`` with one textual change, run in a fresh process with
its own numba cache (a cold compile, one to a few minutes each): the case
``mmcsim.validation.replay.DEVIATIONS`` (N = 20, C_tol 0.1, R_on, Table III +-10 %, ac_C
Method 4, 0.3 s, fault at 0.1 s) is run by the mutated mmcsim and replayed in ngspice from
an unmutated netlist writer (the writer reads only the parameters and the recorded
switching). The unmutated tree runs first as the reference.

- ``inductance_swapped``: the network equations take upper arm a's inductance for lower arm
  a's and back (``plant.circuit.network_inverse``);
- ``sorting_reversed``: the balancer takes a charging arm for a discharging one, so it
  inserts the highest-voltage submodules while the current charges them
  (``plant.arms.arms_insert``);
- ``bypass_resistance_dropped``: the arm resistance counts R_on for the inserted
  submodules only, as if a bypassed submodule's conducting switch had none
  (``plant.model.plant_insert`` sets R_arm = (1 + dev) R_arm + n_ins R_on every step).

Not a mutant but a candidate change, for the sag-timing finding of ``docs/validation.md``
(run it with ``--t-fault 0.105``, where the sag is discontinuous):

- ``grid_left_limit``: the last RK4 stage of a step takes the grid voltage of the segment
  active at mid-step (its left limit at the step's end) instead of the segment that starts
  at the step's end (``sim.kernel.run_loop``).

Usage::

    PYTHONPATH=src python scripts/spice_mutants.py [--only NAME ...] [--t-fault T]
        [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_RUN = r"""
import json, sys
from dataclasses import replace
from mmcsim.validation.replay import replay, DEVIATIONS
r = replay(replace(DEVIATIONS, t_fault=float(sys.argv[1])))
print("RESULT " + json.dumps(r.summary()))
"""


def _bypass_patch() -> tuple[str, str, str]:
    sys.path.insert(0, str(ROOT / "src"))
    from mmcsim.validation.replay import DEVIATIONS

    p = DEVIATIONS.params()
    R_base = tuple(float((1.0 + d) * p.R_arm) for d in p.arm_z_dev)
    old = """    st = p.st[0]
    arms_insert(st, p.sm, u_ref, st.i_arm)
"""
    new = f"""    st = p.st[0]
    arms_insert(st, p.sm, u_ref, st.i_arm)
    for j in range(6):  # MUTANT: R_on only in the inserted submodules
        p.net[0].R_arm[j] = {R_base!r}[j] + st.n_ins[j] * {p.R_on!r}
"""
    return "plant/model.py", old, new


MUTANTS = {
    "inductance_swapped": ("plant/circuit.py", '''    A = np.zeros((10, 10))
    for k in range(3):''', '''    A = np.zeros((10, 10))
    L_arm6 = np.asarray(L_arm6)[[3, 1, 2, 0, 4, 5]]  # MUTANT: ua <-> la
    for k in range(3):'''),
    "sorting_reversed": ("plant/arms.py", "        chg = i_arm[j] >= 0.0\n",
                         "        chg = i_arm[j] < 0.0  # MUTANT\n"),
    "bypass_resistance_dropped": None,  # built from the case's parameters
    "grid_left_limit": ("sim/kernel.py",
                        "grid_voltage_abc_cached(sched, t + dt, c2, s2, ls.ug_cache, ls.ug2)",
                        "grid_voltage_abc_cached(sched, t + 0.5 * dt, c2, s2, ls.ug_cache, "
                        "ls.ug2)"),
}


def run_tree(name: str, patch: tuple[str, str, str] | None, work: Path,
             t_fault: float) -> dict:
    """Run the replay of DEVIATIONS with a (patched) copy of the package."""
    tree = work / name
    shutil.copytree(ROOT / "src" / "mmcsim", tree / "mmcsim",
                    ignore=shutil.ignore_patterns("__pycache__"))
    if patch is not None:
        rel, old, new = patch
        f = tree / "mmcsim" / rel
        text = f.read_text()
        if text.count(old) != 1:
            raise SystemExit(f"{name}: the text to mutate is not in {rel} exactly once")
        f.write_text(text.replace(old, new))
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": str(work / f"{name}.nb")}
    r = subprocess.run([sys.executable, "-c", _RUN, repr(t_fault)], capture_output=True,
                       text=True, env=env, cwd=work, check=False)
    for line in r.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    return {"failed": (r.stdout + r.stderr)[-2000:]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=None, help="mutants to run (default: all)")
    ap.add_argument("--json", type=Path, default=None, help="write the summaries here")
    ap.add_argument("--t-fault", type=float, default=0.1, help="fault inception, s")
    args = ap.parse_args()
    names = ["unmutated", *(args.only or [m for m in MUTANTS if m != "grid_left_limit"])]
    out = {}
    with tempfile.TemporaryDirectory(prefix="mmcsim-mutants-") as tmp:
        for name in names:
            patch = None if name == "unmutated" else (
                MUTANTS[name] if MUTANTS[name] is not None else _bypass_patch())
            out[name] = s = run_tree(name, patch, Path(tmp), args.t_fault)
            if "failed" in s:
                print(f"{name}: run failed\n{s['failed']}")
                continue
            e, b = s["errors"], s["bound"]["total"]
            print(f"{name:27s} bound {b:.2e}  v_sm {e['v_sm']:.2e}  i_arm {e['i_arm']:.2e}  "
                  f"i_dc {e['i_dc']:.2e}  i_s {e['i_s']:.2e}  sorting "
                  f"{s['sorting_violation']:.2e} (bound {2 * b:.2e})  "
                  f"{s['info']['status']} at {s['info']['stop_time_s']:.4f} s", flush=True)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()

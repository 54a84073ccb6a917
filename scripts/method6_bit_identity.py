"""Bit-identity of 24 closed-loop runs of Methods 0-5 between two source trees.

Each tree writes every recorded signal of the same 24 runs (Methods 0-5 in internal D; the
fixed limiter in AC-grid C; the residual U_diff^0DC mode; the pseudoinverse tolerance;
``refcalc_every = 4``; Method 5 without its proximal term; the per-submodule model; 0.7 s,
recorded at 100 us) to a ``.npz``; ``compare`` checks that every signal both have is equal to
the bit and lists the signals only one has::

    git archive BASE | tar -x -C /tmp/base
    PYTHONPATH=/tmp/base/src python scripts/method6_bit_identity.py dump /tmp/base.npz
    PYTHONPATH=src python scripts/method6_bit_identity.py dump /tmp/branch.npz
    python scripts/method6_bit_identity.py compare /tmp/base.npz /tmp/branch.npz
"""

from __future__ import annotations

import sys

import numpy as np

RUNS = [*(("internal_D", m, "averaged", {}) for m in range(6)),
        *(("ac_C", m, "averaged", {"limiter": "fixed"}) for m in range(6)),
        ("internal_E", 4, "averaged", {"U0_mode": "residual"}),
        ("internal_E", 2, "averaged", {"U0_mode": "residual"}),
        ("internal_C", 1, "averaged", {"pinv_rcond": 0.05}),
        ("internal_C", 3, "averaged", {"pinv_rcond": 0.05}),
        ("internal_F", 4, "averaged", {"refcalc_every": 4}),
        ("internal_F", 5, "averaged", {"refcalc_every": 4}),
        ("internal_D", 5, "averaged", {"method5_rho": 0}),
        ("internal_D", 4, "submodule", {}), ("internal_D", 5, "submodule", {}),
        ("ac_E", 0, "submodule", {}), ("ac_E", 2, "submodule", {}), ("ac_C", 5, "submodule", {})]


def dump(path: str) -> None:
    import mmcsim
    from mmcsim.studies.paper import paper_scenario

    res = {}
    for i, (sc, m, model, ctl) in enumerate(RUNS):
        s = paper_scenario(sc, m, model, rec_dt=1e-4).with_(sim={"t_end": 0.7})
        if ctl:
            s = s.with_(control=ctl)
        r = mmcsim.run(s)
        for name in r.signals:
            res[f"{i}_{name}"] = np.asarray(r[name])
        print(i, sc, m, model, ctl, r.status, flush=True)
    np.savez(path, **res)


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    common = sorted(set(a.files) & set(b.files))
    bad = [k for k in common
           if not (a[k].shape == b[k].shape and np.array_equal(a[k], b[k], equal_nan=True))]
    only = sorted(set(a.files) ^ set(b.files))
    print(f"{len(common)} signals in both, {len(bad)} differ: {bad[:10]}")
    print(f"in one only: {len(only)}, largest |value| "
          f"{max((float(np.abs((a if k in a.files else b)[k]).max()) for k in only), default=0)}")
    return 1 if bad else 0


if __name__ == "__main__":
    if sys.argv[1] == "dump":
        dump(sys.argv[2])
    else:
        sys.exit(compare(sys.argv[2], sys.argv[3]))

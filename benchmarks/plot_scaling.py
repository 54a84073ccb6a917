"""The per-submodule model's cost against N, drawn from a recording of ``bench_engine.py``.

Usage::

    python benchmarks/plot_scaling.py                       # benchmarks/results/engine.json
    python benchmarks/plot_scaling.py --json other.json --out docs/figures/bench_submodule_vs_N.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", default=str(HERE / "results" / "engine.json"))
    ap.add_argument("--out", default=str(HERE.parent / "docs" / "figures"
                                         / "bench_submodule_vs_N.png"))
    args = ap.parse_args(argv)
    rec = json.loads(Path(args.json).read_text())
    rows = sorted(rec["submodule_vs_N"], key=lambda r: r["N"])
    n = [r["N"] for r in rows]
    us = [r["us_per_step"] for r in rows]
    avg = rec["models"]["averaged"]["us_per_step"]
    dt_us = rec["config"]["dt"] * 1e6
    fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    ax.plot(n, us, "o-", label="per-submodule model (best of 5)")
    ax.axhline(avg, color="0.4", ls="--", label="arm-averaged model")
    for x, y in zip(n, us, strict=True):
        ax.annotate(f"{dt_us / y:.0f}x real time", (x, y), textcoords="offset points",
                    xytext=(4, 6), fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("submodules per arm N")
    ax.set_ylabel("wall time per plant step (us)")
    ax.set_ylim(0, max(us) * 1.2)
    ax.set_title(f"Closed loop, dt = {dt_us:g} us, 1 s simulated; {rec['machine']['cpu_model']}, "
                 f"{rec['machine']['nproc']} cores", fontsize=9)
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.savefig(args.out, dpi=110)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

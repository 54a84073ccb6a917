"""Balanced rated operation: run, inspect labelled signals, metrics and a figure.

    python examples/rated_point.py            # 1 s at the rated point
    python examples/rated_point.py --short    # 0.2 s (used by the test suite)

Writes ``rated_point.png`` and ``rated_point.nc`` into ``--out`` (default ``out/examples``).
"""

import argparse
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from mmcsim import plots  # noqa: E402
from mmcsim.results import Result  # noqa: E402
from mmcsim.studies import paper_scenario  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--short", action="store_true", default=bool(os.environ.get("MMCSIM_SHORT")))
    ap.add_argument("--out", default="out/examples")
    args = ap.parse_args()
    out = Path(args.out)

    sc = paper_scenario("rated", model="averaged", rec_dt=1e-4).with_(
        sim={"t_end": 0.2 if args.short else 1.0})
    res = Result.run(sc)
    print(res.summary())

    # labelled signals: xarray with units, or a pandas table
    i_s = res["i_s"]
    print(f"grid current: dims {i_s.dims}, units {i_s.attrs['units']}, "
          f"peak {float(abs(i_s).max()) / 1e3:.2f} kA")
    df = res.to_pandas(["i_dc", "v_mean:ua"])
    print(df.describe().loc[["mean", "min", "max"]].round(1))

    fig, axs = plt.subplots(2, 2, figsize=(10, 5.5), layout="constrained")
    tl = (sc.sim.t_end - 0.04, sc.sim.t_end)
    plots.plot_grid_current(res, ax=axs[0, 0], tlim=tl)
    plots.plot_arm_currents(res, ax=axs[0, 1], tlim=tl)
    plots.plot_arm_voltages(res, ax=axs[1, 0], tlim=tl, which="v_sum")
    plots.plot_energies(res, ax=axs[1, 1], kind="all")
    plots.save_figure(fig, out / "rated_point.png")
    res.save(out / "rated_point.nc")
    print(f"wrote {out / 'rated_point.png'} and {out / 'rated_point.nc'}")


if __name__ == "__main__":
    main()

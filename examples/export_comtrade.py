"""
Export a fault as COMTRADE and CSV
==================================

Run an internal singular sag, save the result as netCDF and export channels as COMTRADE
(IEEE C37.111, revisions 1999 and 2013, ASCII and binary) and CSV.

From the shell::

    python examples/export_comtrade.py            # internal singular sag D, 3 s
    python examples/export_comtrade.py --short    # 0.3 s (the tests and the docs build)

The same with the command line::

    mmcsim run internal_D --out out/intD
    mmcsim export out/intD/result.nc --format comtrade --rev 2013 --binary --rate 5000
    mmcsim export out/intD/result.nc --format csv --signals E_ul_f,U0dc

The files are read back with the independent ``comtrade`` package when it is installed.
"""

# %%
import argparse
import os
from pathlib import Path

from mmcsim.io import load_result, save_result, write_comtrade, write_signals_csv
from mmcsim.studies import paper_scenario

ap = argparse.ArgumentParser(description="Export a fault as COMTRADE and CSV.")
ap.add_argument("--short", action="store_true", default=bool(os.environ.get("MMCSIM_SHORT")))
ap.add_argument("--out", default="out/examples")
args, _ = ap.parse_known_args()
out = Path(args.out)

# %%
# Run and save
# ------------
sc = paper_scenario("internal_D", method=4, model="averaged", rec_dt=2e-4)
if args.short:
    sc = sc.with_(sim={"t_end": 0.3}, fault={"t_start": 0.1, "t_clear": 0.2})
nc = save_result(sc.run(), out / "internal_D.nc")
ds = load_result(nc)

# %%
# Export
# ------
# Channels are named by signal (``u_g`` gives three phase channels); ``rate`` resamples.
channels = "u_g,i_s,i_arm,i_dc"
files = [
    write_comtrade(ds, out / "internal_D_2013_bin", signals=channels, rate=5000, rev=2013,
                   data_format="BINARY", station="mmcsim example"),
    write_comtrade(ds, out / "internal_D_1999_ascii", signals=channels, rate=2000,
                   rev=1999, data_format="ASCII", station="mmcsim example"),
]
csv = write_signals_csv(ds, out / "internal_D_energies.csv", signals="E_ul_f,E_ab_f,U0dc")
for cfg, dat in files:
    print(f"wrote {cfg.name} + {dat.name}")
print(f"wrote {csv.name}")

# %%
# Read back
# ---------
# With the third-party ``comtrade`` reader (``pip install comtrade``), if present.
try:
    import comtrade
except ImportError:
    comtrade = None
    print("the comtrade package is not installed: files not read back")
if comtrade is not None:
    for cfg, dat in files:
        rec = comtrade.load(str(cfg), str(dat))
        print(f"read back {cfg.name}: rev {rec.rev_year}, {rec.ft}, {rec.analog_count} "
              f"channels x {rec.total_samples} samples, trigger at {rec.trigger_time:.3f} s")

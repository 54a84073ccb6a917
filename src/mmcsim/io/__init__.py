"""Result files and exports.

- :mod:`mmcsim.io.netcdf`: save/load results as netCDF-4 (h5netcdf engine), atomically, with
  the resolved configuration, package and dependency versions as attributes.
- :mod:`mmcsim.io.comtrade`: IEEE C37.111 (COMTRADE) 1999/2013 export, ASCII or binary.
- :mod:`mmcsim.io.csv`: CSV export of signals and of metric tables.
- :mod:`mmcsim.io.signals`: the signal catalogue and the channel selection they share.
"""

from mmcsim.io.comtrade import write_comtrade
from mmcsim.io.csv import write_metrics_csv, write_signals_csv
from mmcsim.io.netcdf import load_result, save_result
from mmcsim.io.signals import select_channels

__all__ = [
    "load_result",
    "save_result",
    "select_channels",
    "write_comtrade",
    "write_metrics_csv",
    "write_signals_csv",
]

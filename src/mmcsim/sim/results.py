"""Conversion of raw engine records into a labelled :class:`xarray.Dataset`.

Derived energy signals (``docs/theory.md``, "Energies"), from the arm energies E_u^k, E_l^k:

- E_t = sum_k (E_u^k + E_l^k)
- leg energy E^k = E_u^k + E_l^k; horizontal E_{a->b} = E^a - E^b, E_{a->c} = E^a - E^c
- vertical E_{u->l}^k = E_u^k - E_l^k
"""

from __future__ import annotations

import json
import re
from collections import OrderedDict

import numpy as np
import xarray as xr

from mmcsim.sim.engine import RunOutput
from mmcsim.sim.layout import ARM_NAMES, PHASE_NAMES

_UNITS = {
    "u_g": "V", "i_s": "A", "i_arm": "A", "u_arm": "V", "v_sum": "V", "v_max": "V",
    "v_min": "V", "v_mean": "V", "E_arm": "J", "E_t": "J", "E_ab": "J", "E_ac": "J",
    "E_ul": "J", "v_n": "V", "i_dc": "A", "u_ref": "V",
}


def to_dataset(out: RunOutput, N: int) -> xr.Dataset:
    """Build the result dataset of a run.

    Parameters
    ----------
    out : RunOutput
        Raw engine output.
    N : int
        Submodules per arm (for the mean submodule voltage).

    Returns
    -------
    xarray.Dataset
        Dimensions ``time``, ``phase`` (a, b, c) and ``arm`` (ua ... lc); attributes carry the
        package version, the resolved configuration (JSON) and the run status.
    """
    groups: OrderedDict[str, list[int]] = OrderedDict()
    for col, name in enumerate(out.rec_names):
        m = re.fullmatch(r"(.+)\[(\d+)\]", name)
        base = m.group(1) if m else name
        groups.setdefault(base, []).append(col)
    rec = out.rec
    t = rec[:, 0] if rec.shape[0] else np.zeros(0)
    data = {}
    for base, cols in groups.items():
        if base == "t":
            continue
        arr = rec[:, cols]
        if len(cols) == 6:
            data[base] = (("time", "arm"), arr)
        elif len(cols) == 3:
            data[base] = (("time", "phase"), arr)
        elif len(cols) == 1:
            data[base] = (("time",), arr[:, 0])
        else:
            data[base] = (("time", f"{base}_index"), arr)
    ds = xr.Dataset(data, coords={"time": t, "phase": list(PHASE_NAMES), "arm": list(ARM_NAMES)})
    E = ds["E_arm"].values
    ds["v_mean"] = ds["v_sum"] / N
    ds["E_t"] = ("time", E.sum(axis=1))
    leg = E[:, 0:3] + E[:, 3:6]
    ds["E_ab"] = ("time", leg[:, 0] - leg[:, 1])
    ds["E_ac"] = ("time", leg[:, 0] - leg[:, 2])
    ds["E_ul"] = (("time", "phase"), E[:, 0:3] - E[:, 3:6])
    for name, unit in _UNITS.items():
        if name in ds:
            ds[name].attrs["units"] = unit
    ds["time"].attrs["units"] = "s"
    ds.attrs.update({
        "mmcsim_version": out.attrs.get("mmcsim_version", ""),
        "status": out.status_text,
        "tripped": int(out.status == 2),
        "stop_time_s": out.stop_time,
        "trip_cause": out.trip_cause,
        "wall_time_s": out.wall_time,
        # extremes accumulated at every controller sample (not limited by the recording rate)
        "v_sm_max_V": out.attrs.get("extremes", {}).get("v_sm_max_V", float("nan")),
        "v_sm_min_V": out.attrs.get("extremes", {}).get("v_sm_min_V", float("nan")),
        "i_arm_max_A": out.attrs.get("extremes", {}).get("i_arm_max_A", float("nan")),
        "bound_violation": out.attrs.get("bound_violation", ""),
        "last_state": [float(x) for x in out.last_state],
        "config_json": json.dumps({k: v for k, v in out.attrs.items()
                                   if k not in ("mmcsim_version", "extremes",
                                                "bound_violation")}, default=str),
    })
    return ds

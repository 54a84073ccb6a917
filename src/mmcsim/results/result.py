"""The results object: one simulation run with labelled signals, exports, plots and metrics.

Every entry point returns a :class:`Result`: :func:`mmcsim.simulate`,
:meth:`mmcsim.Scenario.run`, :func:`mmcsim.run` and :meth:`Result.load`. It wraps the result
dataset (format: :mod:`mmcsim.io.dataset`) and delegates figures to :mod:`mmcsim.plots`
(which never imports this module) and figures of merit to :mod:`mmcsim.results.metrics`.

>>> import mmcsim
>>> res = mmcsim.run("ac_C", model="averaged")   # doctest: +SKIP
>>> res["i_s"]                       # xarray.DataArray, dims (time, phase), units "A"
>>> res.to_pandas(["i_s", "E_ul_f"])  # DataFrame indexed by time, columns i_s_a, ...
>>> fig = res.plot("summary")        # matplotlib Figure
>>> res.save("out/result.nc"); Result.load("out/result.nc")
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr

from mmcsim import plots
from mmcsim._text import shown
from mmcsim.io.dataset import config_of, fault_window, method_title, params_of
from mmcsim.io.netcdf import load_result, save_result
from mmcsim.io.signals import select_channels, signal_description, signal_unit
from mmcsim.results.metrics import run_metrics
from mmcsim.results.needs import check_signals

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from matplotlib.figure import Figure

    from mmcsim.plant.params import MMCParams

#: Plot kinds of :meth:`Result.plot`.
PLOT_KINDS = plots.RESULT_PLOT_KINDS


class Result:
    """One simulation run.

    Parameters
    ----------
    ds : xarray.Dataset
        The dataset of ``Scenario.run`` / :func:`mmcsim.sim.simulate.simulate` or a loaded
        result file. Dimensions ``time`` (s), ``phase`` (a, b, c) and ``arm`` (ua ... lc); SI
        units in each variable's ``units`` attribute.

    Notes
    -----
    ``res[name]`` returns the labelled :class:`xarray.DataArray` (with ``units`` and
    ``long_name`` attributes); ``res.signals`` lists the names.
    """

    def __init__(self, ds: xr.Dataset) -> None:
        if not isinstance(ds, xr.Dataset):
            raise TypeError(f"Result needs an xarray.Dataset, got {type(ds).__name__}")
        if "time" not in ds.dims:
            raise ValueError("a result dataset needs a 'time' dimension")
        self._ds = ds
        self._source = str(ds.encoding.get("source", "")) or "this result"

    # --- construction -------------------------------------------------------------------
    @classmethod
    def run(cls, scenario: Any, progress=None, allow_large: bool = False) -> Result:
        """Simulate a scenario (same as ``scenario.run(progress=progress)``).

        Parameters
        ----------
        scenario : Scenario
            What to run.
        progress : callable, optional
            ``progress(t_done, t_end)`` callback.
        allow_large : bool
            Run even above the resource limits (:data:`mmcsim.io.budget.LIMITS`).

        Returns
        -------
        Result
        """
        return scenario.run(progress=progress, allow_large=allow_large)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Result:
        """Load a result saved with :meth:`save` (a netCDF file).

        Parameters
        ----------
        path : path-like
            The file.

        Returns
        -------
        Result
        """
        return cls(load_result(path))

    def save(self, path: str | os.PathLike) -> Path:
        """Save as netCDF-4 (h5netcdf), atomically, with provenance attributes.

        Parameters
        ----------
        path : path-like
            Target file.

        Returns
        -------
        pathlib.Path
        """
        return save_result(self._ds, path)

    # --- access ---------------------------------------------------------------------------
    @property
    def signals(self) -> list[str]:
        """Names of the time-series signals."""
        return [str(v) for v in self._ds.data_vars if "time" in self._ds[v].dims]

    def __getitem__(self, name: str) -> xr.DataArray:
        if name not in self._ds.data_vars:
            raise KeyError(f"signal {shown(name)} is not in the result: available are "
                           f"{sorted(self.signals)}")
        return self._ds[name]

    def __contains__(self, name: object) -> bool:
        return name in self._ds.data_vars

    def label(self, name: str) -> str:
        """Axis label of a signal, e.g. ``"grid current i_s [A]"``.

        Parameters
        ----------
        name : str
            Signal name (``mmcsim list signals``).

        Returns
        -------
        str
        """
        return f"{signal_description(self._ds, name)} {name} [{signal_unit(self._ds, name)}]"

    @property
    def attrs(self) -> dict[str, Any]:
        """The dataset attributes (:data:`mmcsim.io.dataset.RUN_ATTRS`), live (not a copy)."""
        return self._ds.attrs

    @property
    def time(self) -> np.ndarray:
        """Sample times in s."""
        return np.asarray(self._ds["time"].values)

    @property
    def status(self) -> str:
        """``completed``, ``tripped`` or ``numerical or physical bound violated``."""
        return str(self._ds.attrs.get("status", ""))

    @property
    def tripped(self) -> bool:
        """Whether the protection tripped the converter."""
        return bool(int(self._ds.attrs.get("tripped", 0)))

    @property
    def trip_cause(self) -> str:
        """The protection's trip cause ("" if none)."""
        return str(self._ds.attrs.get("trip_cause", ""))

    @property
    def stop_time(self) -> float:
        """Simulated time at which the run ended, s."""
        return float(self._ds.attrs.get("stop_time_s", self.time[-1] if self.time.size else 0))

    @property
    def fault_window(self) -> tuple[float, float] | None:
        """(t_start, t_clear) in s, or None."""
        return fault_window(self._ds)

    @property
    def params(self) -> MMCParams:
        """Plant parameters of the run."""
        return params_of(self._ds)

    @property
    def config(self) -> dict:
        """The resolved configuration (:func:`mmcsim.io.dataset.config_of`; {} if unknown)."""
        return config_of(self._ds)

    # --- conversions ----------------------------------------------------------------------
    def to_xarray(self) -> xr.Dataset:
        """Return the underlying dataset (not a copy)."""
        return self._ds

    def to_pandas(self, signals: str | Sequence[str] | None = None) -> pd.DataFrame:
        """Signals as a :class:`pandas.DataFrame` indexed by time (s).

        Parameters
        ----------
        signals : str or sequence of str, optional
            Specifications as in :mod:`mmcsim.io.signals` (``"i_s"``, ``"i_arm:ua"``); default
            every signal. Columns are ``<signal>_<component>`` (e.g. ``i_s_a``) or the signal
            name for scalars; units are in ``df.attrs["units"]``.

        Returns
        -------
        pandas.DataFrame
        """
        import pandas as pd

        if signals is None:
            signals = [s for s in self.signals if self._ds[s].ndim <= 2]
        chans = select_channels(self._ds, signals)
        df = pd.DataFrame({c.name: c.values for c in chans},
                          index=pd.Index(self.time, name="time"))
        df.attrs["units"] = {c.name: c.unit for c in chans}
        return df

    def metrics(self, **kw: Any) -> dict:
        """Compute the fault metrics of :func:`mmcsim.results.metrics.run_metrics`.

        Parameters
        ----------
        **kw
            Passed to :func:`~mmcsim.results.metrics.run_metrics` (windows, thresholds).

        Returns
        -------
        dict
        """
        check_signals(self.signals, "metrics", self._source)
        return run_metrics(self._ds, **kw)

    def summary(self) -> str:
        """One line: scenario, method, model, status and the key figures."""
        cfg = self.config
        name = cfg.get("name", self._ds.attrs.get("scenario", "run"))
        method = cfg.get("control", {}).get("method", "?")
        model = cfg.get("sim", {}).get("model", "?")
        head = f"{name} ({method_title(method)}, {model}, {self.stop_time:.3g} s simulated)"
        if self.tripped:
            state = f"TRIPPED at {self.stop_time:.3f} s: {self.trip_cause}"
        else:
            state = self.status
        try:
            m = self.metrics()
            figs = (f"peak |E_u->l| {m['peak_E_ul_rel']:.3f}, |E_a->b| {m['peak_E_ab_rel']:.3f}, "
                    f"|E_a->c| {m['peak_E_ac_rel']:.3f} pu of E_arm,n; "
                    f"v_SM {m['v_sm_min_pu']:.2f}..{m['v_sm_max_pu']:.2f} pu")
            if not math.isnan(m["recovery_time_s"]):
                figs += f"; recovered {m['recovery_time_s']:.2f} s after clearance"
        except (KeyError, ValueError):
            figs = ""
        return f"{head}: {state}" + (f"; {figs}" if figs else "")

    # --- plots ----------------------------------------------------------------------------
    def plot(self, kind: str = "summary", ax=None, **kw: Any) -> Figure:
        """Draw a figure of the run (delegates to :func:`mmcsim.plots.plot_result`).

        Parameters
        ----------
        kind : str
            One of :data:`PLOT_KINDS`: ``summary`` (a seven-panel overview), ``energies``
            (vertical and horizontal), ``vertical``, ``horizontal``, ``udiff0``, ``grid_voltage``,
            ``grid_current``, ``arm_currents``, ``arm_voltages``, ``spread``.
        ax : matplotlib.axes.Axes, optional
            Draw into this axes (single-panel kinds only).
        **kw
            Passed to the plot function of :mod:`mmcsim.plots`.

        Returns
        -------
        matplotlib.figure.Figure
        """
        if kind in PLOT_KINDS:
            check_signals(self.signals, kind, self._source)
        return plots.plot_result(self, kind, ax=ax, **kw)

    def __repr__(self) -> str:
        n = self._ds.sizes.get("time", 0)
        return (f"<Result {self._ds.attrs.get('scenario', '')!s}: {self.status}, {n} samples, "
                f"{len(self.signals)} signals>")

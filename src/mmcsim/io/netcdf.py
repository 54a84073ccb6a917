"""Result files: netCDF-4 through the pure-Python ``h5netcdf`` engine (no system libraries).

:func:`save_result` writes a result dataset atomically (temporary file in the same folder, then
``os.replace``) and stamps it with provenance attributes:

- ``mmcsim_version``: the package version;
- ``dependency_versions``: JSON object of the versions of Python, numpy, scipy, numba, xarray,
  h5netcdf, h5py and matplotlib;
- ``config_json`` (already in every result, :mod:`mmcsim.io.dataset`): the resolved
  configuration;
- ``created_utc``: ISO-8601 creation time (kept if already present).

Boolean attributes are stored as integers (netCDF has no boolean type).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
from importlib import metadata
from pathlib import Path

import numpy as np
import xarray as xr

from mmcsim import __version__
from mmcsim.io._atomic import atomic_path
from mmcsim.io.dataset import as_dataset, check_result

ENGINE = "h5netcdf"
_DEPENDENCIES = ("numpy", "scipy", "numba", "xarray", "h5netcdf", "h5py", "matplotlib")


def dependency_versions() -> dict[str, str]:
    """Versions of Python and the numerical dependencies (``"missing"`` if not installed)."""
    out = {"python": platform.python_version()}
    for name in _DEPENDENCIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


def provenance_attrs(ds: xr.Dataset | None = None) -> dict[str, str]:
    """Attributes identifying how a result was produced (see the module docstring).

    Parameters
    ----------
    ds : xarray.Dataset, optional
        The result; its ``created_utc`` is kept if present.

    Returns
    -------
    dict
    """
    attrs = {
        "mmcsim_version": __version__,
        "dependency_versions": json.dumps(dependency_versions(), sort_keys=True),
    }
    if ds is None or "created_utc" not in ds.attrs:
        attrs["created_utc"] = _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()
    return attrs


def _clean_attrs(attrs: dict) -> dict:
    out = {}
    for k, v in attrs.items():
        if isinstance(v, (bool, np.bool_)):
            out[k] = int(v)
        elif v is None:
            out[k] = ""
        elif isinstance(v, (dict, list, tuple)) and not (
                isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v)):
            out[k] = json.dumps(v, default=str)
        else:
            out[k] = v
    return out


def prepare_for_netcdf(ds: xr.Dataset) -> xr.Dataset:
    """Copy of ``ds`` with provenance attributes and netCDF-safe attribute types.

    Parameters
    ----------
    ds : xarray.Dataset
        A result dataset.

    Returns
    -------
    xarray.Dataset
        A shallow copy (the data are shared).
    """
    out = ds.copy(deep=False)
    out.attrs = _clean_attrs({**ds.attrs, **provenance_attrs(ds)})
    for name in out.variables:
        out[name].attrs = _clean_attrs(dict(out[name].attrs))
    return out


def save_result(ds: xr.Dataset, path: str | os.PathLike, compress: bool = True) -> Path:
    """Write a result dataset to a netCDF-4 file atomically.

    Parameters
    ----------
    ds : Result or xarray.Dataset
        The result (e.g. from ``Scenario.run``).
    path : path-like
        Target file (conventionally ``result.nc``); parent folders are created.
    compress : bool
        zlib-compress the float variables (level 4, lossless).

    Returns
    -------
    pathlib.Path
        The written path. If writing fails the target is left untouched.
    """
    out = prepare_for_netcdf(as_dataset(ds))
    encoding = {}
    if compress:
        for name, var in out.data_vars.items():
            if var.dtype.kind in "fiu" and var.ndim >= 1 and var.size > 1:
                encoding[name] = {"zlib": True, "complevel": 4}
    with atomic_path(path) as tmp:
        out.to_netcdf(tmp, engine=ENGINE, encoding=encoding, invalid_netcdf=False)
    return Path(path)


def load_result(path: str | os.PathLike) -> xr.Dataset:
    """Load a result file fully into memory (the file is closed on return).

    Parameters
    ----------
    path : path-like
        A file written by :func:`save_result`.

    Returns
    -------
    xarray.Dataset

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    IsADirectoryError
        If it is a folder.
    ValueError
        If the path is not a regular file (:func:`mmcsim.io.paths.input_file`), the file is
        not a readable netCDF-4 file (truncated, another format), holds no time samples or
        is not laid out as a result (:func:`mmcsim.io.dataset.check_result`: time running
        backwards, a damaged configuration attribute): one line naming the file.
    """
    from mmcsim.io.paths import input_file

    path = input_file(path, "result file")
    try:
        # phony_dims: a plain HDF5 file (no netCDF dimensions) opens without a warning, and
        # is refused below for what it lacks
        ds = xr.load_dataset(path, engine=ENGINE, phony_dims="sort")
    except (OSError, ValueError, KeyError, TypeError, RuntimeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"{path}: not a readable mmcsim result (netCDF-4) file, e.g. "
                         f"truncated or of another format: {type(exc).__name__}: "
                         f"{first[:200]}") from None
    if "time" not in ds.dims or ds.sizes["time"] == 0:
        raise ValueError(f"{path}: the result holds no time samples (an empty or foreign "
                         "netCDF file): nothing to plot or export")
    for dim in ("phase", "arm"):
        if dim in ds.coords and ds[dim].dtype == object:
            ds = ds.assign_coords({dim: ds[dim].values.astype(str)})
    check_result(ds, str(path))
    return ds

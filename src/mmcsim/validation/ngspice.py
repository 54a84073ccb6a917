"""ngspice in batch mode through ``subprocess``, and its binary raw file read back.

ngspice is not a Python dependency: it is the Debian/Ubuntu package ``ngspice`` (``apt-get
install ngspice``; Homebrew and conda-forge have it too). :func:`ngspice_path` finds it on
``PATH``; :func:`run_ngspice` runs a netlist with ``ngspice -b`` (its control block writes a
binary raw file) and :func:`read_raw` reads that file (the format of SPICE3/ngspice: a text
header naming the vectors, then the points as float64, one row per time point).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np


class NgspiceError(RuntimeError):
    """ngspice is missing, failed, or wrote no usable output."""


def ngspice_path() -> str | None:
    """Path of the ``ngspice`` executable on ``PATH``, or None."""
    return shutil.which("ngspice")


def ngspice_version() -> str:
    """First line of ``ngspice --version`` that names the version (e.g. ``ngspice-39``)."""
    exe = ngspice_path()
    if exe is None:
        raise NgspiceError("ngspice is not on PATH (Debian/Ubuntu: apt-get install ngspice)")
    out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=60,
                         check=False).stdout
    for line in out.splitlines():
        if "ngspice-" in line:
            return line.strip(" *")
    return out.strip().splitlines()[0] if out.strip() else "unknown"


def read_raw(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Vectors of an ngspice binary raw file (real data, one plot).

    Parameters
    ----------
    path : path-like
        The raw file (``ngspice -b -r FILE``).

    Returns
    -------
    dict of str to ndarray
        Vector name (as ngspice writes it, lower case: ``time``, ``v(node)``,
        ``i(source)``) to its values at every written point.

    Raises
    ------
    NgspiceError
        If the file is not a real binary raw file.
    """
    data = Path(path).read_bytes()
    marker = b"Binary:\n"
    at = data.find(marker)
    if at < 0:
        raise NgspiceError(f"{path}: not a binary raw file (no 'Binary:' section)")
    header = data[:at].decode("ascii", errors="replace").splitlines()
    n_vars = n_points = None
    names: list[str] = []
    flags = ""
    in_vars = False
    for line in header:
        if line.startswith("Flags:"):
            flags = line.split(":", 1)[1].strip()
        elif line.startswith("No. Variables:"):
            n_vars = int(line.split(":", 1)[1])
        elif line.startswith("No. Points:"):
            n_points = int(line.split(":", 1)[1])
        elif line.startswith("Variables:"):
            in_vars = True
        elif in_vars and line.strip():
            parts = line.split()
            names.append(parts[1].lower())
    if n_vars is None or n_points is None or len(names) != n_vars or "complex" in flags:
        raise NgspiceError(f"{path}: unreadable raw header (flags {flags!r}, {n_vars} "
                           f"variables, {len(names)} names, {n_points} points)")
    body = np.frombuffer(data, dtype="<f8", offset=at + len(marker))
    n_full = body.size // n_vars
    values = body[: n_full * n_vars].reshape(n_full, n_vars)
    return {name: values[:, i].copy() for i, name in enumerate(names)}


def run_ngspice(netlist: str, folder: str | os.PathLike, raw: str, name: str = "circuit",
                timeout: float = 3600.0) -> tuple[dict[str, np.ndarray], dict]:
    """Run a netlist with ngspice in batch mode and read the raw file it writes.

    Parameters
    ----------
    netlist : str
        The netlist; its control block writes ``raw`` (binary) in the working folder.
    folder : path-like
        Existing folder: ngspice's working folder, for ``<name>.cir``, ``<name>.log`` and
        ``raw``.
    raw : str
        Name of the raw file the netlist writes.
    name : str
        Base name of the netlist and log files.
    timeout : float
        Seconds after which ngspice is stopped.

    Returns
    -------
    vectors : dict of str to ndarray
        :func:`read_raw` of the output.
    info : dict
        ``wall_s`` (ngspice's wall time), ``version``, ``log`` (path of ngspice's output),
        ``points`` (time points of its integration, from its output).

    Raises
    ------
    NgspiceError
        If ngspice is not on PATH, fails, times out, or reports an error.
    """
    exe = ngspice_path()
    if exe is None:
        raise NgspiceError("ngspice is not on PATH (Debian/Ubuntu: apt-get install ngspice)")
    folder = Path(folder)
    cir, log = folder / f"{name}.cir", folder / f"{name}.log"
    raw = folder / raw
    cir.write_text(netlist)
    if raw.exists():
        raw.unlink()
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([exe, "-b", cir.name], cwd=folder,
                              capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired as e:
        raise NgspiceError(f"ngspice did not finish {cir} within {timeout:g} s") from e
    wall = time.perf_counter() - t0
    log.write_text(proc.stdout + proc.stderr)
    text = (proc.stdout + proc.stderr).lower()
    bad = [ln for ln in text.splitlines()
           if "error" in ln or "timestep too small" in ln or "singular" in ln]
    if proc.returncode != 0 or bad or not raw.exists():
        shown = "; ".join(bad[:3]) or f"exit code {proc.returncode}"
        raise NgspiceError(f"ngspice failed on {cir}: {shown} (output in {log})")
    points = -1
    for ln in text.splitlines():
        if ln.strip().startswith("no. of data rows"):
            points = int(ln.split(":")[1])
    return read_raw(raw), {"wall_s": wall, "version": ngspice_version(), "log": str(log),
                           "points": points}

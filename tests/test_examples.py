"""The runnable examples under examples/ run in their short form (--short)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = {
    "rated_point.py": ["rated_point.png", "rated_point.nc"],
    "singular_sag.py": ["singular_sag.png", "singular_sag_metrics.csv"],
    "export_comtrade.py": ["internal_D_2013_bin.cfg", "internal_D_2013_bin.dat",
                           "internal_D_1999_ascii.cfg", "internal_D_energies.csv"],
    # --out is the figure file here (default: the documentation figure in the repository)
    "plot_conditioning.py": ["conditioning.png"],
    "tutorial_sag_to_survival_map.py": ["sweep/results.csv", "sweep/map_V_phase_C.png",
                                        "sweep/map_summary.csv"],
    "plot_transients.py": ["transients_internal_D_m4.png"],
    "method5_internal_sag.py": ["method5_internal_sag.png", "method5_internal_sag_metrics.csv"],
    "own_method.py": ["own_method.png", "own_method_metrics.csv"],
}
#: Examples whose --out is one file rather than a folder.
FILE_OUT = {"plot_conditioning.py": "conditioning.png"}


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_example_runs_short(name, tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    repo_figures = {p: p.stat().st_mtime_ns for p in (ROOT / "docs" / "figures").glob("*")}
    out = tmp_path / FILE_OUT[name] if name in FILE_OUT else tmp_path
    r = subprocess.run([sys.executable, str(ROOT / "examples" / name), "--short", "--out",
                        str(out)], capture_output=True, text=True, env=env,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    for f in EXAMPLES[name]:
        assert (tmp_path / f).is_file() and (tmp_path / f).stat().st_size > 0, f
    assert "wrote" in r.stdout
    # nothing is written into the repository's figures
    assert {p: p.stat().st_mtime_ns for p in (ROOT / "docs" / "figures").glob("*")} == \
        repo_figures

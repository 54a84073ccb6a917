"""Heavy check (marker ``slow``): the full comparison on the arm-averaged model.

``docs/reproduction.md`` states that the arm-averaged model gives the same outcome as the
per-submodule model in every one of the 52 cells. This reruns the averaged comparison (about
30 s on the 2-core reference machine) and compares its outcomes with the committed
per-submodule table ``docs/reproduction/comparison.csv``. Run with ``python -m pytest -m slow``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from mmcsim.studies.reproduce import reproduce

COMMITTED = Path(__file__).resolve().parents[1] / "docs" / "reproduction" / "comparison.csv"


@pytest.mark.slow
def test_averaged_outcomes_match_the_committed_submodule_table(tmp_path):
    rows = reproduce(tmp_path, model="averaged", jobs=2, progress=False, figures=False)
    ref = {(r["scenario"], int(r["method"])): r for r in csv.DictReader(open(COMMITTED))}
    assert len(rows) == len(ref) == 52
    for r in rows:
        c = ref[(r["scenario"], r["method"])]
        assert r["sim_outcome"] == c["sim_outcome"], (r["scenario"], r["method"])
        if r["sim_outcome"] == "trip":
            assert abs(r["trip_after_fault_s"] - float(c["trip_after_fault_s"])) < 0.08
    agree = sum(bool(r["outcome_agrees"]) for r in rows)
    assert agree == 35

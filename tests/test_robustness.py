"""The claims of the paper as data, and the robustness study built on the sweep machinery."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from mmcsim.studies.claims import CLAIMS, claim_table, classify
from mmcsim.studies.reproduce import run_matrix
from mmcsim.sweep.robustness import PARAMETERS, cell_label, design, robustness_study, summarise


def test_every_comparison_cell_is_claimed_once_or_more():
    cells = set(run_matrix(None))
    claimed = {c for cl in CLAIMS for c in cl.cells}
    assert len(cells) == 52 and claimed == cells


def _m(outcome, t_trip=math.nan):
    return {"status": "tripped" if outcome == "trips" else "completed",
            "tripped": outcome == "trips", "trip_time_s": t_trip,
            "sustained_drift": outcome == "drifts"}


def test_the_paper_outcome_of_every_claimed_cell_satisfies_its_claims():
    """The two encodings of Section VI agree: each claimed cell's reported outcome
    (studies.outcomes, the comparison's reading) shows what every claim on it asserts."""
    from mmcsim.studies.outcomes import paper_outcome

    t0 = 0.5
    for cl in CLAIMS:
        for scen, m in cl.cells:
            ref = paper_outcome(scen, m)
            assert ref is not None, (cl.key, scen, m)
            lo, hi = ref.trip_window_s or (0.25, 0.25)  # a trip inside the reported window
            metrics = {**_m(ref.outcome, t0 + 0.5 * (lo + hi)), "scenario": scen, "method": m}
            assert cl.cell_holds(metrics, t0), (cl.key, scen, m, ref.outcome)
            if cl.outcome == "trips":  # the same reported window
                assert ref.trip_window_s == cl.trip_window_s, (cl.key, scen, m)


def test_a_claim_holds_only_when_every_cell_shows_its_outcome():
    rows = [{"scenario": s, "method": 0, **_m("trips", 0.7)} for s in ("ac_C", "ac_D", "ac_E")]
    rows.append({"scenario": "ac_F", "method": 0, **_m("survives")})
    t = claim_table(rows, 0.5)["m0_trips_ac_CF"]
    assert t == {"holds": False, "cells_holding": 3, "cells": 4, "failing": ["ac_F/m0"]}
    rows[-1].update(_m("trips", 0.9))
    assert claim_table(rows, 0.5)["m0_trips_ac_CF"]["holds"] is True
    # a missing cell: not judged
    assert claim_table(rows[:2], 0.5)["m0_trips_ac_CF"]["holds"] is None


def test_trip_window_and_ride():
    m2 = [{"scenario": f"internal_{x}", "method": 2, **_m("trips", 0.5 + 0.05)} for x in "CDEFG"]
    assert claim_table(m2, 0.5)["m2_trips_internal_100ms"]["holds"] is True
    m2[0].update(trip_time_s=0.5 + 0.15)  # 150 ms after inception: outside the window
    t = claim_table(m2, 0.5)["m2_trips_internal_100ms"]
    assert t["holds"] is False and t["failing"] == ["internal_C/m2"]
    ride = [{"scenario": f"internal_{x}", "method": 0, **_m("drifts")} for x in "CDEFG"]
    assert claim_table(ride, 0.5)["m0_manages_internal"]["holds"] is True  # drift = rides


def test_classification_thresholds():
    assert classify(0.95) == "holds robustly"
    assert classify(0.5) == "holds only in a region"
    assert classify(0.05) == "does not hold in this model"


def test_design_is_a_seeded_latin_hypercube_starting_at_the_default():
    d = design(41, seed=3)
    assert d[0] == {} and design(41, seed=3) == d and design(41, seed=4) != d
    for p in PARAMETERS:
        sec, _, name = p.key.partition(".")
        vals = [c[sec][name] for c in d[1:]]
        if p.kind == "choice":
            assert set(vals) == set(p.choices)
            continue
        x = np.array(vals, float)
        assert np.all((x >= p.lo) & (x <= p.hi))
        u = np.log(x / p.lo) / np.log(p.hi / p.lo) if p.kind == "log" else (x - p.lo) / (
            p.hi - p.lo)
        # one sample in each of the 40 strata of [0, 1): the Latin-hypercube property
        assert sorted(np.floor(u * 40).astype(int)) == list(range(40))


def test_study_applies_cell_then_configuration():
    st = robustness_study(3, seed=1, scenarios=["ac_C", "internal_D_dev10"])
    assert st.axes["set.cell"] == ["ac_C/m0", "ac_C/m1", "ac_C/m2", "ac_C/m3", "ac_C/m4",
                                   "internal_D_dev10/m4"]
    pts = st.points()
    assert len(pts) == 3 * 6 and all(p.error == "" for p in pts)
    cfg = st.sets["set.config"]["c002"]["control"]
    p = next(p for p in pts if p.values == {"set.config": "c002",
                                           "set.cell": "internal_D_dev10/m4"})
    sc = p.scenario
    assert sc["control"]["method"] == 4 and sc["name"] == "internal_D_dev10"
    assert sc["params"]["arm_z_dev"] != [0.0] * 6
    for k, v in cfg.items():
        assert sc["control"][k] == v
    # the default configuration leaves the cell as the comparison runs it
    p0 = next(p for p in pts if p.values == {"set.config": "c000", "set.cell": "ac_C/m2"})
    assert p0.scenario["control"]["I_sum_max"] == 0.5


def test_summarise_a_finished_sweep(tmp_path):
    """Aggregation on a hand-made table: two configurations, the AC-grid Method 0 cells."""
    cells = [cell_label(f"ac_{x}", 0) for x in "CDEFG"]
    study = {"axes": {"set.config": ["c000", "c001"], "set.cell": cells}, "base": {},
             "sets": {"set.config": {"c000": {}, "c001": {"control": {"I_sum_max": 0.3}}}}}
    (tmp_path / "study.json").write_text(json.dumps(study))
    cols = ["index", "run_id", "set.config", "set.cell", "status", "tripped", "trip_time_s",
            "sustained_drift", "outcome", "trip_delay_s", "error"]
    lines = [",".join(cols)]
    i = 0
    for c in ("c000", "c001"):
        for cell in cells:
            g = cell.startswith("ac_G")
            trip = not g and not (c == "c001" and cell.startswith("ac_F"))
            lines.append(",".join(str(x) for x in (
                i, f"{i:016x}", c, cell, "tripped" if trip else "completed",
                "true" if trip else "false", 0.8 if trip else "", "true" if g else "false",
                "trips" if trip else ("drifts" if g else "survives"), 0.3 if trip else "", "")))
            i += 1
    (tmp_path / "results.csv").write_text("\n".join(lines) + "\n")
    s = summarise(tmp_path, figure=False)
    rows = {r["claim"]: r for r in s["claims"]}
    assert rows["m0_trips_ac_CF"]["fraction_holds"] == 0.5
    assert rows["m0_trips_ac_CF"]["failing_configurations"] == "c001"
    assert rows["m0_drifts_ac_G"]["fraction_holds"] == 1.0
    assert rows["m0_drifts_ac_G"]["verdict"] == "holds robustly"
    cfg = {r["config"]: r for r in s["configs"]}
    assert (cfg["c000"]["agree"], cfg["c000"]["of"]) == (5, 5)
    assert (cfg["c001"]["agree"], cfg["c001"]["of"]) == (4, 5)
    assert cfg["c001"]["control.I_sum_max"] == 0.3
    assert (tmp_path / "claims.csv").is_file() and (tmp_path / "configs.csv").is_file()


@pytest.mark.slow
def test_robustness_study_reproduces_the_committed_claims_table(tmp_path):
    """The full study (docs/reproduction/robustness/, about 15 min on 2 cores) again."""
    import csv
    from pathlib import Path

    from mmcsim.sweep.runner import run_sweep

    ref_dir = Path(__file__).resolve().parents[1] / "docs" / "reproduction" / "robustness"
    meta = json.loads((ref_dir / "study.json").read_text())
    n = len(meta["axes"]["set.config"])
    run_sweep(robustness_study(n), tmp_path, n_jobs=2, progress=False)
    summarise(tmp_path, figure=False)
    with (ref_dir / "claims.csv").open() as a, (tmp_path / "claims.csv").open() as b:
        assert list(csv.DictReader(a)) == list(csv.DictReader(b))


def test_the_paper_reports_nothing_for_method_5():
    from mmcsim.studies.outcomes import agreement, paper_outcome

    for s, _ in run_matrix(None):
        assert paper_outcome(s, 5) is None
        assert agreement(_m("trips", 0.6), s, 5, 0.5)["outcome_agrees"] is None


def test_cli_robustness_writes_the_claims_table(tmp_path, capsys):
    """``mmcsim reproduce --robustness N``: the study on a subset, its tables and the guards."""
    from mmcsim import cli

    out = tmp_path / "rb"
    rc = cli.main(["reproduce", "--robustness", "2", "--scenarios", "ac_G", "--out", str(out),
                   "--jobs", "1", "--quiet", "--no-figures"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "10 runs (2 configurations x 5 cells, averaged)" in text
    rows = {r["claim"]: r for r in csv.DictReader(open(out / "claims.csv"))}
    # the claim on ac_G/m0 alone is judged in both configurations, the others are not run
    assert rows["m0_drifts_ac_G"]["configurations"] == "2"
    assert rows["m0_trips_ac_CF"]["verdict"] == "not judged (cells not run)"
    assert (out / "configs.csv").is_file() and not (out / "claims.png").exists()
    for argv, needle in ((["--robustness", "0"], "'--robustness' = 0"),
                         (["--seed", "3"], "'--seed' is not allowed without --robustness"),
                         (["--robustness", "2", "--methods", "4"], "'--methods'")):
        assert cli.main(["reproduce", "--out", str(tmp_path / "x"), *argv]) == 2
        assert needle in capsys.readouterr().err


def test_a_claim_asserts_an_outcome_of_the_vocabulary():
    from mmcsim.studies.claims import Claim

    with pytest.raises(ValueError, match="'survive' is not allowed"):
        Claim("x", "a misspelt outcome", ("ac_C",), (4,), "survive")

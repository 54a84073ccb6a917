"""Issue 10, class 3: memory, size and time are estimated before anything is allocated."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mmcsim import cli
from mmcsim.studies.paper import paper_scenario


def _no_work(*a, **k):
    raise AssertionError("the work started: a refusal must come before any simulation or "
                         "export")


def _quick_refusal(argv, capsys, *needles):
    """Run a command that must be refused before any work: no simulation, no export stream.

    "Quick" is checked by what runs, not by the wall clock (a loaded machine is slow, a
    refusal that starts the simulation is wrong at any speed).
    """
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("mmcsim.studies.scenario.simulate", _no_work)
        mp.setattr("mmcsim.io.comtrade.resampled_chunks", _no_work)
        mp.setattr("mmcsim.io.csv.resampled_chunks", _no_work)
        rc = cli.main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert "\n" not in err and "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)
    return err


def test_a_huge_t_end_is_refused_with_its_estimate(tmp_path, capsys):
    err = _quick_refusal(["run", "ac_C", "--set", "sim.t_end=1e6", "--out",
                          str(tmp_path / "o"), "-q"], capsys,
                         "TB of memory", "--allow-large", "sim.t_end")
    assert "Unable to allocate" not in err and not (tmp_path / "o").exists()


def test_t_end_1000_in_a_file_is_refused(tmp_path, capsys, monkeypatch):
    from mmcsim.studies.scenario import Scenario

    # without the check this run would allocate ~10 GB: fail at once instead
    monkeypatch.setattr(Scenario, "run", lambda *a, **k: pytest.fail("the run started"))
    f = tmp_path / "long.toml"
    f.write_text("[sim]\nt_end = 1000\n")
    _quick_refusal(["run", str(f), "--out", str(tmp_path / "o"), "-q"], capsys,
                   "would need", "GB of memory")


def test_allow_large_lifts_the_limits():
    from mmcsim.studies import budget

    sc = paper_scenario("ac_C", model="averaged").with_(sim={"t_end": 1e5})
    with pytest.raises(budget.BudgetError, match="allow_large"):
        budget.check_scenario(sc)
    est = budget.check_scenario(sc, allow_large=True)
    assert est.memory_bytes > 1e11
    budget.check(est, limits={"memory_gb": 1e6, "file_gb": 1e6, "wall_time_s": 1e9})


def test_the_estimate_follows_the_engine_layout(result):
    from mmcsim.io.netcdf import load_result
    from mmcsim.sim.signals import RECORD_ROW
    from mmcsim.studies import budget

    ds = load_result(result)
    sc = paper_scenario("ac_C", model="averaged", rec_dt=5e-4)
    n_rec = round(0.06 / sc.sim.dt) // round(5e-4 / sc.sim.dt) + 1
    # every rec_dt from t = 0 to t_end inclusive (the last row is the state at the stop)
    assert ds.sizes["time"] == n_rec
    assert budget.n_columns() == RECORD_ROW.size
    est = budget.estimate_run(0.06, sc.sim.dt, 5e-4, "averaged", 433)
    assert est.memory_bytes == pytest.approx(budget.PEAK_FACTOR * n_rec * budget.n_columns() * 8)
    # time: one table of measured real-time factors; the submodule model grows with N
    t_avg = budget.run_seconds(3.0, 20e-6, "averaged", 433)
    t_sub = budget.run_seconds(3.0, 20e-6, "submodule", 433)
    assert t_avg == pytest.approx(3.0 / budget.COST["averaged"]["realtime"])
    assert t_sub == pytest.approx(3.0 / budget.COST["submodule"]["realtime"])
    # the cost against N follows the measured one (docs/benchmarks.md: 0.772 us per step at
    # N = 433, 1.327 us at N = 1000)
    assert budget.run_seconds(3.0, 20e-6, "submodule", 1000) / t_sub == pytest.approx(
        1.327 / 0.772, rel=0.06)


def test_submodule_state_counts_for_a_huge_N():
    from mmcsim.studies import budget

    est = budget.estimate_run(0.1, 20e-6, 1e-3, "submodule", 10**9)
    assert est.memory_bytes > 6 * 10**9 * 8
    with pytest.raises(budget.BudgetError):
        budget.check(est)


def _no_streaming(*a, **k):
    raise AssertionError("the export started: without the check it would write ~37 GB")


def test_export_at_1e9_hz_is_refused_quickly(result, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("mmcsim.io.comtrade.resampled_chunks", _no_streaming, raising=False)
    monkeypatch.setattr("mmcsim.io.csv.resampled_chunks", _no_streaming, raising=False)
    err = _quick_refusal(["export", str(result), "--format", "comtrade", "--rate", "1e9",
                          "--out", str(tmp_path / "x")], capsys, "GB on disk", "--rate")
    assert "samples" in err
    assert not list(tmp_path.iterdir())
    _quick_refusal(["export", str(result), "--format", "csv", "--rate", "1e9", "--out",
                    str(tmp_path / "x.csv")], capsys, "CSV export")


@pytest.mark.parametrize("fmt", ["comtrade", "csv"])
def test_export_chooses_and_checks_each_export_once(result, tmp_path, monkeypatch, fmt):
    """``mmcsim export`` of two results: every export's channels are chosen and its size is
    checked once (all before the first file is written), and the writers use what was
    prepared."""
    import shutil

    import mmcsim.io.export as export

    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(result, other / "result.nc")
    calls = {"select": 0, "check": 0}

    def counted(name, fn):
        def wrapper(*a, **k):
            calls[name] += 1
            return fn(*a, **k)
        return wrapper

    monkeypatch.setattr(export, "select_channels", counted("select", export.select_channels))
    monkeypatch.setattr(export, "check", counted("check", export.check))
    assert cli.main(["export", str(result), str(other / "result.nc"), "--format", fmt,
                     "--signals", "u_g,i_dc", "--out", str(tmp_path / "x") + "/"]) == 0
    assert calls == {"select": 2, "check": 2}


@pytest.mark.parametrize("fmt", ["ASCII", "BINARY", "BINARY32"])
def test_streamed_comtrade_equals_the_whole_file(result, tmp_path, monkeypatch, fmt):
    import mmcsim.io._chunks as chunks
    from mmcsim.io.comtrade import write_comtrade
    from mmcsim.io.netcdf import load_result

    ds = load_result(result)
    kw = {"signals": "u_g,i_arm:ua,U0dc", "rate": 12345.0, "data_format": fmt}
    write_comtrade(ds, tmp_path / "whole", **kw)
    monkeypatch.setattr(chunks, "CHUNK", 7)
    monkeypatch.setattr(chunks.resampled_chunks, "__defaults__", (7,))
    write_comtrade(ds, tmp_path / "blocks", **kw)
    for ext in (".cfg", ".dat", ".hdr"):
        assert (tmp_path / f"whole{ext}").read_bytes() == (tmp_path / f"blocks{ext}").read_bytes()


def test_streamed_csv_equals_the_in_memory_resampling(result, tmp_path, monkeypatch):
    import mmcsim.io._chunks as chunks
    from mmcsim.io.csv import write_signals_csv
    from mmcsim.io.netcdf import load_result
    from mmcsim.io.signals import resample, select_channels

    ds = load_result(result)
    monkeypatch.setattr(chunks.resampled_chunks, "__defaults__", (5,))
    p = write_signals_csv(ds, tmp_path / "s.csv", signals="i_s,U0dc", rate=7000.0)
    chans = select_channels(ds, "i_s,U0dc")
    tt, vals = resample(ds["time"].values, np.vstack([c.values for c in chans]), 7000.0)
    rows = Path(p).read_text().splitlines()
    assert len(rows) == tt.size + 1
    last = rows[-1].split(",")
    assert float(last[0]) == pytest.approx(tt[-1]) and float(last[1]) == pytest.approx(
        vals[0, -1], rel=1e-8)


def test_sweep_dry_run_with_1e8_points_returns_at_once(tmp_path, capsys, monkeypatch):
    import mmcsim.sweep.study as study

    expand = study.expand_range

    def bounded(key, spec):  # without the count check: fail instead of building 1e9 values
        assert spec.get("num", 0) <= 10**6, "a huge axis was expanded"
        return expand(key, spec)

    monkeypatch.setattr(study, "expand_range", bounded)
    monkeypatch.setattr(study.Study, "points", lambda self: pytest.fail("points were built"))
    f = tmp_path / "huge.toml"
    f.write_text('[study]\nname = "huge"\n[axes]\n'
                 '"fault.V" = { start = 0.0, stop = 1.0, num = 10000 }\n'
                 '"op.P" = { start = 0.0, stop = 1.0, num = 10000 }\n')
    _quick_refusal(["sweep", str(f), "--dry-run"], capsys, "100,000,000 grid points",
                   "--allow-large")
    g = tmp_path / "one_axis.toml"
    g.write_text('[axes]\n"fault.V" = { start = 0.0, stop = 1.0, num = 1000000000 }\n')
    _quick_refusal(["sweep", str(g), "--dry-run"], capsys, "grid points")


def test_sweep_runs_are_estimated_before_the_folder_exists(tmp_path):
    from mmcsim.studies import budget
    from mmcsim.sweep.runner import run_sweep
    from mmcsim.sweep.study import study_from_dict

    st = study_from_dict({"base": {"sim": {"t_end": 1e5}}, "axes": {"op.P": [0.5, 0.9]}})
    with pytest.raises(budget.BudgetError, match="largest run"):
        run_sweep(st, tmp_path / "sw", backend="serial", progress=False)
    assert not (tmp_path / "sw").exists()


def test_reproduce_is_estimated_before_its_folder_exists(tmp_path, capsys):
    out = tmp_path / "rep"
    _quick_refusal(["reproduce", "--model", "averaged", "--scenarios", "ac_C",
                    "--set", "sim.t_end=1e6", "--out", str(out), "--quiet"], capsys,
                   "comparison", "--allow-large")
    assert not out.exists()


def test_allow_large_reaches_the_workers_of_a_sweep_and_of_reproduce(tmp_path, monkeypatch):
    """The budget is checked once, before dispatch, with the caller's allow_large.

    With a default time limit every run exceeds, a sweep or comparison run with
    allow_large=True must run (before the fix each worker re-checked with the defaults and
    recorded an error row: ``--allow-large`` did not reach it); without it, it is refused
    before anything runs.
    """
    from mmcsim.io import budget
    from mmcsim.studies.reproduce import reproduce
    from mmcsim.sweep import run_sweep, study_from_dict

    monkeypatch.setitem(budget.LIMITS, "wall_time_s", 1e-6)
    study = study_from_dict({
        "study": {"name": "tiny", "metrics": ["status"]},
        "base": {"sim": {"model": "averaged", "t_end": 0.05, "rec_dt": 1e-3},
                 "fault": {"kind": "none"}},
        "axes": {"control.method": [4]},
    })
    with pytest.raises(budget.BudgetError):
        run_sweep(study, tmp_path / "refused", backend="serial", progress=False)
    res = run_sweep(study, tmp_path / "s", backend="serial", progress=False, allow_large=True)
    assert res.n_run == 1 and res.n_failed == 0
    with pytest.raises(budget.BudgetError):
        reproduce(tmp_path / "r0", model="averaged", scenarios=["ac_C"], methods=(4,), jobs=1,
                  progress=False, figures=False, overrides={"sim": {"t_end": 0.6}})
    rows = reproduce(tmp_path / "r", model="averaged", scenarios=["ac_C"], methods=(4,),
                     jobs=1, progress=False, figures=False, allow_large=True,
                     overrides={"sim": {"t_end": 0.6}})
    assert len(rows) == 1 and rows[0]["status"] in ("completed", "tripped")

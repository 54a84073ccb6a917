"""Sweeps: study files, identical tables across backends, interrupt/resume, failures, maps."""

from __future__ import annotations

import cmath
import csv
import importlib.util
import io
import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from mmcsim.studies.scenario import Scenario, scenario_from_dict
from mmcsim.sweep import (
    load_results,
    load_study,
    read_table,
    run_sweep,
    study_from_dict,
)
from mmcsim.sweep.study import expand_range

ROOT = Path(__file__).resolve().parents[1]

# 2 methods x 3 retained voltages, 0.4 s averaged runs with a type C sag at 0.1 s, with the
# fixed AC current limit (the hand-derived outcomes below are those of a limit that lets a
# singular Method 0 trip; with the default headroom limiter it drifts, docs/transients.md)
SMALL = {
    "study": {"name": "small", "metrics": ["status", "tripped", "trip_time_s", "trip_cause",
                                           "peak_E_ul_rel", "drift_at_clear_rel",
                                           "sustained_drift", "U0_saturated_s"]},
    "base": {"sim": {"model": "averaged", "t_end": 0.4, "rec_dt": 1e-3},
             "control": {"limiter": "fixed"},
             "fault": {"kind": "bollen", "sag_type": "C", "t_start": 0.1, "t_clear": 0.3}},
    "axes": {"control.method": [0, 4], "fault.V": {"start": 0.0, "stop": 0.5, "num": 3}},
}


def small_study():
    return study_from_dict(SMALL)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted serial sweep: its table text and folder."""
    out = tmp_path_factory.mktemp("serial")
    res = run_sweep(small_study(), out, backend="serial", progress=False)
    assert res.n_run == 6 and res.n_failed == 0
    return res.path.read_text(), out


# ----------------------------------------------------------------------------- study files
def test_example_study_file_parses():
    st = load_study(ROOT / "examples" / "sweep_small.toml")
    assert st.axes == {"control.method": [0, 4], "fault.V": [0.0, 0.25, 0.5]}
    assert st.size == 6 and st.base.sim.t_end == 0.4 and st.base.fault.kind == "bollen"
    assert all(not p.error for p in st.points())


def test_ranges_and_nested_axes(tmp_path):
    assert expand_range("x", {"start": 0, "stop": 1, "num": 3}) == [0.0, 0.5, 1.0]
    assert expand_range("x", {"start": 0, "stop": 360, "num": 4, "endpoint": False}) == [
        0.0, 90.0, 180.0, 270.0]
    assert expand_range("m", {"start": 0, "stop": 4, "step": 2}) == [0, 2, 4]
    assert expand_range("x", {"start": 0.1, "stop": 0.3, "step": 0.1}) == [0.1, 0.2, 0.3]
    f = tmp_path / "s.toml"
    f.write_text(textwrap.dedent("""
        [study]
        name = "nested"
        [axes]
        fault.V = {start = 0.0, stop = 1.0, num = 2}
        op.P = [0.5, 0.9]
        "params.arm_z_dev" = ["none", "dev5"]
    """))
    st = load_study(f)
    assert list(st.axes) == ["fault.V", "op.P", "params.arm_z_dev"] and st.size == 8
    p = st.points()[-1]
    assert p.scenario["params"]["arm_z_dev"] == [-0.05, -0.01, 0.02, 0.03, 0.015, 0.025]
    assert p.scenario["op"]["P"] == 0.9


@pytest.mark.parametrize("axes, match", [
    ({"fault.VV": [0.1]}, r"section \[fault\] has no field 'VV'"),
    ({"plant.P": [0.1]}, "unknown axis 'plant.P'"),
    ({"fault.V": {"start": 0, "stop": 1}}, "exactly one of 'num' or 'step'"),
    ({"fault.V": {"start": 0, "stop": 1, "num": 2, "nmu": 3}}, r"unknown range key\(s\) \['nmu'\]"),
])
def test_bad_study_named(axes, match):
    with pytest.raises(ValueError, match=match):
        study_from_dict({"study": {"name": "bad"}, "axes": axes})


def test_unknown_metric_and_table_named():
    with pytest.raises(ValueError, match=r"unknown metric\(s\) \['peak'\]"):
        study_from_dict({"study": {"metrics": ["peak"]}, "axes": {"fault.V": [0.0]}})
    with pytest.raises(ValueError, match=r"unknown table\(s\) \['axis'\]"):
        study_from_dict({"axis": {"fault.V": [0.0]}})


@pytest.mark.parametrize("base, axes", [
    ({}, {"op.P": [0.5, 2.0, -0.0, 0.0, 1, 1.0], "control.T_s": [1e-4, 2e-4]}),
    ({"control": {"T_s": 2e-4}}, {"control.T_s": [1e-4, 2e-4], "sim.dt": [2e-5, 3e-5]}),
    ({}, {"sim.T_s": [1e-4, 5e-5], "control.T_s": [1e-4, 5e-5]}),
    ({}, {"fault.kind": ["none", "sequence", "bollen"], "fault.t_start": [0.1, 0.35]}),
    ({}, {"fault.V": [0.0, -0.1, 0.5, "x"], "control.method": [0, 6]}),
    ({}, {"control.method": [6, 5], "params.neutral": ["earthed", "isolated"]}),
    ({}, {"neg_ratio": [0.0, 0.5, -1], "pos_mag": [0.5, 0]}),
    ({"fault": {"kind": "none"}}, {"fault.kind": ["none", "bollen", "sequence"]}),
    ({"op": {"P": 0.0, "Q": 1.0}}, {"op.P": [-0.0, 0.0], "op.Q": [1, 1.0]}),
])
def test_points_parse_only_what_they_change(base, axes):
    # a point is parsed from the fields it changes (changed_overrides); it must give the
    # scenario, or the error, of parsing all its overrides against the study's base
    from mmcsim.sweep.study import changed_overrides

    bollen = {"sim": {"t_end": 0.3}, "fault": {"kind": "bollen", "sag_type": "C",
                                               "t_start": 0.1, "t_clear": 0.2}}
    st = study_from_dict({"base": {**bollen, **base}, "axes": axes}, allow_large=True)
    base_plain = st.base.to_dict()
    n_err = 0
    for p in st.points():
        if p.scenario is None and "axes" in p.overrides:  # the axis value itself is invalid
            n_err += 1
            continue
        assert changed_overrides(p.overrides, base_plain) != p.overrides
        try:
            full = scenario_from_dict(p.overrides, st.base).to_dict()
        except ValueError as exc:
            n_err += 1
            assert p.scenario is None and p.error == f"ValueError: {exc}"
        else:
            assert repr(p.scenario) == repr(full)
    assert n_err < len(st.points())


@pytest.mark.parametrize("base", [
    Scenario().with_(op={"U_g": 0.9}),  # a float where parsing gives a complex
    Scenario().with_(params={"arm_z_dev": [0.01, 0.0, 0.0, 0.0, 0.0, 0.0]}),  # a list
    Scenario().with_(control={"vertical_control": 1}),  # refused by parsing: every point
])
def test_points_of_a_base_built_in_python(base):
    from mmcsim.sweep.study import Study

    st = Study("py", {"op.P": [0.5, 0.6], "neg_ratio": [0.2]}, base=base)
    for p in st.points():
        if "axes" in p.overrides:  # its derived axis did not resolve (the base's error)
            assert p.scenario is None and "vertical_control" in p.error
            continue
        try:
            full = scenario_from_dict(p.overrides, st.base)
        except ValueError as exc:
            assert p.scenario is None and p.error == f"ValueError: {exc}"
        else:
            assert repr(p.resolved) == repr(full) and p.scenario == full.to_dict()


def test_derived_sequence_axes():
    st = study_from_dict({
        "study": {"name": "seq"},
        "base": {"sim": {"t_end": 0.4}, "fault": {"kind": "bollen", "sag_type": "C", "V": 0.2,
                                                   "t_start": 0.1, "t_clear": 0.3}},
        "axes": {"neg_ratio": [0.0, 0.5], "neg_angle_deg": [0.0, 120.0],
                 "frt_current": ["none", 0.94, [0.5, -0.2]]},
    })
    pts = st.points()
    assert len(pts) == 12 and all(not p.error for p in pts)
    for p in pts:
        f = p.scenario["fault"]
        assert f["kind"] == "sequence"
        up, un = complex(*f["u_pos"]), complex(*f["u_neg"])
        assert abs(up - 0.6) < 1e-12  # U+ of the base Bollen C sag at V = 0.2
        # exact constructions: the bounds are rounding bounds, not multiples of a figure
        assert abs(abs(un) / abs(up) - p.values["neg_ratio"]) < 1e-9
        if p.values["neg_ratio"] > 0:
            ang = math.degrees(cmath.phase(un / up)) % 360
            assert abs(ang - p.values["neg_angle_deg"]) < 1e-6
        frt = p.values["frt_current"]
        if frt == "none":
            assert "i_s_pos" not in f
        else:
            want = complex(*frt) if isinstance(frt, list) else complex(frt)
            assert complex(*f["i_s_pos"]) == want
    # at |U-| = 0 every angle is the same scenario: the same run id
    ids = {p.run_id for p in pts if p.values["neg_ratio"] == 0.0}
    assert len(ids) == 3


def test_run_id_stable_and_scenario_roundtrip():
    a = small_study().points()
    rev = dict(SMALL, axes={"fault.V": [0.5, 0.25, 0.0], "control.method": [4, 0]},
               study={"name": "other"})
    b = study_from_dict(rev).points()
    assert {p.run_id for p in a} == {p.run_id for p in b}  # order and name do not matter
    by_vals = {(p.values["control.method"], p.values["fault.V"]): p.run_id for p in a}
    for p in b:
        assert by_vals[(p.values["control.method"], p.values["fault.V"])] == p.run_id
    assert len(set(by_vals.values())) == 6
    for p in a:  # the worker rebuilds exactly the same scenario from the dict
        assert scenario_from_dict(p.scenario).to_dict() == p.scenario
    sc = scenario_from_dict(a[4].scenario)
    assert isinstance(sc, Scenario) and sc.control.method == 4 and sc.fault.V == 0.25


# ----------------------------------------------------------------------------- backends
def test_serial_table_content(reference):
    text, out = reference
    header, rows = read_table(out / "results.csv")
    assert header[:4] == ["index", "run_id", "control.method", "fault.V"]
    assert [r["index"] for r in rows] == [str(i) for i in range(6)]
    df = load_results(out)
    assert list(df["control.method"]) == [0, 0, 0, 4, 4, 4]
    # Hand-derived: Method 0 is singular only where |U+| = |U-|, i.e. at V = 0 of the type C
    # sag (docs/theory.md, section 6), and trips there within a cycle or two (the paper's
    # robust claim); at V = 0.25 and 0.5 its matrix is regular (|U+|^2 - |U-|^2 = V) and
    # Method 4 is regular at every AC-grid sag, so those five runs ride through.
    assert list(df["outcome"]) == ["trips"] + ["survives"] * 5
    assert list(df["status"]) == ["tripped"] + ["completed"] * 5
    assert list(df["tripped"]) == [True] + [False] * 5
    assert 0 < df.iloc[0]["trip_delay_s"] < 0.1  # measured 0.0366 s
    assert df["trip_delay_s"].iloc[1:].isna().all()
    assert (df["error"] == "").all()
    assert (out / "study.json").exists() and (out / "timing.csv").exists()


def test_outcome_classification_by_hand():
    """run_outcome on hand-built rows, in the documented order: a worker error, then a trip
    (whatever else the row says), then a run that ended without completing (solver bound),
    then a sustained drift, else survives."""
    from mmcsim.results.outcomes import run_outcome as outcome_of

    assert outcome_of({"error": "ValueError: x", "tripped": True, "status": ""}) == "error"
    assert outcome_of({"error": "", "tripped": True, "status": "tripped",
                       "sustained_drift": True}) == "trips"
    bound = "numerical or physical bound violated"  # mmcsim.sim.layout.STATUS[3]
    assert outcome_of({"error": "", "tripped": False, "status": bound,
                       "sustained_drift": True}) == "blow-up"
    assert outcome_of({"error": "", "tripped": False, "status": "completed",
                       "sustained_drift": True}) == "drifts"
    assert outcome_of({"error": "", "tripped": False, "status": "completed",
                       "sustained_drift": False}) == "survives"


def test_table_cells_follow_the_csv_convention(reference):
    """Booleans true/false and NaN as an empty cell, as metrics.csv (docs/user-guide.md)."""
    text, _ = reference
    rows = list(csv.DictReader(io.StringIO(text)))
    cells = {c for r in rows for c in r.values()}
    assert not cells & {"True", "False", "nan", "NaN", "None"}
    assert {r["tripped"] for r in rows} <= {"true", "false"}
    assert {r["sustained_drift"] for r in rows} <= {"true", "false"}
    for r in rows:
        assert (r["trip_delay_s"] == "") == (r["tripped"] == "false")
        if r["tripped"] == "false":
            assert r["trip_time_s"] == ""  # NaN metric: empty cell
        else:
            assert float(r["trip_delay_s"]) > 0


def _legacy(text: str) -> str:
    """The same table as the sweep runner wrote it before the convention (True/False/nan)."""
    rows = list(csv.reader(io.StringIO(text)))
    header = rows[0]
    numeric = {"trip_time_s", "peak_E_ul_rel", "drift_at_clear_rel", "U0_saturated_s",
               "trip_delay_s"}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows[1:]:
        w.writerow([{"true": "True", "false": "False"}.get(c, c) if h not in numeric
                    else (c or "nan") for h, c in zip(header, r, strict=True)])
    return buf.getvalue()


def test_resume_normalises_a_legacy_table(reference, tmp_path):
    """A table written with True/False/nan resumes into the same bytes as a fresh sweep."""
    text, _ = reference
    legacy = _legacy(text)
    assert "True" in legacy and "nan" in legacy
    lines = legacy.splitlines(keepends=True)
    (tmp_path / "results.csv").write_text("".join(lines[:3]))  # header + 2 finished runs
    legacy_df = load_results_of_text(tmp_path, legacy)
    res = run_sweep(small_study(), tmp_path, backend="serial", resume=True, progress=False)
    assert (res.n_skipped, res.n_run) == (2, 4)
    assert res.path.read_text() == text
    # load_results reads both conventions into the same frame
    new_df = load_results(tmp_path)
    assert new_df.equals(legacy_df)
    assert new_df["tripped"].dtype == bool and new_df["trip_delay_s"].dtype == float


def load_results_of_text(folder: Path, text: str):
    other = folder / "legacy"
    other.mkdir()
    (other / "results.csv").write_text(text)
    return load_results(other)


def test_progress_bar_only_on_a_terminal(reference, tmp_path, capsys):
    """Default: no bar when stderr is not a tty (as mmcsim run); progress=True forces one."""
    _, out = reference
    folder = tmp_path / "copy"
    shutil.copytree(out, folder)
    assert not sys.stderr.isatty()  # capsys replaces it
    run_sweep(small_study(), folder, backend="serial", resume=True)  # progress=None
    assert capsys.readouterr().err == ""
    run_sweep(small_study(), folder, backend="serial", resume=True, progress=True)
    assert "6/6" in capsys.readouterr().err


@pytest.mark.parametrize("flag", ["--quiet", "-q", "--no-progress"])
def test_quiet_flag_and_alias(flag):
    import argparse

    from mmcsim.cli import map as cmd_map
    from mmcsim.cli import sweep as cmd_sweep

    for mod, argv in ((cmd_sweep, ["s.toml"]), (cmd_map, ["out"])):
        args = mod.add_arguments(argparse.ArgumentParser()).parse_args([*argv, flag])
        assert args.quiet is True
        args = mod.add_arguments(argparse.ArgumentParser()).parse_args(argv)
        assert args.quiet is False


def _pids(folder: Path) -> list[int]:
    with (folder / "timing.csv").open() as fh:
        return [int(r["worker"].rsplit(":", 1)[1]) for r in csv.DictReader(fh)]


def _barrier(folder: str, n: int, parent: int) -> dict:
    """A joblib task: register this process, wait until n processes have registered.

    The wait is on the files, not on the clock: a loaded machine may take long to start the
    second worker, and that is no failure. A task that runs in the test's own process (a
    backend that ignored n_jobs) returns at once, so the test fails instead of waiting forever.
    """
    d = Path(folder)
    (d / str(os.getpid())).touch()
    while os.getpid() != parent and len(list(d.iterdir())) < n:
        time.sleep(0.01)
    return {"pid": os.getpid(), "seen": len(list(d.iterdir()))}


def test_joblib_backend_uses_two_worker_processes(tmp_path):
    """The joblib backend with n_jobs=2 runs tasks in 2 processes at the same time.

    Each task waits until two distinct processes have registered, so the test cannot pass
    unless a second worker picks up a task while the first one is still busy.
    """
    pytest.importorskip("joblib")
    from mmcsim.sweep.runner import _joblib

    tasks = [(str(tmp_path), 2, os.getpid())] * 6
    res = list(_joblib(tasks, n_jobs=2, func=_barrier))
    assert len(res) == 6
    assert len({r["pid"] for r in res}) == 2 and os.getpid() not in {r["pid"] for r in res}
    assert all(r["seen"] == 2 for r in res)


def test_joblib_two_workers_identical(reference, tmp_path):
    pytest.importorskip("joblib")
    text, _ = reference
    res = run_sweep(small_study(), tmp_path, backend="joblib", n_jobs=2, progress=False)
    assert res.n_run == 6
    assert res.path.read_text() == text
    # Which process runs which task is up to loky: a worker that is free takes the next task,
    # so with 6 short runs one process may legitimately run all of them (the other still
    # starting up). Guaranteed here: every run went to a worker process (not this one) and at
    # most n_jobs = 2 of them; the number actually used is recorded. That the backend does use
    # two processes concurrently is shown by test_joblib_backend_uses_two_worker_processes.
    pids = set(_pids(tmp_path))
    print(f"joblib, n_jobs=2: 6 runs in {len(pids)} worker process(es)")
    assert os.getpid() not in pids and 1 <= len(pids) <= 2


def test_dask_local_cluster_identical(reference, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    import dask

    text, _ = reference
    # distributed gives up on a connection after 30 s by default; a loaded machine may take
    # longer to start a worker process, which is no failure of the sweep
    slow_ok = {"distributed.comm.timeouts.connect": "600s",
               "distributed.comm.timeouts.tcp": "600s"}
    with dask.config.set(slow_ok), distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        res = run_sweep(small_study(), tmp_path, client=client, progress=False)
        assert res.backend == "dask" and res.n_run == 6
        # the runs really went to both of the cluster's worker processes: the scheduler
        # assigns the 6 tasks (submitted at once, no dependencies) to the least occupied
        # worker with free slots, so both single-threaded workers get tasks
        pids = set(_pids(tmp_path))
        cluster_pids = set(client.run(os.getpid).values())
        assert os.getpid() not in pids
        assert pids == cluster_pids and len(pids) == 2
    assert res.path.read_text() == text


# ----------------------------------------------------------------------------- interrupt/resume
class Interrupt(Exception):
    pass


def test_interrupt_and_resume(reference, tmp_path):
    text, _ = reference

    def stop_after_two(row, n):
        if n == 2:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_sweep(small_study(), tmp_path, backend="serial", progress=False,
                  on_result=stop_after_two)
    header, rows = read_table(tmp_path / "results.csv")
    assert len(rows) == 2  # both finished runs are on disk
    # a sweep is not silently overwritten
    with pytest.raises(ValueError, match="resume"):
        run_sweep(small_study(), tmp_path, backend="serial", progress=False)
    # a torn last line (killed mid-write: all commas there, a number cut, no newline) is
    # dropped on resume, not taken for a finished run
    fields = text.splitlines()[-1].split(",")
    fields[8] = fields[8][:5]
    with (tmp_path / "results.csv").open("a") as fh:
        fh.write(",".join(fields))
    backend = "joblib" if importlib.util.find_spec("joblib") else "serial"
    res = run_sweep(small_study(), tmp_path, backend=backend, n_jobs=2, resume=True,
                    progress=False)
    assert (res.n_skipped, res.n_run) == (2, 4)
    assert res.path.read_text() == text
    # resuming a finished sweep runs nothing and keeps the table
    res = run_sweep(small_study(), tmp_path, backend="serial", resume=True, progress=False)
    assert res.n_run == 0 and res.path.read_text() == text


def test_kill_and_resume(reference, tmp_path):
    """SIGKILL a sweep process after two runs; --resume completes the same table.

    The sweep process holds still after its second row is on disk and says so with a file;
    only then is it killed. Nothing waits on the clock: the process imports the same mmcsim
    as this test run (so it loads the numba cache the reference sweep wrote), and however
    long it takes on a loaded machine, it is killed at the same point of the sweep.
    """
    import mmcsim

    text, _ = reference
    out, marker = tmp_path / "sweep", tmp_path / "two_rows_on_disk"
    script = textwrap.dedent(f"""
        import signal
        from pathlib import Path
        from mmcsim.sweep import run_sweep, study_from_dict

        def hold_after_two(row, n):  # called after the row is flushed and fsynced
            if n == 2:
                Path({str(marker)!r}).touch()
                while True:
                    signal.pause()  # until SIGKILL

        run_sweep(study_from_dict({SMALL!r}), {str(out)!r}, backend="serial",
                  progress=False, on_result=hold_after_two)
    """)
    package_root = str(Path(mmcsim.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [package_root, *filter(None, [os.environ.get("PYTHONPATH")])]))
    proc = subprocess.Popen([sys.executable, "-c", script], env=env)
    try:
        while not marker.exists():
            assert proc.poll() is None, f"the sweep process ended early (rc {proc.returncode})"
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    table = out / "results.csv"
    n_before = len(read_table(table)[1])
    assert n_before == 2
    res = run_sweep(small_study(), out, backend="serial", resume=True, progress=False)
    assert res.n_skipped == n_before and res.n_run == 6 - n_before
    assert res.path.read_text() == text


# ----------------------------------------------------------------------------- failures
def test_failing_runs_recorded_and_sweep_continues(tmp_path, monkeypatch):
    calls = []
    orig = Scenario.simulate_kwargs

    def simulate_kwargs(self, *a, **k):  # what a sweep's worker calls for each run
        if self.name == "fail":  # not the worker's warm-up run
            calls.append(self.op.P)
        if self.op.P == 0.7:
            raise FloatingPointError("simulated blow-up in the engine")
        return orig(self, *a, **k)

    monkeypatch.setattr(Scenario, "simulate_kwargs", simulate_kwargs)
    st = study_from_dict({
        "study": {"name": "fail", "metrics": ["status", "tripped"]},
        "base": SMALL["base"],
        "axes": {"op.P": [0.5, 2.0, 0.7, 0.9]},
    })
    res = run_sweep(st, tmp_path, backend="serial", progress=False)
    df = load_results(tmp_path)
    assert res.n_failed == 2 and len(df) == 4
    assert list(df["outcome"] == "error") == [False, True, True, False]
    assert "parameter 'P' = 2.0 is not allowed" in df["error"][1]
    assert df["error"][2] == "FloatingPointError: simulated blow-up in the engine"
    assert df["error"][0] == "" and df["error"][3] == ""
    # failed runs leave their metric cells empty: a nullable boolean column, NaN trip delays
    assert df["tripped"].dtype == "boolean" and df["tripped"].isna().tolist() == [
        False, True, True, False]
    assert df["trip_delay_s"][1:3].isna().all()
    text = (tmp_path / "results.csv").read_text()
    assert "nan" not in text and "True" not in text and "False" not in text
    assert calls == [0.5, 0.7, 0.9]  # the sweep went on after both failures


# ----------------------------------------------------------------------------- maps and cli
def test_conditioning_follows_the_singular_sets():
    from mmcsim.faults import internal_singular
    from mmcsim.refcalc.conditioning import controller_current, rcond_of
    from mmcsim.sweep.maps import singular_points

    i_s = internal_singular("C").i_s_pos
    pts = singular_points(0.5, i_s)
    assert len(pts["ac"]) == 6 and len(pts["internal"]) == 6  # C, D on three phases each
    up = np.full(3, 0.5 + 0j)
    is_p = controller_current(np.abs(up), 0.95, 0.31, 1.0, i_s)
    ac_pt = [0.5 * r * cmath.exp(1j * math.radians(a)) for r, a, _ in pts["ac"][:3]]
    # Methods 0/1 (built on U_g) are singular at the AC-grid singular sags, Method 4 is not
    assert np.all(rcond_of(0, up, np.array(ac_pt), is_p, 0.005 + 0.18j, 0.01 + 0.15j) < 1e-10)
    assert np.all(rcond_of(4, up, np.array(ac_pt), is_p, 0.005 + 0.18j, 0.01 + 0.15j) > 1e-6)
    # Method 2 (U_diff) is singular at the internal singular sags
    in_pt = [0.5 * r * cmath.exp(1j * math.radians(a)) for r, a, _ in pts["internal"][:3]]
    assert np.all(rcond_of(2, up, np.array(in_pt), is_p, 0.005 + 0.18j, 0.01 + 0.15j) < 1e-6)


def test_presets_sample_every_singular_ring():
    """The sequence presets contain the ratios where each method's matrix is singular."""
    from mmcsim.refcalc.conditioning import controller_current, rcond_of, singular_ratios
    from mmcsim.sweep.study import preset_study

    for res in ("coarse", "fine"):
        st = preset_study("sequence", res)
        ratios = st.axes["neg_ratio"]
        sc = scenario_from_dict(st.points()[0].scenario)
        z_s, z_arm = sc.params.z_s_pu, sc.params.z_arm_pu
        i_s = controller_current(np.array([0.5]), sc.op.P, sc.op.Q, sc.control.i_lim,
                                 sc.fault.i_s_pos)
        sing = singular_ratios(0.5, complex(i_s[0]), z_s, z_arm, r_max=1.5)
        assert [round(sing[m][0], 3) for m in range(5)] == [1.0, 1.0, 1.126, 1.126, 1.083]
        assert all(len(v) == 1 for v in sing.values())
        assert ratios == sorted(set(ratios)) and ratios[0] == 0.0 and ratios[-1] == 1.5
        for m in range(5):
            r = sing[m][0]
            assert any(abs(x - r) < 1e-11 for x in ratios)
            # on the ring at any angle: exactly singular; off it (nearest other values): not
            un = 0.5 * r * np.exp(1j * np.radians([0.0, 25.2, 200.0]))
            assert np.all(rcond_of(m, np.full(3, 0.5 + 0j), un, i_s, z_s, z_arm) < 1e-9)
            others = [x for x in ratios if abs(x - r) > 1e-6]
            near = min(others, key=lambda x: abs(x - r))
            assert rcond_of(m, 0.5 + 0j, 0.5 * near + 0j, i_s, z_s, z_arm)[0] > 1e-5
        # the grid points on the rings really are the singular scenarios
        pts = [p for p in st.points() if p.values["neg_ratio"] == ratios[ratios.index(
            min(ratios, key=lambda x: abs(x - sing[2][0])))]]
        f = pts[0].scenario["fault"]
        assert abs(abs(complex(*f["u_neg"])) / abs(complex(*f["u_pos"])) - sing[2][0]) < 1e-10
    assert preset_study("sequence", "coarse").size == 6 * 9 * 12
    assert 0.0 in preset_study("bollen", "coarse").axes["fault.V"]


def test_maps_and_cli(reference, tmp_path, capsys):
    from mmcsim.cli import main

    _, out = reference
    assert main(["map", str(out)]) == 0
    assert (out / "map_V_phase_C.png").stat().st_size > 10_000
    summary = (out / "map_summary.csv").read_text().splitlines()
    assert summary[0].startswith("method,runs,survives,drifts,trips")
    study = tmp_path / "s.toml"
    study.write_text((ROOT / "examples" / "sweep_small.toml").read_text())
    dest = tmp_path / "o"
    assert main(["sweep", str(study), "--out", str(dest), "--backend", "serial",
                 "--no-progress", "--dry-run"]) == 0
    assert "6 points" in capsys.readouterr().out and not dest.exists()
    assert main(["sweep", str(study), "--out", str(dest), "--backend", "serial",
                 "--quiet"]) == 0
    assert "6 run now, 0 already finished, 0 failed" in capsys.readouterr().out
    assert main(["sweep", str(study), "--out", str(dest), "--no-progress"]) == 2  # no --resume
    assert "exists" in capsys.readouterr().err
    assert main(["sweep", str(study), "--out", str(dest), "--backend", "serial",
                 "--no-progress", "--resume", "--maps"]) == 0
    assert (dest / "map_V_phase_C.png").exists()


def test_maps_draw_the_bound_table(reference, tmp_path):
    # a bound table keyed as the real one (sweep.bound.sag_key), with statuses chosen here, so
    # that no solver runs: the maps draw it and count each method against it
    import shutil

    import pandas as pd

    from mmcsim.studies.scenario import scenario_from_dict
    from mmcsim.sweep.bound import BOUND_FILE, consistency_report, sag_key
    from mmcsim.sweep.maps import make_maps

    _, src = reference
    out = tmp_path / "m"
    shutil.copytree(src, out)
    rows = {}
    for p in small_study().points():
        key, nums = sag_key(scenario_from_dict(p.scenario))
        v = p.values["fault.V"]
        rows[key] = {"key": key, **nums, "all_status": "survivable", "all_feasible": "true",
                     "methods_status": "infeasible" if v == 0.0 else "survivable",
                     "methods_feasible": "false" if v == 0.0 else "true",
                     "none_status": "no margin", "none_feasible": "true"}
    assert len(rows) == 3  # the two methods share their sags
    pd.DataFrame(list(rows.values())).to_csv(out / BOUND_FILE, index=False)
    files = make_maps(out)
    assert (out / "map_V_phase_C.png").stat().st_size > 10_000 and out / "map_summary.csv" in files
    summ = pd.read_csv(out / "map_summary.csv")
    res = pd.read_csv(out / "results.csv")
    for m in (0, 4):
        r = summ[summ["method"] == m].iloc[0]
        sel = res[res["control.method"] == m]
        assert r["bound_all_survivable"] == 3 and r["bound_methods_infeasible"] == 1
        assert r["bound_all_clean"] == (sel["outcome"] == "survives").sum()
        assert r["bound_all_fraction"] == pytest.approx(r["bound_all_clean"] / 3)
    rep = consistency_report(out)
    clean_v0 = int(((res["fault.V"] == 0.0) & (res["outcome"] == "survives")).sum())
    assert len(rep["counterexamples"]) == clean_v0  # clean runs where 'methods' is infeasible
    assert "bound over DOF set 'methods'" in rep["markdown"]
    assert make_maps(out, bound="no")[-1].name == "map_summary.csv"
    assert "bound_all_survivable" not in pd.read_csv(out / "map_summary.csv")
    with pytest.raises(ValueError, match="'bound'"):
        make_maps(out, bound="maybe")


def test_a_worker_warms_each_arm_model_once():
    """The loop is compiled once per arm model, so a worker warms each model it runs apart."""
    from mmcsim.sweep import runner

    runner.warm_up("averaged")
    assert "averaged" in runner._WARMED
    assert runner.warm_up("averaged") == 0.0


def test_a_run_without_netcdf_builds_only_what_its_metrics_read():
    """A sweep run whose dataset is not saved builds only the metric signals and shares its
    pre-fault steps with the runs before it; its row is, in every metric column, that of the
    run that saves the full dataset and runs its own prefix, for a tripping and a surviving
    run."""
    import xarray as xr

    from mmcsim.results.metrics import METRIC_COLUMNS
    from mmcsim.results.needs import METRIC_SIGNALS
    from mmcsim.sim import prefix
    from mmcsim.sweep.runner import _task, run_point

    study = study_from_dict({**SMALL, "study": {**SMALL["study"], "save_netcdf": True,
                                                "metrics": list(METRIC_COLUMNS)}})
    for p in study.points()[:2]:  # Method 0 at V = 0 (trips) and V = 0.25 (survives)
        task = _task(p, study)
        prefix.PROCESS.clear()
        full = run_point(*task)  # a miss: its own prefix, the full dataset
        hits = prefix.PROCESS.hits
        lean = run_point(*task[:5], False)
        assert prefix.PROCESS.hits == hits + 1
        # the worker is handed the parsed scenario; from its dictionary the row is the same
        assert task[1] is p.resolved and p.resolved is not None
        parsed = run_point(task[0], p.scenario, *task[2:5], False)
        ds = xr.open_dataset(io.BytesIO(full.pop("netcdf")))
        assert set(METRIC_SIGNALS) < set(ds.data_vars)
        for row in (full, lean, parsed):
            row.pop("wall_s")
        assert repr(full) == repr(lean) == repr(parsed)
    assert [full["outcome"], lean["outcome"]] == ["survives", "survives"]
    assert run_point(*_task(study.points()[0], study)[:5], False)["outcome"] == "trips"

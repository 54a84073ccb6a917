"""Issue 25: bad or odd inputs at the edges end clean, one class of probe per test.

Each test takes the probe the issue found and generalises it (hypothesis where it fits): an
internal error became a refusal with exit code 2; a wrong exit code the right one; a silent
misread an error; a misleading message one that names the file, the key or the value and what
is allowed, in one short line.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import xarray as xr  # noqa: E402
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from mmcsim import cli  # noqa: E402
from mmcsim._text import LINE_MAX_CHARS  # noqa: E402

#: For property tests that use function-scoped fixtures (capsys): each example reads what it
#: printed, so the fixture's sharing between examples is harmless.
SHARED_OK = [HealthCheck.function_scoped_fixture]


def refused(capsys, argv, *needles) -> str:
    """Run a command that must be refused: exit code 2, one short line naming the problem."""
    rc = cli.main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert err.startswith("mmcsim: error: ") and "\n" not in err, err
    assert len(err) <= len("mmcsim: error: ") + LINE_MAX_CHARS, len(err)
    assert "Traceback" not in err and "internal error" not in err, err
    for n in needles:
        assert n in err, (n, err)
    return err


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A finished 2 x 2 sweep (methods x V), 0.06 s averaged runs."""
    from mmcsim.sweep import run_sweep, study_from_dict

    out = tmp_path_factory.mktemp("sweep") / "sw"
    st_ = study_from_dict({
        "study": {"name": "edges", "metrics": ["status", "tripped"]},
        "base": {"sim": {"t_end": 0.06, "rec_dt": 1e-3},
                 "fault": {"kind": "bollen", "sag_type": "C", "t_start": 0.02,
                           "t_clear": 0.04}},
        "axes": {"control.method": [0, 4], "fault.V": [0.0, 0.5]}})
    run_sweep(st_, out, backend="serial", progress=False)
    return out


# ---------------------------------------------------------------- internal errors (rc 1)
def _numeric_fields():
    from mmcsim.studies.scenario import _SECTIONS

    out = []
    for sec, cls in _SECTIONS.items():
        for name, f in cls.__dataclass_fields__.items():
            t = str(f.type)
            if "bool" not in t and any(k in t for k in ("float", "int", "complex")):
                out.append((sec, name, t))
    return out


#: Numbers at the edges of the float range, and integers beyond int64.
EDGE_FLOATS = (1e308, -1e308, 1e300, 1e200, 1e150, 1e-300, 1e-308, 5e-324, -5e-324, 0.0, -0.0,
               1e30, -1e30)
EDGE_INTS = (2**63, -(2**63), 10**30, 10**100, 0, -1)


def test_edge_numbers_are_refused_or_accepted_never_an_internal_error():
    """Every numeric field at every edge value, exhaustively (not sampled: a sample missed
    z_arm_pu = 1e300 once): the checks before a run refuse it with a one-line ValueError or
    accept it, without an overflow or a numpy warning on the way (the issue:
    params.U_dc = 1e308, sim.t_end = 1e308)."""
    import warnings

    from mmcsim.studies.budget import check_scenario
    from mmcsim.studies.paper import paper_scenario
    from mmcsim.studies.scenario import check_operating_point, scenario_from_dict

    base = paper_scenario("ac_C")
    for sec, name, t in _numeric_fields():
        values = EDGE_INTS if t.startswith("int") else (
            [[v, 0.1] for v in EDGE_FLOATS] + [[0.1, v] for v in EDGE_FLOATS]
            if "complex" in t else EDGE_FLOATS)
        for value in values:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                try:
                    sc = scenario_from_dict({sec: {name: value}}, base)
                    check_scenario(sc)
                    check_operating_point(sc)
                    sc.grid()
                except ValueError as exc:
                    assert "\n" not in str(exc) and len(str(exc)) < LINE_MAX_CHARS, (
                        sec, name, value, str(exc))
                except Exception as exc:  # noqa: BLE001 - the point of the test
                    pytest.fail(f"{sec}.{name} = {value!r}: {type(exc).__name__}: {exc}")


def test_overflowing_settings_are_refused_by_the_command(tmp_path, capsys):
    refused(capsys, ["run", "ac_C", "--set", "params.U_dc=1e308", "--out", str(tmp_path / "a")],
            "params.U_dc", "1e+308", "nominal arm energy")
    refused(capsys, ["run", "ac_C", "--set", "sim.t_end=1e308", "--out", str(tmp_path / "b")],
            "sim.t_end", "2**53 steps")
    refused(capsys, ["run", "ac_C", "--set", "params.f_n=1e5", "--out", str(tmp_path / "c")],
            "params.f_n", "Nyquist")
    assert not list(tmp_path.iterdir())


@settings(max_examples=25)
@given(depth=st.integers(1, 6000), kind=st.sampled_from(["array", "table"]),
       where=st.sampled_from(["file", "--set", "study"]))
def test_values_nested_at_any_depth_are_read_or_refused_as_such(depth, kind, where):
    """A value nested ``depth`` levels (the issue: 5000 levels, a RecursionError) is read (and
    refused for its type) or refused in one line as nested too deeply; the TOML reader follows
    a few hundred levels (340 tables, 500 arrays), never 600."""
    from mmcsim.config import parse_set_overrides, parse_toml, scenario_from_config
    from mmcsim.sweep import study_from_dict

    value = ("[" * depth + "1" + "]" * depth if kind == "array"
             else "{a = " * depth + "1" + "}" * depth)
    too_deep = depth + (2 if where == "file" else 3 if where == "study" else 1) > 32
    try:
        if where == "--set":
            scenario_from_config(parse_set_overrides([f"sim.t_end={value}"]))
        elif where == "file":
            scenario_from_config(parse_toml(f"[sim]\nt_end = {value}\n", "case.toml"))
        else:
            study_from_dict(parse_toml(f'[axes]\n"fault.V" = [{value}]\n', "study.toml"))
    except ValueError as exc:
        msg = str(exc)
        assert "\n" not in msg and len(msg) < LINE_MAX_CHARS
        assert not too_deep or "nested too deeply" in msg, msg
    else:
        assert where == "study" and not too_deep  # a grid point that fails when it runs


@pytest.fixture(scope="module")
def result_ds(result):
    return xr.load_dataset(result, engine="h5netcdf")


@settings(max_examples=60)
@given(drop=st.sets(st.sampled_from(["E_ul_f", "E_ab_f", "E_ac_f", "E_ul", "U0dc", "U0dc_max",
                                     "U0_saturated_time", "refcalc_limited_time",
                                     "refcalc_limited", "v_max", "v_min", "i_arm", "u_g",
                                     "i_s"]), min_size=1, max_size=6))
def test_metrics_of_a_trimmed_result_are_computed_or_refused(drop, result_ds):
    """Whatever signals a result lacks (the issue: no E_ul_f gave a KeyError), the metrics are
    computed or refused naming what the result lacks; the check and the metrics read the same
    list (``mmcsim.results.needs.METRIC_NEEDS``)."""
    from mmcsim.results import Result

    try:
        Result(result_ds.drop_vars(sorted(drop))).metrics()
    except ValueError as exc:
        assert "the result lacks" in str(exc), str(exc)


def test_export_metrics_of_a_trimmed_result_names_the_file(result_ds, tmp_path, capsys):
    p = tmp_path / "result.nc"
    result_ds.drop_vars("E_ul_f").to_netcdf(p, engine="h5netcdf")
    refused(capsys, ["export", str(p), "--format", "csv", "--metrics", "--out",
                     str(tmp_path / "m.csv")], str(p), "lacks ['E_ul_f']")


def test_a_map_of_a_table_with_only_its_header_is_refused(sweep, tmp_path, capsys):
    d = tmp_path / "sw"
    shutil.copytree(sweep, d)
    table = d / "results.csv"
    table.write_text(table.read_text().splitlines()[0] + "\n")
    refused(capsys, ["map", str(d)], str(table), "no finished run")


def test_a_map_of_a_sweep_folder_writes_into_that_folder_only(sweep, tmp_path, monkeypatch,
                                                              capsys):
    """Where ``mmcsim map DIR`` writes (the user guide read as if under out/): into DIR."""
    d = tmp_path / "sw"
    shutil.copytree(sweep, d)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    assert cli.main(["map", str(d)]) == 0
    printed = [Path(x) for x in capsys.readouterr().out.split() if x != "wrote"]
    assert not list(cwd.iterdir()) and printed and all(p.parent == d for p in printed)
    assert (d / "map_summary.csv").is_file()


# ---------------------------------------------------------------- wrong exit code
@settings(max_examples=30, suppress_health_check=SHARED_OK)
@given(n=st.integers(1, 40), length=st.integers(1, 255),
       command=st.sampled_from(["run", "plot", "export", "sweep"]))
def test_a_path_too_long_for_the_system_is_refused_with_exit_2(n, length, command,
                                                                 tmp_path_factory, capsys):
    """``--out`` of n components of ``length`` bytes: refused with exit code 2 when the whole
    path exceeds what the system takes (the issue: 25 x 200 gave rc 1, "File name too
    long"); a shorter one is not refused for its length (each command is then refused for
    something else, before any work: a run above the memory limit, a missing result)."""
    base = tmp_path_factory.mktemp("long")
    study = base / "huge.toml"
    study.write_text('[base.sim]\nt_end = 1e5\n[axes]\n"op.P" = [0.5]\n')
    out = os.path.join(str(base), *["x" * length] * n)
    out += {"plot": "/f.png", "export": "/x"}.get(command, "")
    too_long = len(os.path.abspath(out).encode()) > 4095
    argv = {"run": ["run", "ac_C", "--set", "sim.t_end=1e5", "--out", out],
            "plot": ["plot", str(base / "missing.nc"), "--out", out],
            "export": ["export", str(base / "missing.nc"), "--out", out],
            "sweep": ["sweep", str(study), "--quiet", "--out", out]}[command]
    rc = cli.main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err and len(err) < 700, err
    assert ("the system allows" in err) == too_long, err


# ---------------------------------------------------------------- silent misreads
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


@settings(max_examples=60)
@given(axis=st.sampled_from(["neg_ratio", "neg_angle_deg", "pos_mag", "frt_current", "fault.V",
                             "op.P", "control.I_sum_max"]),
       bad=NON_FINITE, nested=st.booleans(), others=st.lists(st.floats(0.1, 0.9), max_size=3))
def test_non_finite_axis_values_are_refused_with_the_study(axis, bad, nested, others):
    """The issue: ``neg_ratio = [nan, 0.5]`` ran the NaN point as ratio 0 and called it
    "survives"; a NaN or an infinity in any axis (also inside [re, im]) is refused."""
    from mmcsim.sweep import study_from_dict

    v = [bad, 0.0] if nested else bad
    with pytest.raises(ValueError, match=f"axis '{axis}': value .* not allowed.*finite"):
        study_from_dict({"base": {"sim": {"t_end": 0.3},
                                  "fault": {"kind": "bollen", "sag_type": "C", "t_start": 0.1,
                                            "t_clear": 0.2}},
                         "axes": {axis: [*others, v]}})


@settings(max_examples=100)
@given(t=st.lists(st.one_of(st.floats(-1e3, 1e3), NON_FINITE), min_size=1, max_size=12)
       | st.lists(st.floats(0, 1e3), min_size=1, max_size=12).map(sorted))
def test_a_time_axis_that_does_not_run_forwards_is_refused(t):
    """The rule every export and figure relies on (the issue: a COMTRADE export of a result
    whose time runs backwards had sample rate -2000): finite and strictly increasing."""
    from mmcsim.io.dataset import check_time

    t = np.array(t)
    ok = bool(np.all(np.isfinite(t)) and np.all(np.diff(t) > 0))
    if ok:
        check_time(t, "r.nc")
    else:
        with pytest.raises(ValueError, match="r.nc: time sample"):
            check_time(t, "r.nc")


@pytest.mark.parametrize("damage", ["backwards", "repeated", "nan"])
@pytest.mark.parametrize("command", [["export", "--format", "comtrade"],
                                     ["export", "--format", "csv"], ["plot"]])
def test_a_result_whose_time_does_not_run_forwards_is_refused(damage, command, result,
                                                               tmp_path, capsys):
    ds = xr.load_dataset(result, engine="h5netcdf")
    t = ds["time"].values.copy()
    t = {"backwards": t[::-1].copy(), "repeated": np.r_[t[:5], t[4], t[6:]],
         "nan": np.r_[t[:5], np.nan, t[6:]]}[damage]
    p = tmp_path / "result.nc"
    ds.assign_coords(time=t).to_netcdf(p, engine="h5netcdf")
    refused(capsys, [command[0], str(p), *command[1:], "--out", str(tmp_path / "o")],
            str(p), "time sample")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["result.nc"]


def _edit_table(folder: Path, edit) -> Path:
    table = folder / "results.csv"
    lines = table.read_text().splitlines()
    table.write_text("\n".join(edit(lines)) + "\n")
    return table


@settings(max_examples=40)
@given(kind=st.sampled_from(["outcome", "duplicate", "axis", "index", "number", "short"]),
       row=st.integers(0, 3), word=st.text(st.characters(categories=["L"]), min_size=1,
                                            max_size=12))
@example(kind="number", row=0, word="True")  # a flag's word in a number column
def test_a_damaged_sweep_table_is_refused_naming_file_and_line(kind, row, word, sweep,
                                                                tmp_path_factory):
    """An unknown outcome would drop runs from the counts, a duplicated row double them, a torn
    cell give "V must be ... got nan" without a file. Every row of the table is checked
    against the study's grid before a map is drawn."""
    import re

    from mmcsim.results.outcomes import OUTCOMES
    from mmcsim.sweep.runner import check_sweep_folder

    if word in OUTCOMES or word.lower() in ("nan", "inf", "infinity"):
        word += "x"  # a known outcome, or a number
    d = tmp_path_factory.mktemp("damaged") / "sw"
    shutil.copytree(sweep, d)

    def edit(lines):
        header = lines[0].split(",")
        cells = lines[1 + row].split(",")
        col = {"outcome": "outcome", "axis": "fault.V", "number": "trip_delay_s",
               "index": "index"}.get(kind)
        if kind == "duplicate":
            return [*lines, lines[1 + row]]
        if kind == "short":
            cells = cells[:-2]
        else:
            cells[header.index(col)] = {"outcome": word, "axis": "0.25", "number": word,
                                        "index": "17"}[kind]
        lines[1 + row] = ",".join(cells)
        return lines

    table = re.escape(str(_edit_table(d, edit)))
    with pytest.raises(ValueError, match=f"^{table}: line {6 if kind == 'duplicate' else row + 2}"):
        check_sweep_folder(d)


# ---------------------------------------------------------------- conflicts and empty choices
@pytest.mark.parametrize(("option", "value", "key", "same", "other"), [
    ("--rec-dt", "1e-3", "sim.rec_dt", "1e-3", "2e-3"),
    ("--timing", "short", "timing", "short", "paper"),
    ("--model", "averaged", "sim.model", "averaged", "submodule"),
    ("--method", "2", "control.method", "2", "3"),
    ("--method", "2", "method", "2", "3"),
    ("--signals", "u_g,i_s", "output.signals", '["u_g", "i_s"]', '["i_s"]'),
])
def test_an_option_and_a_set_of_the_same_key_must_agree(option, value, key, same, other,
                                                        tmp_path, monkeypatch):
    """The issue: ``--rec-dt 1e-3 --set sim.rec_dt=2e-3`` used 2e-3 without a word."""
    from mmcsim.cli import run

    p = run.add_arguments(cli.Parser())
    args = p.parse_args(["ac_C", option, value, "--set", f"{key}={same}"])
    run.resolve(args)  # the same value twice is no conflict
    args = p.parse_args(["ac_C", option, value, "--set", f"{key}={other}"])
    with pytest.raises(ValueError, match=f"'{option}' = .* contradicts '--set {key}=.*give it "
                                         "once"):
        run.resolve(args)
    with pytest.raises(ValueError, match="contradicts .* given before it"):
        run.resolve(p.parse_args(["ac_C", "--set", f"{key}={same}", "--set", f"{key}={other}"]))


@pytest.mark.parametrize("given_", ["[]", "''", '" , "'])
def test_output_signals_must_name_a_signal(given_, tmp_path, capsys):
    f = tmp_path / "case.toml"
    f.write_text(f"[output]\nsignals = {given_}\n")
    refused(capsys, ["run", str(f), "--out", str(tmp_path / "o")], "output.signals",
            "at least one signal")


# ---------------------------------------------------------------- misleading messages
def _kinds():
    return st.one_of(
        st.lists(st.floats(-1, 1), min_size=0, max_size=4), st.text(max_size=5),
        st.dictionaries(st.sampled_from("ab"), st.integers(), min_size=1, max_size=2),
        st.booleans(), st.lists(st.text(max_size=2), min_size=1, max_size=3))


@settings(max_examples=150)
@given(field=st.sampled_from(_numeric_fields()), value=_kinds())
def test_a_value_of_the_wrong_type_is_named_for_what_it_is(field, value):
    """The issue: a list given for a number said "not a string". The message now says what
    the value is (a list of 2 values, a table, a string, ...)."""
    from mmcsim.studies.scenario import field_value, kind_of

    sec, name, _ = field
    try:
        field_value(sec, name, value)
    except ValueError as exc:
        assert f"got {kind_of(value)}" in str(exc), str(exc)
        if not isinstance(value, str):
            assert "not a string" not in str(exc), str(exc)


@settings(max_examples=30, suppress_health_check=SHARED_OK)
@given(what=st.sampled_from(["list", "string", "key", "keys", "nested"]),
       size=st.integers(1000, 200_000),
       field=st.sampled_from(["params.arm_z_dev", "params.U_dc", "fault.sag_type",
                              "fault.u_neg", "control.I_sum_max"]))
def test_a_huge_value_is_echoed_in_a_short_line(what, size, field, tmp_path_factory, capsys):
    """The issue: a 2,000,000-entry arm_z_dev echoed the whole value (a 10 MB line)."""
    sec, name = field.split(".")
    text = {"list": "[" + ",".join(["0.5"] * size) + "]",
            "string": '"' + "Z" * size + '"',
            "nested": "[" * 50 + ",".join(["1"] * (size // 10)) + "]" * 50,
            "key": "1", "keys": "1"}[what]
    body = f"[{sec}]\n{name} = {text}\n"  # (a valid value would run: none is generated)
    if what == "key":
        body = f"[{sec}]\n{'k' * size} = 1\n"
    elif what == "keys":
        body = f"[{sec}]\n" + "\n".join(f"k{i} = 1" for i in range(size // 100)) + "\n"
    f = tmp_path_factory.mktemp("huge") / "case.toml"
    f.write_text(body)
    err = refused(capsys, ["run", str(f), "--out", str(f.parent / "o")])
    # what echoes the value (before what is allowed) is short; the path is the longest part
    echo = err.split(" is not allowed", 1)[0].split(": allowed are", 1)[0]
    assert len(echo) < len(str(f)) + 250, echo


def _special(kind: str, where: Path) -> Path:
    p = where / f"{kind}.toml"
    if kind == "folder":
        p.mkdir()
    elif kind == "fifo":
        os.mkfifo(p)
    elif kind == "loop":
        os.symlink(where / "loop_b.toml", p)
        os.symlink(p, where / "loop_b.toml")
    elif kind == "dangling":
        os.symlink(where / "nowhere", p)
    elif kind == "device":
        return Path("/dev/zero")
    return p


WHAT_IT_IS = {"folder": "is a folder", "fifo": "named pipe (FIFO)", "loop": "loop of symbolic",
              "dangling": "symbolic link to a path that does not exist",
              "device": "character device"}


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="POSIX file types")
@pytest.mark.parametrize("kind", sorted(WHAT_IT_IS))
@pytest.mark.parametrize("command", ["run", "plot", "export", "sweep", "map"])
def test_a_path_that_is_not_a_regular_file_is_named_for_what_it_is(kind, command, tmp_path,
                                                                     capsys):
    """The issue: a folder, a FIFO, /dev/null or /dev/zero given as a file said "no ... file"
    though it exists; a symbolic link loop said "File exists"."""
    p = _special(kind, tmp_path)
    if command == "map":
        if kind == "folder":
            return  # a folder is what map wants (its missing study.json: another test)
        want = {"fifo": "named pipe (FIFO), not a folder", "device": "character device, not a "
                "folder"}.get(kind, WHAT_IT_IS[kind])
    else:
        want = WHAT_IT_IS[kind]
    refused(capsys, [command, str(p), *(["--out", str(tmp_path / "o")] if command in (
        "run", "sweep") else [])], str(p), want)


def test_an_output_folder_through_a_symlink_loop_is_named_as_such(tmp_path, capsys):
    p = _special("loop", tmp_path)
    refused(capsys, ["run", "ac_C", "--out", str(p)], "loop of symbolic links")
    refused(capsys, ["run", "ac_C", "--out", str(p / "deeper")], "loop of symbolic links")


@pytest.mark.parametrize(("config", "needle"), [("{not json", "is not valid JSON"),
                                                 ("[1, 2]", "JSON list, not an object"),
                                                 ("[" * 5000 + "]" * 5000, "nested too deeply")])
def test_a_damaged_configuration_attribute_is_called_damaged(config, needle, result, tmp_path,
                                                              capsys):
    """The issue: a corrupted ``config_json`` was called missing."""
    ds = xr.load_dataset(result, engine="h5netcdf")
    ds.attrs["config_json"] = config
    p = tmp_path / "result.nc"
    ds.to_netcdf(p, engine="h5netcdf")
    for argv in (["export", str(p), "--format", "csv", "--metrics", "--out",
                  str(tmp_path / "m.csv")], ["plot", str(p), "--out", str(tmp_path / "f.png")]):
        refused(capsys, argv, str(p), "'config_json'", needle)


def test_errors_inside_a_result_name_the_file(result, tmp_path, capsys):
    """The issue: "Dimensions {'phase'} do not exist" named no file."""
    ds = xr.load_dataset(result, engine="h5netcdf")
    ds["u_g"] = ds["u_g"].rename(phase="foo")
    p = tmp_path / "result.nc"
    ds.to_netcdf(p, engine="h5netcdf")
    refused(capsys, ["plot", str(p), "--kind", "grid_voltage", "--out", str(tmp_path / "f.png")],
            str(p))
    refused(capsys, ["export", str(p), "--signals", "nope", "--out", str(tmp_path / "x")],
            str(p), "'nope'", "in all")


def test_a_plain_hdf5_file_is_refused_in_one_line(tmp_path, capsys):
    """The issue: h5netcdf's phony_dims warning came before the clear error."""
    import h5py

    p = tmp_path / "plain.nc"
    with h5py.File(p, "w") as f:
        f["x"] = [1, 2, 3]
    refused(capsys, ["plot", str(p), "--out", str(tmp_path / "f.png")], str(p))


def test_joblib_workers_ignore_ctrl_c(tmp_path):
    """The issue: Ctrl-C to the process group of a joblib sweep printed the workers'
    tracebacks and warnings. The workers ignore SIGINT; the sweep's process takes it."""
    pytest.importorskip("joblib")
    from joblib.externals.loky import get_reusable_executor

    from mmcsim.sweep.runner import _joblib

    get_reusable_executor().shutdown(wait=True)  # workers started by this call
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler, "before"
    handlers = list(_joblib([()] * 4, n_jobs=2, func=_sigint_handler))
    assert {h for h, _ in handlers} == {"ignored"}, handlers
    assert os.getpid() not in {pid for _, pid in handlers}, handlers
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler, "after"
    # with one job the tasks run here: this process keeps its Ctrl-C, also while they run
    here = list(_joblib([()] * 2, n_jobs=1, func=_sigint_handler))
    assert here == [("handled", os.getpid())] * 2, here
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler, "after one job"


def _sigint_handler() -> tuple[str, int]:
    ignored = signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    return ("ignored" if ignored else "handled"), os.getpid()


# ---------------------------------------------------------------- existing outputs
@pytest.mark.parametrize("command", [["plot"], ["plot", "--kind", "udiff0,energies"],
                                     ["export"], ["export", "--format", "csv"],
                                     ["export", "--format", "csv", "--metrics"]])
def test_plot_and_export_do_not_overwrite_without_force(command, result, tmp_path, capsys):
    """As ``mmcsim run``: an existing output (also the default one next to the result) is
    refused with exit code 2 before anything is written; --force overwrites it."""
    r = tmp_path / "res" / "result.nc"
    r.parent.mkdir()
    shutil.copy(result, r)
    argv = [command[0], str(r), *command[1:]]
    assert cli.main(argv) == 0
    written = capsys.readouterr().out.split()
    before = {p: p.stat().st_mtime_ns for p in r.parent.iterdir()}
    assert len(before) > 1
    refused(capsys, argv, "exists", "--force")
    assert {p: p.stat().st_mtime_ns for p in r.parent.iterdir()} == before
    assert cli.main([*argv, "--force"]) == 0
    assert capsys.readouterr().out.split() == written


def test_export_names_every_comtrade_file_it_writes(result, tmp_path, capsys):
    """The issue: export printed .cfg and .dat and also wrote .hdr."""
    assert cli.main(["export", str(result), "--out", str(tmp_path / "rec")]) == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(tmp_path / f"rec.{e}") for e in ("cfg", "dat", "hdr")]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.cfg", "rec.dat", "rec.hdr"]


def test_hypothesis_runs_without_deadlines():
    """tests/conftest.py: no property test can fail because the machine is loaded."""
    from hypothesis import HealthCheck
    from hypothesis import settings as s

    assert s.default.deadline is None
    assert HealthCheck.too_slow in s.default.suppress_health_check

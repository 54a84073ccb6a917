"""Issue 10, classes 4 and 11: every failure a user can cause is one line, exit 2 (1 for a
numerical bound), never a traceback or a raw library message."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402

from mmcsim import cli  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["--set", "sim.t_end=0.06", "--set", "fault.t_start=0.02", "--set", "fault.t_clear=0.04"]
RAW = ("math domain error", "expected non-negative integer", "malformed string",
       "embedded null byte", "zero-size array", "KeyError", "Traceback", "Unable to allocate")


def one_line(capsys, code, argv):
    rc = cli.main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == code, err
    assert err.startswith("mmcsim") and "\n" not in err, err
    assert not any(r in err for r in RAW), err
    return err


@pytest.mark.parametrize(("setting", "needles"), [
    ("params.N=100000", ["infeasible", "params.N"]),
    ("params.N=1e20", ["'params.N' = 1e+20", "integer"]),
    ("op.U_g=[0.2, 0]", ["infeasible", "op.U_g"]),
    ("op.U_g=[0.06, 0]", ["infeasible"]),
    ("params.seed=-1", ["'params.seed' = -1"]),
    ('fault.i_s_pos="none"', ["'fault.i_s_pos' = 'none'", "leave the key out"]),
    ('name="a\\u0000b"', ["'name'"]),
    ("sim.i_abort=-1", ["'sim.i_abort' = -1"]),
    ("sim.rec_dt=10", ["'sim.rec_dt' = 10", "sim.t_end"]),
    ("fault.u_pos=[1e6, 0]", ["'fault.u_pos'", "1.5 pu"]),
    ('op.U_g="1+0j"', ["'op.U_g' = '1+0j'"]),
])
def test_bad_settings_are_one_line_with_exit_2(setting, needles, tmp_path, capsys):
    err = one_line(capsys, 2, ["run", "ac_C", *SHORT, "--set", setting, "--set",
                               "params.C_tol=0.05", "--model", "submodule", "--out",
                               str(tmp_path / "o"), "-q"])
    for n in needles:
        assert n in err, (n, err)
    assert not (tmp_path / "o").exists()


def test_steady_state_reports_an_infeasible_operating_point():
    from mmcsim.plant.params import MMCParams, OperatingPoint
    from mmcsim.plant.steady import steady_state

    with pytest.raises(ValueError, match="infeasible.*negative energy"):
        steady_state(MMCParams(), OperatingPoint(U_g=0.2 + 0j))
    with pytest.raises(ValueError, match="infeasible"):
        steady_state(MMCParams(N=100000), OperatingPoint())
    steady_state(MMCParams(), OperatingPoint())  # the rated point is fine


def test_bollen_without_sag_type_is_refused(tmp_path, capsys):
    f = tmp_path / "b.toml"
    f.write_text('[fault]\nkind = "bollen"\nV = 0.3\n')
    err = one_line(capsys, 2, ["run", str(f), "--out", str(tmp_path / "o"), "-q"])
    assert "b.toml" in err and "fault.sag_type" in err


def test_negative_rec_dt_reaches_the_check(tmp_path, capsys):
    err = one_line(capsys, 2, ["run", "ac_C", "--rec-dt", "-1e-3", "--out",
                               str(tmp_path / "o"), "-q"])
    assert "'sim.rec_dt' = -0.001" in err and "expected one argument" not in err


def test_a_numerical_bound_exits_1_with_time_and_state(tmp_path, capsys):
    err = one_line(capsys, 1, ["run", "ac_C", *SHORT, "--set", "sim.v_abort_factor=1.01",
                               "--out", str(tmp_path / "o"), "-q", "--no-figure"])
    assert re.search(r"t = \d+\.\d+ s", err) and "arm currents" in err
    assert "capacitor sums" in err and (tmp_path / "o" / "result.nc").is_file()


def test_truncated_netcdf(result, tmp_path, capsys):
    bad = tmp_path / "trunc.nc"
    bad.write_bytes(result.read_bytes()[:3000])
    for argv in (["plot", str(bad)], ["export", str(bad)], ["export", str(bad), "--metrics",
                                                             "--format", "csv"]):
        err = one_line(capsys, 2, argv)
        assert str(bad) in err and "truncated" in err
    txt = tmp_path / "text.nc"
    txt.write_text("hello")
    assert str(txt) in one_line(capsys, 2, ["plot", str(txt)])


def test_a_zero_length_result(result, tmp_path, capsys):
    import xarray as xr

    ds = xr.load_dataset(result, engine="h5netcdf").isel(time=slice(0, 0))
    p = tmp_path / "empty.nc"
    ds.to_netcdf(p, engine="h5netcdf")
    for argv in (["plot", str(p)], ["export", str(p), "--format", "csv"],
                 ["export", str(p), "--metrics", "--format", "csv"]):
        assert "no time samples" in one_line(capsys, 2, argv)


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    from mmcsim.sweep.runner import run_sweep
    from mmcsim.sweep.study import study_from_dict

    st = study_from_dict({"study": {"name": "m"},
                          "base": {"sim": {"t_end": 0.05, "rec_dt": 1e-3},
                                   "fault": {"kind": "bollen", "sag_type": "C",
                                             "t_start": 0.01, "t_clear": 0.03}},
                          "axes": {"control.method": [0, 4], "fault.V": [0.0, 0.5],
                                   "fault.phase": ["a"]}})
    out = tmp_path_factory.mktemp("sw") / "sweep"
    run_sweep(st, out, backend="serial", progress=False)
    return out


@pytest.mark.parametrize("damage", ["garbage", "torn", "nan_axis", "no_index", "bad_index",
                                    "bad_json"])
def test_map_on_a_damaged_sweep_folder(sweep_dir, tmp_path, damage, capsys):
    import shutil

    d = tmp_path / "copy"
    shutil.copytree(sweep_dir, d)
    table = d / "results.csv"
    text = table.read_text()
    lines = text.splitlines()
    if damage == "garbage":
        table.write_bytes(b"\x00\xff garbage \n,,,\n")
    elif damage == "torn":
        table.write_text("\n".join(lines[:2]) + "\n" + lines[2][: len(lines[2]) // 2])
    elif damage == "nan_axis":
        head = lines[0].split(",")
        row = lines[1].split(",")
        row[head.index("fault.V")] = ""
        table.write_text("\n".join([lines[0], ",".join(row), *lines[2:]]) + "\n")
    elif damage == "no_index":
        table.write_text(text.replace("index,", "idx,", 1))
    elif damage == "bad_index":
        table.write_text(lines[0] + "\n" + "x" + lines[1][1:] + "\n")
    else:
        (d / "study.json").write_text("{not json")
    rc = cli.main(["map", str(d)])
    err = capsys.readouterr().err.strip()
    if damage == "torn":  # a torn last line is dropped, as on --resume: the maps are drawn
        assert rc == 0, err
        return
    assert rc == 2 and "\n" not in err and not any(r in err for r in RAW), err
    assert str(d) in err


def test_exit_codes_in_every_help(capsys):
    for mod in cli.COMMANDS:
        assert cli.main([mod.NAME, "--help"]) == 0
        out = " ".join(capsys.readouterr().out.split())
        assert "130 interrupted" in out and "2 bad usage" in out, mod.NAME


def test_argparse_errors_are_one_line(capsys):
    assert cli.main(["run", "--model", "fast"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "invalid choice" in err and "--help" in err
    assert cli.main(["run", "--method", "7"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "parameter 'method' = 7 is not allowed" in err and "0-6" in err


def test_the_guide_lists_every_scenario_key():
    from mmcsim.studies.scenario import _SECTIONS

    text = (ROOT / "docs" / "user-guide.md").read_text()
    table = {m.group(1): m.group(2) for m in re.finditer(r"^\| `\[(\w+)\]` \| (.*) \|$", text,
                                                         re.M)}
    for sec, cls in _SECTIONS.items():
        for f in dataclasses.fields(cls):
            assert f"`{f.name}`" in table[sec], f"{sec}.{f.name} missing in the guide's table"
    assert "`signals`" in table["output"] and "`allow_large`" in table["output"]


def test_internal_errors_are_one_line_exit_1(monkeypatch, capsys):
    import mmcsim.cli.list as cmd

    def broken(args):
        raise TypeError("something unexpected")

    monkeypatch.setattr(cmd, "main", broken)
    monkeypatch.delenv("MMCSIM_DEBUG", raising=False)
    assert cli.main(["list"]) == 1
    err = capsys.readouterr().err.strip()
    assert "internal error" in err and "TypeError" in err and "\n" not in err


def test_interrupt_is_130(monkeypatch, capsys):
    import mmcsim.cli.list as cmd

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cmd, "main", interrupted)
    assert cli.main(["list"]) == 130
    assert "interrupted" in capsys.readouterr().err

"""Issue 10, classes 2, 7 and 8: names never escape the output folder; checks come first;
output files follow the rules of the user guide."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from mmcsim import cli  # noqa: E402

NAME_MAX_CHARS = 100  # mmcsim.io.paths.NAME_MAX_CHARS (imported where used, so that the
# behaviour tests also run, and fail, on a version without the module)

SHORT = ["--set", "sim.t_end=0.06", "--set", "fault.t_start=0.02", "--set", "fault.t_clear=0.04"]


def files_under(root: Path) -> set[Path]:
    return {p for p in root.rglob("*") if p.is_file()}


# --- class 2: names become paths ------------------------------------------------------------
@pytest.mark.parametrize("name", ["../../x", "/tmp/abs_name", "a/b", "..", ".hidden", "",
                                  "x" * (NAME_MAX_CHARS + 1), "nul\x00byte", "tab\tname"])
def test_bad_scenario_names_are_refused_in_files_and_set(name, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "c.toml"
    f.write_text(f"name = {json.dumps(name)}\n")
    before = files_under(tmp_path)
    assert cli.main(["run", str(f), "-q", "--no-figure"]) == 2
    err = capsys.readouterr().err
    assert "'name'" in err and "c.toml" in err
    assert cli.main(["run", "ac_C", "--set", f"name={json.dumps(name)}", "-q",
                     "--no-figure"]) == 2
    assert "'name'" in capsys.readouterr().err
    assert files_under(tmp_path) == before


def test_study_name_with_dots_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "s.toml"
    f.write_text('[study]\nname = "../../escape"\n[axes]\n"fault.V" = [0.0]\n')
    assert cli.main(["sweep", str(f), "--dry-run"]) == 2
    assert "'study.name'" in capsys.readouterr().err
    assert files_under(tmp_path) == {f}


def test_export_of_a_result_with_a_hostile_name_stays_in_its_folder(result, tmp_path):
    import xarray as xr

    ds = xr.load_dataset(result, engine="h5netcdf")
    ds.attrs["scenario"] = "../../../evil"
    folder = tmp_path / "r"
    folder.mkdir()
    ds.to_netcdf(folder / "result.nc", engine="h5netcdf")
    assert cli.main(["export", str(folder / "result.nc"), "--format", "comtrade",
                     "--signals", "u_g"]) == 0
    names = {p.name for p in files_under(tmp_path)}
    assert names == {"result.nc", "_.._.._evil.cfg", "_.._.._evil.dat", "_.._.._evil.hdr"}
    assert all(p.parent == folder for p in files_under(tmp_path))


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=300))
def test_name_component_is_one_safe_component(text):
    from mmcsim.io.paths import check_name, name_component

    c = name_component(text)
    assert c and "/" not in c and "\\" not in c and "\0" not in c
    assert not c.startswith(".") and c not in (".", "..")
    assert len(c.encode()) <= 150
    try:
        check_name(text)
    except ValueError:
        return
    if all(ch.isalnum() or ch in "._+-" for ch in text):
        assert c == text


@settings(max_examples=200, deadline=None)
@given(st.text(min_size=1, max_size=40))
def test_inside_never_leaves_the_folder(tmp_path_factory, part):
    from mmcsim.io.paths import inside

    base = tmp_path_factory.getbasetemp() / "inside"
    try:
        p = inside(base, part)
    except ValueError:
        return
    assert os.path.realpath(p).startswith(os.path.realpath(base) + os.sep)


# --- class 7: checks before the simulation --------------------------------------------------
def test_unknown_signals_are_refused_before_the_run(tmp_path, capsys, monkeypatch):
    from mmcsim.studies.scenario import Scenario

    def boom(self, *a, **k):
        raise AssertionError("the simulation must not start")

    monkeypatch.setattr(Scenario, "run", boom)
    rc = cli.main(["run", "ac_C", "--signals", "u_g,nope", "--out", str(tmp_path / "o"), "-q"])
    assert rc == 2 and "nope" in capsys.readouterr().err
    f = tmp_path / "c.toml"
    f.write_text('[output]\nsignals = ["u_g", "nope"]\n')
    assert cli.main(["run", str(f), "--out", str(tmp_path / "o"), "-q"]) == 2
    assert "output.signals" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_an_unwritable_output_folder_is_refused_first(tmp_path, capsys, monkeypatch):
    import mmcsim.io.paths as paths
    from mmcsim.studies.scenario import Scenario

    monkeypatch.setattr(Scenario, "run", lambda *a, **k: pytest.fail("ran"))
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    # as root every folder is writable: pretend this one is not
    monkeypatch.setattr(paths.os, "access", lambda p, m: False if Path(p) == ro else
                        real(p, m))
    assert cli.main(["run", "ac_C", "--out", str(ro / "x"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "cannot be written" in err and str(ro) in err and not (ro / "x").exists()


def test_long_names_and_files_are_refused_first(tmp_path, capsys, monkeypatch):
    from mmcsim.studies.scenario import Scenario

    monkeypatch.setattr(Scenario, "run", lambda *a, **k: pytest.fail("ran"))
    assert cli.main(["run", "ac_C", "--out", str(tmp_path / ("y" * 300)), "-q"]) == 2
    assert "255" in capsys.readouterr().err
    f = tmp_path / "afile"
    f.write_text("x")
    assert cli.main(["run", "ac_C", "--out", str(f / "sub"), "-q"]) == 2
    assert "file" in capsys.readouterr().err
    toml = tmp_path / "d.toml"
    toml.write_text(f'description = "{"d" * 1_000_000}"\n')
    assert cli.main(["run", str(toml), "--out", str(tmp_path / "o"), "-q"]) == 2
    assert "'description'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_check_output_folder_creates_nothing(tmp_path):
    from mmcsim.io.paths import NAME_MAX_CHARS as limit
    from mmcsim.io.paths import check_output_folder

    assert limit == NAME_MAX_CHARS
    p = check_output_folder(tmp_path / "a" / "b")
    assert p == tmp_path / "a" / "b" and not (tmp_path / "a").exists()


# --- class 8: output files ------------------------------------------------------------------
def test_compare_into_a_folder_with_a_trailing_slash(result, tmp_path, capsys):
    out = tmp_path / "cmpdir"
    assert cli.main(["plot", str(result), str(result), "--kind", "compare",
                     "--out", f"{out}/"]) == 0
    assert out.is_dir()
    assert sorted(p.name for p in out.iterdir()) == ["compare_horizontal.png",
                                                     "compare_vertical.png"]


def test_force_removes_the_previous_runs_figures(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(["run", "ac_C", *SHORT, "--out", str(out), "-q", "--no-figure"]) == 0
    assert cli.main(["plot", str(out / "result.nc"), "--kind", "udiff0"]) == 0
    assert cli.main(["export", str(out / "result.nc"), "--format", "csv",
                     "--signals", "U0dc"]) == 0
    (out / "notes.txt").write_text("mine")
    assert (out / "udiff0.png").exists() and (out / "signals.csv").exists()
    assert cli.main(["run", "ac_C", *SHORT, "--out", str(out), "-q", "--no-figure",
                     "--force"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "config.json", "config.toml", "metrics.csv", "notes.txt", "result.nc"]


def test_export_and_plot_do_not_overwrite_named_files(result, tmp_path, capsys):
    target = tmp_path / "existing.csv"
    target.write_text("keep me")
    assert cli.main(["export", str(result), "--format", "csv", "--out", str(target)]) == 2
    assert "--force" in capsys.readouterr().err and target.read_text() == "keep me"
    assert cli.main(["export", str(result), "--format", "csv", "--out", str(target),
                     "--force"]) == 0
    assert target.read_text().startswith("time [s]")
    png = tmp_path / "f.png"
    png.write_text("keep")
    assert cli.main(["plot", str(result), "--kind", "udiff0", "--out", str(png)]) == 2
    assert png.read_text() == "keep"


def test_binary_and_binary32_exclude_each_other(result, capsys):
    assert cli.main(["export", str(result), "--binary", "--binary32"]) == 2
    err = capsys.readouterr().err
    assert "not allowed with" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("kind", ["", " ", ",", ", ,"])
def test_an_empty_plot_kind_is_refused(result, kind, capsys):
    assert cli.main(["plot", str(result), "--kind", kind]) == 2
    assert "'--kind'" in capsys.readouterr().err


def test_files_get_the_usual_permissions(tmp_path, result):
    from mmcsim.sweep.runner import run_sweep
    from mmcsim.sweep.study import study_from_dict

    old = os.umask(0o022)
    try:
        st_ = study_from_dict({"study": {"name": "perm", "save_netcdf": True},
                               "base": {"sim": {"t_end": 0.01, "rec_dt": 1e-3}},
                               "axes": {"op.P": [0.9]}})
        run_sweep(st_, tmp_path / "sw", backend="serial", progress=False)
        for p in [tmp_path / "sw" / "results.csv", tmp_path / "sw" / "study.json",
                  *(tmp_path / "sw" / "runs").iterdir()]:
            assert stat.S_IMODE(p.stat().st_mode) == 0o644, p
    finally:
        os.umask(old)

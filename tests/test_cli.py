"""The ``mmcsim`` command line through ``mmcsim.cli.main([...])``: exit codes and files."""

from __future__ import annotations

import subprocess
import sys

import matplotlib

matplotlib.use("Agg")

import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from mmcsim import cli  # noqa: E402
from mmcsim.config import load_scenario_file  # noqa: E402
from mmcsim.results import Result  # noqa: E402
from mmcsim.results.needs import METRIC_SIGNALS  # noqa: E402
from mmcsim.studies.scenario import Scenario  # noqa: E402

SHORT = ["--set", "sim.t_end=0.3", "--set", "fault.t_start=0.1", "--set", "fault.t_clear=0.2"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "case"
    assert cli.main(["run", "ac_C", *SHORT, "--out", str(out), "--quiet"]) == 0
    return out


def test_run_writes_all_outputs(run_dir, capsys):
    names = sorted(p.name for p in run_dir.iterdir())
    assert names == ["config.json", "config.toml", "metrics.csv", "result.nc", "summary.png"]
    res = Result.load(run_dir / "result.nc")
    assert res.status == "completed" and res.time[-1] == pytest.approx(0.3, abs=1e-3)
    sc = load_scenario_file(run_dir / "config.toml").scenario
    assert sc == Scenario.from_result(res)
    assert (sc.name, sc.control.method, sc.sim.model, sc.sim.rec_dt) == (
        "ac_C", 4, "averaged", cli.DEFAULT_REC_DT)
    m = pd.read_csv(run_dir / "metrics.csv")
    assert list(m.columns[:3]) == ["scenario", "method", "model"]
    assert m.loc[0, "status"] == "completed" and 0 < m.loc[0, "peak_E_ul_rel"] < 1


def test_run_summary_line_and_default_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc = cli.main(["run", *SHORT, "--method", "2", "--quiet", "--no-figure"])
    out = capsys.readouterr().out.strip().splitlines()
    assert rc == 0 and len(out) == 1
    assert out[0].startswith("ac_C (Method 2, averaged, 0.3 s simulated): completed")
    assert out[0].endswith("-> out/ac_C-m2-averaged/")
    assert (tmp_path / "out" / "ac_C-m2-averaged" / "result.nc").is_file()


def test_run_toml_file_and_signals(tmp_path, capsys):
    f = tmp_path / "case.toml"
    f.write_text('base = "internal_C"\nmethod = 3\nname = "intC"\n[sim]\nt_end = 0.25\n'
                 '[fault]\nt_start = 0.1\nt_clear = 0.2\n[output]\nsignals = ["u_g", "E_ul_f"]\n')
    out = tmp_path / "o"
    assert cli.main(["run", str(f), "--out", str(out), "-q", "--no-figure"]) == 0
    res = Result.load(out / "result.nc")
    # the chosen signals and those the metrics need (mmcsim.results.needs.METRIC_SIGNALS)
    assert set(res.signals) == {"u_g", "E_ul_f", *METRIC_SIGNALS}
    assert res.config["control"]["method"] == 3 and res.config["name"] == "intC"
    assert load_scenario_file(out / "config.toml").signals == ("u_g", "E_ul_f")
    # --method on the command line wins over the file (--force: the folder is not empty)
    assert cli.main(["run", str(f), "--method", "0", "--out", str(out), "-q",
                     "--no-figure", "--force"]) == 0
    assert Result.load(out / "result.nc").config["control"]["method"] == 0


@pytest.mark.parametrize(("args", "needle"), [
    (["run", "nope"], "neither a built-in scenario"),
    (["run", "missing.toml"], "no scenario file"),
    (["run", "ac_C", "--set", "params.N=0"], "'params.N' = 0"),
    (["run", "ac_C", "--set", "sim.colour=1"], "'colour'"),
    (["plot", "missing.nc"], "no result file"),
])
def test_errors_are_one_line_with_code_2(tmp_path, capsys, args, needle):
    rc = cli.main([*args, "--out", str(tmp_path / "x")] if args[0] == "run" else args)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.startswith("mmcsim: error: ") and needle in err and "\n" not in err
    assert not (tmp_path / "x").exists()


def test_run_refuses_a_non_empty_output_folder(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "result.nc").write_bytes(b"an earlier run")
    rc = cli.main(["run", "ac_C", *SHORT, "--out", str(out), "-q", "--no-figure"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err
    assert str(out) in err and "--force" in err and "--out" in err
    assert (out / "result.nc").read_bytes() == b"an earlier run"  # untouched, nothing run
    # the default folder is guarded too (a rerun of config.toml would land on the original)
    assert cli.main(["run", "ac_C", *SHORT, "--out", str(out), "-q", "--no-figure",
                     "--force"]) == 0
    assert Result.load(out / "result.nc").status == "completed"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli.main(["run", "ac_C", *SHORT, "--out", str(empty), "-q", "--no-figure"]) == 0


def test_rerun_of_config_toml_does_not_overwrite_the_original(run_dir, tmp_path,
                                                               monkeypatch, capsys):
    import shutil

    monkeypatch.chdir(tmp_path)
    orig = tmp_path / "out" / "ac_C-m4-averaged"
    shutil.copytree(run_dir, orig)
    before = (orig / "result.nc").read_bytes()
    rc = cli.main(["run", str(orig / "config.toml"), "--set", "fault.t_clear=0.25", "-q",
                   "--no-figure"])
    assert rc == 2 and "--force" in capsys.readouterr().err
    assert (orig / "result.nc").read_bytes() == before


def test_unrecorded_output_signal_names_the_file(tmp_path, capsys):
    f = tmp_path / "sig.toml"
    f.write_text('base = "ac_C"\n[sim]\nt_end = 0.05\nrec_dt = 5e-4\n[fault]\nt_start = 0.02\n'
                 't_clear = 0.03\n[output]\nsignals = ["u_g", "nope"]\n')
    assert cli.main(["run", str(f), "--out", str(tmp_path / "o"), "-q", "--no-figure"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mmcsim: error: {f}: parameter 'output.signals'") and "nope" in err


def test_bad_toml_file_names_key(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("[control]\nv_sm_max = -1.0\n")
    assert cli.main(["run", str(f), "--out", str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "'control.v_sm_max' = -1.0" in err


def test_tripped_run_exits_zero(tmp_path, capsys):
    rc = cli.main(["run", "ac_C", *SHORT, "--set", "control.v_sm_max=1.1", "--out",
                   str(tmp_path), "-q", "--no-figure"])
    line = capsys.readouterr().out
    assert rc == 0 and "TRIPPED at" in line and "overvoltage" in line
    assert Result.load(tmp_path / "result.nc").tripped


def test_bound_violation_exits_nonzero(tmp_path, capsys, monkeypatch):
    orig = Scenario.run

    def run(self, progress=None, raise_on_bound=False, allow_large=False):
        res = orig(self, progress=progress, allow_large=allow_large)
        res.attrs["status"] = "numerical or physical bound violated"
        return res

    monkeypatch.setattr(Scenario, "run", run)
    rc = cli.main(["run", "ac_C", *SHORT, "--out", str(tmp_path), "-q", "--no-figure"])
    err = capsys.readouterr().err
    assert rc == 1 and "bound violated" in err
    assert (tmp_path / "result.nc").is_file()  # the partial result is still kept


def test_list(capsys):
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    for needle in ("ac_C ", "internal_D_dev10", "  4  U_diff + U_sum", "submodule ", "compare"):
        assert needle in out
    assert cli.main(["list", "methods"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 9  # header, Methods 0-6, how to add one
    assert "package.module:function" in lines[-1]


def test_plot(run_dir, tmp_path, capsys):
    assert cli.main(["plot", str(run_dir / "result.nc"), "--kind", "energies",
                     "--out", str(tmp_path / "e.png")]) == 0
    assert (tmp_path / "e.png").read_bytes()[:4] == b"\x89PNG"
    assert cli.main(["plot", str(run_dir / "result.nc"), str(run_dir / "result.nc"),
                     "--kind", "compare", "--out", str(tmp_path / "c.svg")]) == 0
    assert (tmp_path / "c.svg").is_file() and (tmp_path / "c_horizontal.svg").is_file()
    assert cli.main(["plot", str(run_dir / "result.nc"), "--kind", "pie"]) == 2


def test_plot_out_folder_for_several_figures(run_dir, tmp_path, capsys):
    import shutil

    nc = str(run_dir / "result.nc")
    folder = tmp_path / "figs"
    assert cli.main(["plot", nc, "--kind", "vertical,udiff0", "--out", str(folder)]) == 0
    assert sorted(p.name for p in folder.iterdir()) == ["udiff0.png", "vertical.png"]
    assert not (run_dir / "vertical.png").exists()  # not silently written next to the result
    # several results: names prefixed with the result's folder name
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(run_dir / "result.nc", other / "result.nc")
    folder2 = tmp_path / "figs2"
    assert cli.main(["plot", nc, str(other / "result.nc"), "--kind", "udiff0,compare",
                     "--out", str(folder2)]) == 0
    assert sorted(p.name for p in folder2.iterdir()) == [
        "case_udiff0.png", "compare_horizontal.png", "compare_vertical.png",
        "other_udiff0.png"]
    # a file name for several figures is an error, not silently ignored
    capsys.readouterr()
    assert cli.main(["plot", nc, "--kind", "vertical,udiff0", "--out",
                     str(tmp_path / "one.png")]) == 2
    err = capsys.readouterr().err
    assert "'--out'" in err and "folder" in err and "\n" not in err.strip()
    assert not (tmp_path / "one.png").exists()


def test_export_comtrade_and_csv(run_dir, tmp_path, capsys):
    comtrade = pytest.importorskip("comtrade")
    stem = tmp_path / "rec"
    assert cli.main(["export", str(run_dir / "result.nc"), "--format", "comtrade", "--rev",
                     "1999", "--binary", "--signals", "u_g,i_dc", "--rate", "2000",
                     "--out", str(stem)]) == 0
    rec = comtrade.load(str(stem) + ".cfg", str(stem) + ".dat")
    assert (rec.rev_year, rec.ft, rec.analog_count, rec.total_samples) == (
        "1999", "BINARY", 4, 601)  # 0 .. 0.3 s at 2 kHz, the last sample at t_end
    assert cli.main(["export", str(run_dir / "result.nc"), "--format", "csv", "--signals",
                     "E_ul_f,U0dc", "--out", str(tmp_path / "s.csv")]) == 0
    df = pd.read_csv(tmp_path / "s.csv")
    assert list(df.columns) == ["time [s]", "E_ul_f_a [J]", "E_ul_f_b [J]", "E_ul_f_c [J]",
                                "U0dc [V]"]
    assert cli.main(["export", str(run_dir / "result.nc"), str(run_dir / "result.nc"),
                     "--format", "csv", "--metrics", "--out", str(tmp_path / "m.csv")]) == 0
    assert len(pd.read_csv(tmp_path / "m.csv")) == 2
    assert cli.main(["export", str(run_dir / "result.nc"), "--rev", "1999", "--binary32",
                     "--out", str(tmp_path / "z")]) == 2


def test_export_out_folder_for_several_results(run_dir, tmp_path, capsys):
    import shutil

    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(run_dir / "result.nc", other / "result.nc")
    ncs = [str(run_dir / "result.nc"), str(other / "result.nc")]
    csv_dir = tmp_path / "csv"
    assert cli.main(["export", *ncs, "--format", "csv", "--signals", "U0dc", "--out",
                     str(csv_dir)]) == 0
    assert sorted(p.name for p in csv_dir.iterdir()) == ["case_signals.csv",
                                                         "other_signals.csv"]
    assert not (run_dir / "signals.csv").exists()
    ct_dir = tmp_path / "ct"
    assert cli.main(["export", *ncs, "--format", "comtrade", "--signals", "u_g", "--out",
                     str(ct_dir)]) == 0
    names = {p.name for p in ct_dir.iterdir()}
    assert {"case_ac_C.cfg", "case_ac_C.dat", "other_ac_C.cfg", "other_ac_C.dat"} <= names
    assert all(n.startswith(("case_ac_C.", "other_ac_C.")) for n in names)
    # one result into an existing folder: the default names inside it
    assert cli.main(["export", ncs[0], "--format", "csv", "--signals", "U0dc", "--out",
                     str(ct_dir)]) == 0
    assert (ct_dir / "signals.csv").is_file()
    capsys.readouterr()
    assert cli.main(["export", *ncs, "--format", "csv", "--out",
                     str(tmp_path / "s.csv")]) == 2
    err = capsys.readouterr().err
    assert "'--out'" in err and "folder" in err
    assert not (tmp_path / "s.csv").exists()


SUBCOMMANDS = ["run", "list", "plot", "export", "compare", "reproduce", "sweep", "map", "score"]


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_help_shows_an_example(sub, capsys):
    assert cli.main([sub, "--help"]) == 0
    out = capsys.readouterr().out
    assert "example" in out and f"mmcsim {sub}" in out
    assert "not available" not in capsys.readouterr().err


def test_one_module_per_command_imported_directly():
    import inspect

    assert [m.NAME for m in cli.COMMANDS] == SUBCOMMANDS
    assert [m.__name__ for m in cli.COMMANDS] == [f"mmcsim.cli.{s}" for s in SUBCOMMANDS]
    assert "importlib" not in inspect.getsource(cli)
    for m in cli.COMMANDS:
        assert callable(m.add_arguments) and callable(m.main) and m.EPILOG.count("130")


def test_top_level_help_and_version(capsys):
    assert cli.main([]) == 0
    assert "run" in capsys.readouterr().out
    assert cli.main(["--version"]) == 0
    assert cli.main(["frobnicate"]) == 2


def test_top_level_help_lists_every_command(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for sub in SUBCOMMANDS:
        assert f"    {sub}" in out


def test_python_dash_m():
    r = subprocess.run([sys.executable, "-m", "mmcsim", "list", "models"], capture_output=True,
                       text=True)
    assert r.returncode == 0 and "averaged" in r.stdout


def test_list_signals_names_every_recorded_signal(capsys):
    from mmcsim.sim.signals import SIGNALS

    assert cli.main(["list", "signals"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()[1:]]
    assert names == sorted(SIGNALS)


def test_score_passes_its_run_options_on(monkeypatch, tmp_path):
    """--scheduler, --allow-large and --netcdf reach the bench (not only --jobs/--backend)."""
    import mmcsim.sweep.score as score_mod
    from mmcsim.cli import main

    seen = {}

    def fake(methods, out, **kw):
        seen.update(kw)
        raise KeyboardInterrupt  # stop before any work; the command reports an interrupt

    monkeypatch.setattr(score_mod, "score", fake)
    main(["score", "4", "--against", "5", "--out", str(tmp_path / "s"), "--scheduler",
          "tcp://127.0.0.1:1", "--allow-large", "--netcdf", "-q"])
    assert seen["scheduler"] == "tcp://127.0.0.1:1" and seen["backend"] == "dask"
    assert seen["allow_large"] is True and seen["netcdf"] is True


@pytest.mark.parametrize(("argv", "flag"), [
    (["reproduce", "--methods", "4, 7"], "--methods"),
    (["map", "--preset", "sequence", "--methods", "4, 7"], "--methods"),
    (["score", "4", "--against", "4, 7"], "--against"),
])
def test_method_lists_are_read_by_one_parser(argv, flag, tmp_path, capsys, monkeypatch):
    """Every option that lists methods reads them alike and refuses a bad item before any
    work with the same message; the list the bench receives is the parsed one."""
    import mmcsim.sweep.score as score_mod

    monkeypatch.setattr(score_mod, "score", lambda *a, **k: pytest.fail("the work started"))
    assert cli.main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"parameter '{flag}' = '4, 7' is not allowed: give a comma-separated list" in err
    assert not (tmp_path / "o").exists()


def test_score_reads_its_method_lists(monkeypatch, tmp_path):
    import mmcsim.sweep.score as score_mod

    seen = {}

    def fake(methods, out, against, **kw):
        seen.update(methods=methods, against=against, scenarios=kw["scenarios"])
        raise KeyboardInterrupt

    monkeypatch.setattr(score_mod, "score", fake)
    cli.main(["score", "5", "--against", " 0,4,,", "--scenarios", "ac_C, internal_D", "--out",
              str(tmp_path / "s"), "-q"])
    assert seen == {"methods": [5], "against": [0, 4], "scenarios": ["ac_C", "internal_D"]}

"""Issue 10, classes 5, 6 and 10 (command-line side): scenario-file defaults, the guide's
worked examples, results saved with ``[output] signals``, feedback while running."""

from __future__ import annotations

import io
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from mmcsim import cli  # noqa: E402
from mmcsim.config import loads_scenario  # noqa: E402

DEFAULT_REC_DT = 5e-4  # the user guide's recording interval of files and built-in scenarios

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "user-guide.md"


def guide_toml_blocks() -> list[str]:
    return re.findall(r"```toml\n(.*?)```", GUIDE.read_text(), re.S)


# --- class 5: defaults of a scenario file ---------------------------------------------------
def test_a_file_without_base_starts_from_the_rated_point():
    sf = loads_scenario('[fault]\nkind = "bollen"\nsag_type = "C"\n', source="f.toml")
    sc = sf.scenario
    assert (sc.name, sc.sim.t_end, sc.sim.rec_dt, sc.control.method, sc.sim.model) == (
        "rated", 3.0, DEFAULT_REC_DT, 4, "averaged")
    assert (sc.fault.t_start, sc.fault.t_clear) == (0.5, 2.0)
    assert loads_scenario("").scenario == loads_scenario('base = "rated"').scenario


def test_base_rated_with_a_sag_clears_before_the_end():
    sc = loads_scenario('base = "rated"\n[fault]\nkind = "bollen"\nsag_type = "D"\n'
                        'V = 0.5\n').scenario
    assert sc.fault.t_clear < sc.sim.t_end
    sc = loads_scenario('base = "rated"\ntiming = "paper"\n[fault]\nkind = "bollen"\n'
                        'sag_type = "D"\n').scenario
    assert (sc.fault.t_start, sc.fault.t_clear, sc.sim.t_end) == (2.0, 5.0, 7.0)


def test_a_built_in_base_records_at_half_a_millisecond():
    assert loads_scenario('base = "ac_C"').scenario.sim.rec_dt == DEFAULT_REC_DT == 5e-4
    assert loads_scenario('base = "ac_C"\n[sim]\nrec_dt = 1e-3').scenario.sim.rec_dt == 1e-3


def test_a_fault_that_does_not_clear_is_warned_about(tmp_path, capsys):
    f = tmp_path / "w.toml"
    f.write_text('base = "ac_C"\n[sim]\nt_end = 0.6\n')
    assert cli.main(["run", str(f), "--out", str(tmp_path / "o"), "-q", "--no-figure"]) == 0
    err = capsys.readouterr().err
    assert "mmcsim: warning: fault.t_clear = 2 s is not before sim.t_end = 0.6 s" in err


def test_the_guide_toml_blocks_load():
    blocks = guide_toml_blocks()
    assert len(blocks) >= 4
    for b in blocks:
        loads_scenario(b, source="user-guide.md")


@pytest.mark.parametrize("name", ["sagD40", "jump30", "mmc500"])
def test_the_guide_worked_examples_run(name, tmp_path, capsys):
    block = next(b for b in guide_toml_blocks() if f'name = "{name}"' in b)
    f = tmp_path / f"{name}.toml"
    f.write_text(block)
    out = tmp_path / "o"
    assert cli.main(["run", str(f), "--out", str(out), "-q", "--no-figure"]) == 0
    line = capsys.readouterr().out
    assert line.startswith(f"{name} (Method ")
    assert "completed" in line or "TRIPPED" in line
    m = pd.read_csv(out / "metrics.csv")
    assert m.loc[0, "scenario"] == name


# --- class 6: results saved with [output] signals -------------------------------------------
@pytest.fixture(scope="module")
def trimmed(tmp_path_factory):
    """The guide's own case.toml (first TOML block), on the averaged model."""
    d = tmp_path_factory.mktemp("case")
    f = d / "case.toml"
    f.write_text(guide_toml_blocks()[0])
    out = d / "o"
    assert cli.main(["run", str(f), "--model", "averaged", "--out", str(out), "-q",
                     "--no-figure"]) == 0
    return out / "result.nc"


def test_export_metrics_works_on_a_trimmed_result(trimmed, tmp_path, capsys):
    assert cli.main(["export", str(trimmed), "--format", "csv", "--metrics", "--out",
                     str(tmp_path / "m.csv")]) == 0
    m = pd.read_csv(tmp_path / "m.csv")
    orig = pd.read_csv(trimmed.parent / "metrics.csv")
    for col in ("peak_E_ul_rel", "U0_saturated_s", "I_sum_ac_limited_s"):
        assert m.loc[0, col] == pytest.approx(orig.loc[0, col], rel=1e-5, nan_ok=True)


def test_plot_names_what_a_trimmed_result_lacks(trimmed, tmp_path, capsys):
    assert cli.main(["plot", str(trimmed), "--kind", "summary", "--out",
                     str(tmp_path / "s.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot draw 'summary'" in err and "'v_max'" in err and "[output] signals" in err
    assert "\n" not in err and not (tmp_path / "s.png").exists()
    assert cli.main(["plot", str(trimmed), "--kind", "energies,udiff0", "--out",
                     str(tmp_path / "figs")]) == 0


# --- class 10: feedback ---------------------------------------------------------------------
def test_compilation_is_announced(tmp_path, capsys, monkeypatch):
    import mmcsim.cli.run as run

    monkeypatch.setattr(run, "engine_needs_compiling", lambda model: True)
    args = ["run", "ac_C", "--set", "sim.t_end=0.03", "--set", "fault.t_start=0.01",
            "--set", "fault.t_clear=0.02", "--no-figure"]
    assert cli.main([*args, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "compiling the simulation engine (first run only, under a minute)" in err
    assert cli.main([*args, "--out", str(tmp_path / "b"), "-q"]) == 0
    assert "compiling" not in capsys.readouterr().err
    monkeypatch.undo()
    assert run.engine_needs_compiling.__module__.startswith("mmcsim")  # the real probe
    for model in ("averaged", "submodule"):
        assert run.engine_needs_compiling(model) in (True, False, None)
    # the averaged loop has just run in this process: nothing to compile for that model
    assert run.engine_needs_compiling("averaged") in (False, None)


def test_the_progress_bar_leaves_its_line(monkeypatch):
    from mmcsim.cli.run import progress_bar

    buf = io.StringIO()
    bar, cb = progress_bar(1.0, False, stream=buf, force=True, delay=0.0)
    cb(0.5, 1.0)
    cb(1.0, 1.0)
    bar.close()
    text = buf.getvalue()
    assert "s simulated" in text and text.endswith("\n")
    assert progress_bar(1.0, True, stream=buf, force=True) == (None, None)


def test_recorded_signals_match_a_run():
    """``--signals`` is checked against mmcsim.sim.signals.recorded_signals(): it must list
    exactly what a run records (a drift in the engine's layout fails here)."""
    from mmcsim.sim.signals import recorded_signals
    from mmcsim.studies.paper import paper_scenario

    ds = paper_scenario("rated", model="averaged").with_(sim={"t_end": 0.01}).run().to_xarray()
    assert set(recorded_signals()) == {str(v) for v in ds.data_vars if "time" in ds[v].dims}

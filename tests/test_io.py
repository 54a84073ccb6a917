"""Result files and exports: netCDF round trip and atomicity, COMTRADE read back with the
independent ``comtrade`` package, CSV, TOML scenario files."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from mmcsim.config import (
    dumps_toml,
    load_scenario_file,
    loads_scenario,
    parse_set_overrides,
    scenario_toml,
    write_config,
)
from mmcsim.io import load_result, save_result, write_comtrade, write_metrics_csv, write_signals_csv
from mmcsim.io.comtrade import INT_RANGE, quantisation_steps
from mmcsim.io.signals import parse_signal_specs, select_channels
from mmcsim.studies import paper_scenario

SIGNALS = "u_g,i_s,i_arm:ua,lb,i_dc,E_ul_f,U0dc"
#: the 13 channels SIGNALS names, written out by hand (variable, component)
CHANNELS = [("u_g", "a"), ("u_g", "b"), ("u_g", "c"), ("i_s", "a"), ("i_s", "b"), ("i_s", "c"),
            ("i_arm", "ua"), ("i_arm", "lb"), ("i_dc", None), ("E_ul_f", "a"), ("E_ul_f", "b"),
            ("E_ul_f", "c"), ("U0dc", None)]


@pytest.fixture
def comtrade():
    """The independent reader (PyPI ``comtrade``); only the tests that read files back with it
    are skipped without it."""
    return pytest.importorskip("comtrade")


@pytest.fixture(scope="module")
def ds() -> xr.Dataset:
    sc = paper_scenario("ac_C", method=4, model="averaged", rec_dt=2e-4).with_(
        sim={"t_end": 0.3}, fault={"t_start": 0.1, "t_clear": 0.2})
    return sc.run().to_xarray()


# --- netCDF --------------------------------------------------------------------------------

def test_netcdf_round_trip_identical(ds, tmp_path):
    p = save_result(ds, tmp_path / "sub" / "result.nc")
    back = load_result(p)
    prov = ("dependency_versions", "config_json", "created_utc")
    for k in prov:
        assert k in back.attrs
    expected = ds.copy()
    expected.attrs.update({k: back.attrs[k] for k in prov})
    xr.testing.assert_identical(back, expected)
    for v in ds.data_vars:
        assert back[v].dtype == ds[v].dtype
        np.testing.assert_array_equal(back[v].values, ds[v].values)
    deps = json.loads(back.attrs["dependency_versions"])
    assert {"python", "numpy", "numba", "xarray", "h5netcdf"} <= set(deps)
    assert back.attrs["mmcsim_version"] == ds.attrs["mmcsim_version"]
    assert json.loads(back.attrs["config_json"])["sim"]["t_end"] == 0.3
    assert list(tmp_path.joinpath("sub").iterdir()) == [p]  # no temporary left behind


def test_netcdf_interrupted_write_leaves_no_file(ds, tmp_path, monkeypatch):
    target = tmp_path / "result.nc"

    def broken(self, path, *a, **kw):
        with open(path, "wb") as fh:
            fh.write(b"\x89HDF half a file")
        raise KeyboardInterrupt("simulated interruption")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", broken)
    with pytest.raises(KeyboardInterrupt):
        save_result(ds, target)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_netcdf_failed_rewrite_keeps_old_file(ds, tmp_path, monkeypatch):
    target = save_result(ds, tmp_path / "result.nc")
    before = target.read_bytes()

    def broken(self, path, *a, **kw):
        raise OSError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", broken)
    with pytest.raises(OSError):
        save_result(ds, target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["result.nc"]


def test_load_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no result file"):
        load_result(tmp_path / "nope.nc")


# --- COMTRADE ------------------------------------------------------------------------------

CASES = [(1999, "ASCII"), (1999, "BINARY"), (2013, "ASCII"), (2013, "BINARY"),
         (2013, "BINARY32")]


@pytest.mark.parametrize(("rev", "fmt"), CASES)
def test_comtrade_read_back_within_one_step(ds, comtrade, tmp_path, rev, fmt):
    """Written at 4 kHz from a result recorded every 0.2 ms (0 ... 0.3 s, 1501 samples: the
    last row is the state at t_end), read back with the independent ``comtrade`` package.
    Expected samples by direct linear interpolation of the recorded values, not through
    ``resample``: sample n lies at t_n / rec_dt = 1.25 n recorded samples, between
    m = floor(1.25 n) and m + 1 with weight 1.25 n - m; there are floor(0.3 s x 4 kHz) + 1 =
    1201 samples (the last one exactly on the last record).

    Tolerance half a quantisation step (the channel's gain a), the rounding to the integer,
    plus 1e-4 of a step for the gain and offset as written in the .cfg (10 significant
    digits: at most 99998 x 5e-11 = 5e-6 of a step each). Measured 0.49995 of a step."""
    rate = 4000.0
    cfg, dat = write_comtrade(ds, tmp_path / "rec", signals=SIGNALS, rate=rate, rev=rev,
                              data_format=fmt, station="Test station")
    rec = comtrade.load(str(cfg), str(dat), use_double_precision=True)
    chans = select_channels(ds, SIGNALS)
    assert ds.time.size == 1501 and ds.time.values[-1] == pytest.approx(0.3, abs=1e-12)
    n = np.arange(1201)
    pos = 1.25 * n  # exact in binary floating point
    m = np.minimum(np.floor(pos).astype(int), 1499)
    w = pos - m
    direct = []
    for var, comp in CHANNELS:
        x = ds[var].values if comp is None else ds[var].sel({ds[var].dims[1]: comp}).values
        direct.append(x[m] * (1.0 - w) + x[m + 1] * w)
    assert rec.rev_year == str(rev)
    assert rec.ft == fmt
    assert rec.station_name == "Test station"
    assert rec.analog_count == len(chans) == len(CHANNELS) == 13
    assert rec.analog_channel_ids == [c.name for c in chans]
    assert rec.total_samples == n.size
    assert rec.frequency == 50.0
    assert rec.cfg.sample_rates == [[rate, n.size]]
    assert rec.cfg.timemult == 1.0
    assert rec.trigger_time == pytest.approx(0.1, abs=1e-6)  # the fault inception
    np.testing.assert_allclose(np.asarray(rec.time), n / rate, atol=1e-6)  # us time stamps
    steps = quantisation_steps(cfg)
    units = [ch.uu for ch in rec.cfg.analog_channels]
    assert units[:3] == ["V"] * 3 and units[3] == "A"
    for i, c in enumerate(chans):
        ach = rec.cfg.analog_channels[i]
        assert (ach.cmin, ach.cmax) == (-INT_RANGE[fmt], INT_RANGE[fmt])
        assert ach.pors == "P"
        err = np.max(np.abs(np.asarray(rec.analog[i]) - direct[i]))
        assert err <= 0.5001 * steps[c.name], (c.name, err / steps[c.name])
        # the scaling uses the integer range: the step is about range / (2 * INT_RANGE)
        span = np.ptp(direct[i])
        if span > 0:
            assert steps[c.name] <= 1.01 * span / (2 * INT_RANGE[fmt])
    lines = cfg.read_bytes().split(b"\r\n")
    assert lines[0].endswith(str(rev).encode())
    assert lines[1] == b"13,13A,0D"
    n_tail = 2 if rev == 2013 else 0
    assert lines[-3 - n_tail] == fmt.encode() and lines[-2 - n_tail] == b"1"
    if rev == 2013:
        assert lines[-3:-1] == [b"0,0", b"0,0"]


def test_comtrade_binary_layout(ds, tmp_path):
    cfg, dat = write_comtrade(ds, tmp_path / "b", signals="i_dc,u_g:a", rate=1000, rev=1999,
                              data_format="BINARY")
    raw = np.fromfile(dat, dtype=[("n", "<u4"), ("t", "<u4"), ("x", "<i2", (2,))])
    assert raw["n"][0] == 1 and np.all(np.diff(raw["n"]) == 1)
    np.testing.assert_array_equal(raw["t"], np.arange(raw.size) * 1000)  # us at 1 kHz
    assert np.abs(raw["x"]).max() <= 32767 and np.abs(raw["x"]).max() >= 32760


def test_comtrade_rejects_bad_options(ds, tmp_path):
    with pytest.raises(ValueError, match="BINARY32"):
        write_comtrade(ds, tmp_path / "x", rev=1999, data_format="BINARY32")
    with pytest.raises(ValueError, match="'rev'"):
        write_comtrade(ds, tmp_path / "x", rev=2001)
    with pytest.raises(ValueError, match="available are"):
        write_comtrade(ds, tmp_path / "x", signals="nonsense")
    with pytest.raises(ValueError, match="component 'x'"):
        write_comtrade(ds, tmp_path / "x", signals="i_s:x")
    assert list(tmp_path.iterdir()) == []


def test_signal_specs():
    assert parse_signal_specs("u_g, i_arm:ua,lb i_dc") == ["u_g", "i_arm:ua,lb", "i_dc"]
    assert parse_signal_specs(["u_g,i_s"]) == ["u_g", "i_s"]


# --- CSV -----------------------------------------------------------------------------------

def test_signals_csv(ds, tmp_path):
    p = write_signals_csv(ds, tmp_path / "s.csv", signals="i_s,i_dc,E_ul_f:b")
    df = pd.read_csv(p)
    assert list(df.columns) == ["time [s]", "i_s_a [A]", "i_s_b [A]", "i_s_c [A]", "i_dc [A]",
                                "E_ul_f_b [J]"]
    # written with 9 significant digits: 5e-9 relative rounding at most
    np.testing.assert_allclose(df["i_s_b [A]"], ds["i_s"].sel(phase="b").values, rtol=1e-8)
    np.testing.assert_allclose(df.iloc[:, 5], ds["E_ul_f"].sel(phase="b").values, rtol=1e-8,
                               atol=1e-6)
    p2 = write_signals_csv(ds, tmp_path / "r.csv", signals="i_dc", rate=1000)
    df2 = pd.read_csv(p2)
    assert len(df2) == 301  # 0 .. 0.3 s: the last row is the state at t_end
    np.testing.assert_allclose(df2["time [s]"], np.arange(301) / 1000, atol=1e-12)


def test_metrics_csv(tmp_path):
    rows = [{"scenario": "ac_C", "method": 4, "status": "completed", "tripped": False,
             "trip_time_s": math.nan, "peak_E_ul_rel": 0.25},
            {"scenario": "ac_C", "method": 1, "status": "tripped", "tripped": True,
             "trip_time_s": 1.25, "peak_E_ul_rel": 0.9}]
    p = write_metrics_csv(rows, tmp_path / "m.csv")
    text = p.read_text().splitlines()
    assert text[0] == "scenario,method,status,tripped,trip_time_s,peak_E_ul_rel"
    assert text[1] == "ac_C,4,completed,false,,0.25"
    assert text[2] == "ac_C,1,tripped,true,1.25,0.9"


# --- TOML scenario files -------------------------------------------------------------------

def test_toml_round_trip_of_resolved_config(tmp_path):
    sc = paper_scenario("internal_D_dev10", method=2, model="averaged")
    assert loads_scenario(scenario_toml(sc)).scenario == sc
    pt, pj = write_config(sc, tmp_path, signals=("u_g", "i_s"))
    sf = load_scenario_file(pt)
    assert sf.scenario == sc and sf.signals == ("u_g", "i_s")
    assert json.loads(pj.read_text())["control"]["method"] == 2


def test_toml_writes_none_fields_and_reads_them_back(tmp_path):
    sc = paper_scenario("ac_C", method=1, model="submodule")
    assert sc.sim.balancing_period is None and sc.sim.i_abort is None
    text = scenario_toml(sc)
    for key in ("balancing_period", "i_abort", "i_s_pos", "internal_factor"):
        line = next(ln for ln in text.splitlines() if ln.startswith(f"# {key} = none"))
        assert "default" in line
    sim = text.split("[sim]")[1].split("[")[0]
    assert "# balancing_period = none" in sim and "# i_abort = none" in sim
    assert loads_scenario(text).scenario == sc
    pt, pj = write_config(sc, tmp_path)
    assert load_scenario_file(pt).scenario == sc
    assert json.loads(pj.read_text())["sim"]["balancing_period"] is None
    # set values are written as values and read back too
    sc2 = sc.with_(sim={"balancing_period": 2e-4, "i_abort": 5e4},
                   fault={"kind": "internal_singular", "internal_factor": 0.2 + 0.1j})
    text2 = scenario_toml(sc2)
    assert "balancing_period = 0.0002" in text2 and "i_abort = 50000.0" in text2
    assert "internal_factor = [0.2, 0.1]" in text2
    assert loads_scenario(text2).scenario == sc2


def test_toml_base_method_model_and_overrides():
    text = """
base = "ac_D"
method = 1
model = "submodule"
name = "mine"
[sim]
t_end = 1.0
[fault]
t_clear = 0.9
[control]
v_sm_max = 1.3
[output]
signals = ["u_g", "E_ul_f"]
"""
    sf = loads_scenario(text)
    sc = sf.scenario
    assert (sc.name, sc.control.method, sc.sim.model) == ("mine", 1, "submodule")
    assert (sc.fault.kind, sc.fault.sag_type, sc.fault.t_clear) == ("bollen", "D", 0.9)
    assert sc.sim.t_end == 1.0 and sc.control.v_sm_max == 1.3
    assert sf.signals == ("u_g", "E_ul_f")


@pytest.mark.parametrize(("text", "needles"), [
    ("colour = 1", ["'colour'", "allowed"]),
    ("[params]\nNN = 3", ["'NN'", "[params]", "allowed"]),
    ("[params]\nN = 0", ["'params.N'", "= 0", "integer >= 1"]),
    ("[sim]\nt_end = -1.0", ["'sim.t_end'", "-1.0", "> 0"]),
    ("[control]\nmethod = 7", ["'control.method'", "7", "0-6", "package.module:function"]),
    ("method = 7", ["'method'", "7", "0-6", "import path"]),
    ("base = 'ac_X'", ["'base'", "'ac_X'", "ac_C"]),
    ("model = 'fast'", ["'model'", "'fast'", "averaged"]),
    ("[fault]\nkind = 'bollen'\nV = 2.0", ["'fault.V'", "2.0", "[0, 1]"]),
    ("[output]\nsignal = ['u_g']", ["'signal'", "[output]"]),
    ("[output]\nsignals = [1]", ["'output.signals'", "[1]", "list of signal names"]),
    ("output = 3", ["'output'", "table"]),
    ("method = 2\n[control]\nmethod = 3", ["'method'", "contradicts"]),
    ("[sim\nt_end = 1", ["not valid TOML"]),
])
def test_toml_errors_name_the_key(text, needles):
    with pytest.raises(ValueError) as exc:
        loads_scenario(text, source="case.toml")
    msg = str(exc.value)
    assert msg.startswith("case.toml: ")
    for n in needles:
        assert n in msg, (n, msg)


def test_dumps_toml_plain_types():
    d = {"a": 1, "b": 2.5, "c": True, "s": 'q"uote\\n', "l": [1.0, 2.0], "inf": math.inf,
         "none": None, "t": {"x": 1e-5, "y": "z", "u": {"k": [True, False]}}}
    text = dumps_toml(d, header="hello", comments={"none": "TOML has no null"})
    assert "# none = none  (TOML has no null)" in text.splitlines()
    back = tomllib.loads(text)
    d.pop("none")
    assert back == d


def test_parse_set_overrides():
    assert parse_set_overrides(["sim.t_end=0.5", "fault.sag_type=D", "method=2",
                                "control.protection=false"]) == {
        "sim": {"t_end": 0.5}, "fault": {"sag_type": "D"}, "method": 2,
        "control": {"protection": False}}
    with pytest.raises(ValueError, match="section.key=value"):
        parse_set_overrides(["t_end"])


def test_a_prepared_export_carries_its_signals_rate_and_file_type(ds, tmp_path):
    from mmcsim.io.export import prepare_export

    ex = prepare_export(ds, "u_g,i_dc", 5000.0, "BINARY")
    assert [c.name for c in ex.channels] == ["u_g_a", "u_g_b", "u_g_c", "i_dc"]
    t, raw = ex.samples()
    assert raw.shape == (4, t.size) and t.size == ex.n_recorded
    write_comtrade(ex, tmp_path / "a", data_format="BINARY")
    write_comtrade(ds, tmp_path / "b", signals="u_g,i_dc", rate=5000.0, data_format="BINARY")
    assert (tmp_path / "a.dat").read_bytes() == (tmp_path / "b.dat").read_bytes()
    with pytest.raises(ValueError, match="carries its own signals and rate"):
        write_comtrade(ex, tmp_path / "c", signals="u_g", data_format="BINARY")
    with pytest.raises(ValueError, match="prepared for BINARY, not CSV"):
        write_signals_csv(ex, tmp_path / "c.csv")
    with pytest.raises(ValueError, match="'fmt' = 'XLS' is not allowed"):
        prepare_export(ds, fmt="XLS")

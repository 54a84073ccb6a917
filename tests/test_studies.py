"""Studies: stored regression runs, random sags, the paper's robust claims."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmcsim.results.outcomes import run_outcome
from mmcsim.studies import FaultSpec, paper_scenario, run_metrics, scenario_from_dict
from mmcsim.studies.outcomes import agreement, paper_outcome
from mmcsim.studies.reproduce import reproduce

sys.path.insert(0, str(Path(__file__).parent))
import regression_cases  # noqa: E402


@pytest.mark.parametrize("case", sorted(regression_cases.CASES))
def test_regression_against_stored_run(case):
    """A short run against its stored netCDF reference (``tests/regression_cases.py``: the
    paper's sags with the fixed limiter, Methods 0-4; the default configuration with Methods 4
    and 5 on both arm models). Fault 0.1-0.35 s, 0.45 s, recorded every 1 ms.

    Required on every machine: the same status, trip cause and stop time (the same controller
    sample), the same time axis, every stored signal finite (a NaN in new output fails) and
    within ``regression_cases.REL_TOL`` (5.0e-10) of its peak magnitude, the rounding
    allowance of another order of the same floating-point operations, derived there. On the
    machines that wrote or verified the reference, :func:`test_regression_bit_for_bit` asks
    for identity.
    """
    ref = xr.load_dataset(regression_cases.DATA / f"regression_{case}.nc", engine="h5netcdf")
    new = regression_cases.run(case)
    assert new.attrs["status"] == ref.attrs["status"]
    assert new.attrs["trip_cause"] == ref.attrs["trip_cause"]
    assert new.attrs["stop_time_s"] == ref.attrs["stop_time_s"]
    np.testing.assert_array_equal(new.time.values, ref.time.values)
    for v in regression_cases.signals(case):
        a = new[v].values
        b = ref[v].values
        assert a.shape == b.shape, v
        assert np.all(np.isfinite(b)), v  # the reference itself
        assert np.all(np.isfinite(a)), v
        scale = max(float(np.max(np.abs(b))), 1e-9)
        assert float(np.max(np.abs(a - b))) <= regression_cases.REL_TOL * scale, v


def test_regression_tolerance_is_the_rounding_allowance():
    assert regression_cases.REL_TOL == pytest.approx(
        100 * 2.0 ** -52 * regression_cases.T_END / regression_cases.DT, rel=1e-12)
    assert 4e-10 < regression_cases.REL_TOL < 6e-10


@pytest.mark.parametrize("case", sorted(regression_cases.CASES))
def test_regression_bit_for_bit(case):
    """Every stored signal, status and stop time identical to the reference, on the kinds of
    machine known to reproduce it (``fp_platform`` of the writer, ``fp_platforms_identical``
    of those verified since: the compiled loop may round differently on another CPU, where
    this test is skipped and :func:`test_regression_against_stored_run` applies).

    The fixed-limiter cases keep the per-phase limits without the headroom limiter to the bit
    (``control.limiter = "fixed"``); the default-configuration cases guard Method 5 and the
    headroom limiter run by run.
    """
    ref = xr.load_dataset(regression_cases.DATA / f"regression_{case}.nc", engine="h5netcdf")
    if not regression_cases.exact_here(ref):
        pytest.skip(f"reference written on {ref.attrs.get('fp_platform')!r}, this machine is "
                    f"{regression_cases.fp_platform()!r}: exact comparison only where known "
                    "to match (python tests/regression_cases.py --verify adds a machine)")
    new = regression_cases.run(case)
    keys = ("status", "tripped", "stop_time_s", "trip_cause")
    assert {k: new.attrs[k] for k in keys} == {k: ref.attrs[k] for k in keys}
    assert new.time.size == ref.time.size
    for v in regression_cases.signals(case):
        np.testing.assert_array_equal(new[v].values, ref[v].values, err_msg=v)


def test_runs_are_reproducible():
    """Same inputs, same numbers: two runs of one scenario are bit-identical."""
    s = paper_scenario("ac_E", 3, "averaged").with_(
        sim={"t_end": 0.3}, fault={"t_start": 0.1, "t_clear": 0.25})
    a, b = s.run().to_xarray(), s.run().to_xarray()
    for v in ("i_arm", "v_sum", "E_ul_f", "U0dc"):
        np.testing.assert_array_equal(a[v].values, b[v].values)
    assert a.attrs["config_json"] == b.attrs["config_json"]
    assert "mmcsim_version" in a.attrs and a.attrs["mmcsim_version"]


sag_types = st.sampled_from(list("ABCDEFG"))


@st.composite
def fault_specs(draw):
    kind = draw(st.sampled_from(["bollen", "sequence", "internal_singular"]))
    if kind == "bollen":
        return FaultSpec(kind="bollen", sag_type=draw(sag_types),
                         V=draw(st.floats(0.0, 1.0)), phase=draw(st.sampled_from("abc")),
                         t_start=0.05, t_clear=0.2)
    if kind == "internal_singular":
        return FaultSpec(kind="internal_singular", sag_type=draw(st.sampled_from("CDEFG")),
                         phase=draw(st.sampled_from("abc")), t_start=0.05, t_clear=0.2)
    mag = st.floats(0.0, 1.0)
    ang = st.floats(-math.pi, math.pi)
    up = draw(st.floats(0.05, 1.0)) * complex(math.cos(draw(ang)), math.sin(draw(ang)))
    un = draw(mag) * complex(math.cos(draw(ang)), math.sin(draw(ang)))
    u0 = draw(st.floats(0.0, 0.5)) * complex(math.cos(draw(ang)), math.sin(draw(ang)))
    return FaultSpec(kind="sequence", u_pos=up, u_neg=un, u_zero=u0, t_start=0.05,
                     t_clear=0.2)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fault=fault_specs(), method=st.integers(0, 4))
def test_random_sags_end_with_an_outcome(fault, method):
    """Any sag, any method: the run ends with a recorded outcome, never NaN, exception or hang."""
    s = paper_scenario("rated", method, "averaged").with_(sim={"t_end": 0.25}, fault=fault)
    ds = s.run().to_xarray()
    m = run_metrics(ds)
    # with the protection on, the trips (2 pu arm current, 1.4 pu submodule voltage) come long
    # before the solver guard (20 pu, 3 U_dc), so a bound violation would be a defect
    assert m["status"] in ("completed", "tripped"), ds.attrs.get("bound_violation")
    if m["tripped"]:
        assert m["trip_cause"] and 0.0 < m["trip_time_s"] <= 0.25 + 1e-9
    stop = ds.attrs["stop_time_s"]
    good = ds.time.values <= stop
    for v in ("i_arm", "v_sum", "E_ul_f", "U0dc", "I_sum_pos_re"):
        assert np.all(np.isfinite(ds[v].values[good])), v
    # a trip is reported as one exactly when the run tripped (the drift/survives split is
    # checked by hand in test_sweep.py::test_outcome_classification_by_hand)
    assert run_outcome(m) in ("trips", "drifts", "survives")
    assert (run_outcome(m) == "trips") == (m["status"] == "tripped")


def test_paper_outcome_encoding():
    assert paper_outcome("ac_C", 0).outcome == "trips"
    assert paper_outcome("ac_G", 0).outcome == "drifts"
    assert paper_outcome("ac_E", 1).outcome == "drifts"
    assert paper_outcome("ac_D", 3).outcome == "survives"
    assert paper_outcome("internal_C", 2).trip_window_s == (0.0, 0.1)
    assert paper_outcome("internal_F", 3).trip_window_s == (1.0, 1.5)
    assert paper_outcome("internal_E", 4).outcome == "survives"
    assert paper_outcome("internal_D_dev5", 2) is None
    m = {"status": "tripped", "tripped": True, "trip_time_s": 0.55, "sustained_drift": False}
    a = agreement(m, "internal_C", 2, 0.5)
    assert a["outcome_agrees"] is True and a["trip_time_agrees"] is True
    a = agreement(m, "internal_C", 3, 0.5)
    assert a["outcome_agrees"] is True and a["trip_time_agrees"] is False


def test_comparison_on_averaged_model_robust_claims(tmp_path):
    """Integration: the comparison on the arm-averaged model, default (headroom) limiter, short
    timing (fault at 0.5 s, cleared at 2.0 s); each cell's outcome and why.

    - ac_C, Method 0 drifts: the sag is Method 0's singular set, so its AC additive currents
      cannot move the vertical offset of the inception; the headroom limiter does not admit the
      currents that trip it with the fixed limit (``docs/transients.md`` 2.4). Measured drift
      at clearance 0.175 E_arm,n, 3.5x the 0.05 threshold.
    - internal_C, Method 2 drifts: internal sags are Method 2's singular set. Measured 0.142.
    - internal_C, Method 4 drifts: the damped rule attenuates the weak direction of its matrix,
      the one that corrects phase a's offset (``docs/transients.md`` 7). Measured 0.099.
    - ac_C, Method 4 is at the boundary of drifts and survives: it holds a phase-b offset of
      0.10 E_arm,n through the fault with its references at the limit (the vertical
      integrators hold while limited) and corrects most of it in a release at 1.8 s, inside
      the 0.2-s window of the drift figure, which measures 0.0496 against 0.05 (0.025 per
      submodule). The test takes the quantities instead: it completes without a trip and
      recovers after clearance within the 2 % settling time of the vertical loops
      (f_n = 5 Hz, zeta = 0.707: 3.9 / (zeta omega_n) = 0.18 s; measured 0.099 s).
    """
    rows = reproduce(tmp_path, model="averaged", scenarios=["ac_C", "internal_C"],
                     methods=(0, 2, 4), jobs=2, progress=False, figures=True)
    cell = {(r["scenario"], r["method"]): r for r in rows}
    assert cell[("ac_C", 0)]["sim_outcome"] == "drifts"
    assert cell[("internal_C", 2)]["sim_outcome"] == "drifts"
    assert cell[("internal_C", 4)]["sim_outcome"] == "drifts"
    m4 = cell[("ac_C", 4)]
    assert m4["status"] == "completed" and not m4["tripped"]
    assert m4["recovery_time_s"] < 3.9 / (0.707 * 2 * math.pi * 5.0)
    assert (tmp_path / "comparison.csv").exists() and (tmp_path / "report.md").exists()
    assert (tmp_path / "fig_energy_ACsing.png").exists()
    header = (tmp_path / "comparison.csv").read_text().splitlines()[0].split(",")
    for col in ("method", "scenario", "model", "tripped", "trip_time_s", "trip_cause",
                "peak_E_ul_rel", "peak_E_ab_rel", "peak_E_ac_rel", "sustained_drift",
                "U0_saturated_s", "recovery_time_s", "paper_outcome", "outcome_agrees"):
        assert col in header


def test_reproduce_figures_read_each_stored_run_once(result, tmp_path, monkeypatch):
    """draw_all reads every stored run once, however many figures draw it (energy, U_diff^0DC
    and power balance of ac_C; energy, U_diff^0DC and waveforms of internal_C)."""
    import shutil

    import mmcsim.studies.figures as figures

    rows = []
    for scen in ("ac_C", "internal_C"):
        for m in (0, 1, 2, 3, 4):
            f = tmp_path / f"{scen}_m{m}.nc"
            shutil.copy(result, f)
            rows.append({"scenario": scen, "method": m, "file": str(f), "sim_outcome": "survives",
                         "tripped": False, "trip_time_s": math.nan,
                         "trip_after_fault_s": math.nan, "trip_cause": ""})
    reads: dict[str, int] = {}
    load = figures.load_result

    def counted(path):
        reads[str(path)] = reads.get(str(path), 0) + 1
        return load(path)

    monkeypatch.setattr(figures, "load_result", counted)
    figs = figures.draw_all(rows, tmp_path, "short")
    assert sorted(figs) == sorted(["fig:energy_ACsing", "fig:Udiff_0DC_ACsing",
                                   "fig:power_balance", "fig:energy_internal",
                                   "fig:Udiff_0_INTsing", "fig:internal_waveforms"])
    assert reads == {r["file"]: 1 for r in rows}


def test_scenario_validation_names_the_key():
    with pytest.raises(ValueError, match="metod"):
        scenario_from_dict({"control": {"metod": 2}})
    with pytest.raises(ValueError, match="method"):
        scenario_from_dict({"control": {"method": 7}})
    with pytest.raises(ValueError, match="fault.t_clear"):
        scenario_from_dict({"fault": {"kind": "bollen", "t_start": 1.0, "t_clear": 0.5}})
    with pytest.raises(ValueError, match="unknown key"):
        scenario_from_dict({"controll": {}})


@pytest.mark.parametrize("model", ["averaged", "submodule"])
def test_a_run_continued_in_arbitrary_chunks_is_bit_identical(model):
    """The compiled loop carries all its state in LOOP_STATE: a run stepped in chunks that end
    between controller samples (7 plant steps, T_s = 5 steps) gives the same record, bit for
    bit, as the run in one call (the engine's progress bar chunks at whole samples only)."""
    from mmcsim.control.controller import ControlConfig
    from mmcsim.control.interface import paper_controller
    from mmcsim.plant.model import build_plant
    from mmcsim.plant.params import MMCParams, OperatingPoint
    from mmcsim.plant.steady import steady_state
    from mmcsim.sim.engine import SimConfig, loop_records
    from mmcsim.sim.kernel import run_loop

    p = MMCParams(N=20)
    op = OperatingPoint()
    cfg = SimConfig(model=model, t_end=0.01, dt=20e-6, T_s=100e-6, rec_dt=20e-6)
    sched = np.array([[0.0, p.U_base, 0.0, 0.0, 0.0, 0.0, 0.0],
                      [0.004, 0.5 * p.U_base, 0.0, 0.1 * p.U_base, 0.0, 0.0, 0.0]])
    recs = []
    for chunk in (None, 7):
        ss = steady_state(p, op)
        ctrl = paper_controller(p, op, ControlConfig(T_s=cfg.T_s), ss, None,
                                cfg.delay_samples)
        plant = build_plant(p, model, cfg.sorting, ss=ss)
        lc, ls, rec = loop_records(p, cfg)
        n = int(lc[0]["n_steps"])
        while int(ls[0]["step"]) < n and int(ls[0]["code"]) == 0:
            stop = n if chunk is None else min(n, int(ls[0]["step"]) + chunk)
            run_loop(lc[0], plant, ctrl, sched, rec, ls[0], stop)
        assert int(ls[0]["code"]) == 0
        recs.append(rec[: int(ls[0]["ir"])].copy())
    assert recs[0].size == recs[1].size > 400
    for name in recs[0].dtype.names:
        np.testing.assert_array_equal(recs[1][name], recs[0][name], err_msg=name)

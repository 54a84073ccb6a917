"""The per-submodule plant against ngspice (docs/validation.md, "Per-submodule plant against
ngspice"), and the per-submodule recording it replays.

The replay tests need ngspice on PATH (Debian: ``apt-get install ngspice``) and are skipped
without it; the netlist and recording tests run everywhere. Default run: N = 10 per arm,
0.14 s through the fault inception at 0.1 s, both acceptance cases, and one planted netlist
error; ``-m slow``: N = 20, 0.3 s, three cases (docs/validation.md has the runtimes).
"""

from __future__ import annotations

import shutil
from dataclasses import replace

import numpy as np
import pytest

from mmcsim.faults import GridSchedule
from mmcsim.plant.params import MMCParams
from mmcsim.sim.engine import SimConfig
from mmcsim.sim.simulate import simulate
from mmcsim.validation import replay as rp
from mmcsim.validation.netlist import (
    CircuitState,
    SpiceOptions,
    gate_corners,
    grid_expression,
    write_netlist,
)
from mmcsim.validation.ngspice import read_raw

needs_ngspice = pytest.mark.skipif(shutil.which("ngspice") is None,
                                   reason="ngspice is not on PATH (apt-get install ngspice)")

SHORT = {"N": 10, "t_end": 0.14, "t_fault": 0.1}


def _assert_within_bound(r: rp.Replay) -> None:
    b = r.bound["total"]
    print(f"\n{r.case.name}: bound {b:.2e}; " + ", ".join(
        f"{k} {v:.2e}" for k, v in r.errors.items())
          + f"; sorting {r.sorting_violation:.1e}; ngspice {r.info['ngspice_wall_s']:.1f} s, "
          f"{r.info['ngspice_points']} points")
    for group, err in r.errors.items():
        assert err <= b, f"{group}: {err:.3e} of peak > bound {b:.3e} at {r.worst[group]}"
    # each voltage is within b of mmcsim's, so a correct sort is out of order by < 2 b
    assert r.sorting_violation <= 2.0 * b


@needs_ngspice
@pytest.mark.parametrize("case", [rp.NOMINAL, rp.DEVIATIONS], ids=["nominal", "deviations"])
def test_replay_agrees_within_bound(case):
    _assert_within_bound(rp.replay(replace(case, **SHORT)))


@needs_ngspice
def test_replay_detects_a_swapped_arm_inductance(monkeypatch):
    # the netlist gets upper a's and lower a's impedance deviations swapped: 6.5 % of L_arm
    case = replace(rp.DEVIATIONS, N=10, t_end=0.06, t_fault=0.04)
    write = rp.write_netlist

    def swapped(params, *args, **kw):
        d = list(params.arm_z_dev)
        d[0], d[3] = d[3], d[0]
        return write(replace(params, arm_z_dev=tuple(d)), *args, **kw)

    monkeypatch.setattr(rp, "write_netlist", swapped)
    r = rp.replay(case)
    print(f"\nswapped L: {r.errors}")
    assert r.errors["i_arm"] > 10.0 * r.bound["total"]


@needs_ngspice
@pytest.mark.slow
@pytest.mark.parametrize("case", [rp.NOMINAL, rp.DEVIATIONS, rp.EARTHED_DC_RL],
                         ids=["nominal", "deviations", "earthed_dc_rl"])
def test_replay_agrees_within_bound_full(case):
    _assert_within_bound(rp.replay(case))


# ------------------------------------------------------------------ without ngspice
def test_submodule_recording_matches_the_arm_records():
    sc = replace(rp.DEVIATIONS, N=10, t_end=0.02, t_fault=0.01).to_scenario()
    ds = sc.run(record_submodules=True).to_xarray()
    v, ins = ds["v_sm"].values, ds["inserted"].values
    assert v.shape == ins.shape == (ds.sizes["time"], 6, 10)
    vpk = np.abs(v).max()
    assert np.abs(v.sum(axis=2) - ds["v_sum"].values).max() < 1e-12 * 10 * vpk
    assert np.abs((ins * v).sum(axis=2) - ds["u_arm"].values).max() < 1e-12 * 10 * vpk
    # v_max/v_min hold the extremes since the previous row: bounds of the recorded ones
    assert np.all(v.max(axis=2) <= ds["v_max"].values + 1e-9)
    assert np.all(v.min(axis=2) >= ds["v_min"].values - 1e-9)
    # the recording changes nothing else
    plain = sc.run().to_xarray()
    for name in ("i_arm", "v_sum", "u_arm", "E_arm", "u_ref"):
        assert np.array_equal(plain[name].values, ds[name].values), name


def test_submodule_recording_refused_for_the_averaged_model():
    with pytest.raises(ValueError, match="record_submodules"):
        simulate(sim=SimConfig(model="averaged", t_end=0.01), record_submodules=True)


def test_gate_corners_ramp_after_each_change():
    c = gate_corners(np.array([1, 1, 0, 0, 1]), 2e-5, 1e-5)
    assert c == [(0.0, 1), (4e-5, 1), (4e-5 + 1e-5, 0), (8e-5, 0), (8e-5 + 1e-5, 1)]


def test_grid_expression_is_the_schedule():
    # the expression, evaluated by Python (ngspice's ?: as a conditional), against the
    # engine's grid voltage at times before, at and after a sag starting at 0.1 s
    sc = rp.NOMINAL.to_scenario()
    grid = sc.grid()
    table = grid.voltage_table()
    omega = sc.params.omega
    for t0 in (0.0, 0.05, 0.1):
        for k in range(3):
            f = _ternary_to_python(grid_expression(table, k, omega, t0))
            for t in (t0 + 1e-4, 0.0999, 0.1, 0.1001, 0.13):
                if t < t0:
                    continue
                got = eval(f, {"math": __import__("math"), "time": t - t0})
                ref = grid.voltage_abc(t, omega)[k]
                assert abs(got - ref) < 1e-9 * 2.7e5, (t0, k, t)


def _ternary_to_python(expr: str) -> str:
    """'(time < a ? x : y)' (nested in y, innermost first) as Python's conditional."""
    out = expr.replace("cos", "math.cos")
    while "?" in out:
        i = out.rindex("(time <")
        q = out.index("?", i)
        c = out.index(" : ", q)
        depth, e = 0, c + 3
        while depth >= 0:
            depth += {"(": 1, ")": -1}.get(out[e], 0)
            e += 1
        cond, a, b = out[i + 1:q], out[q + 1:c], out[c + 3:e - 1]
        out = out[:i] + f"(({a}) if {cond} else ({b}))" + out[e:]
    return out


def test_write_netlist_refuses_mismatched_input():
    p = MMCParams(N=4, C_SM=1e-4)
    state = CircuitState.from_arms(np.full((6, 4), 1.6e5), np.zeros(6))
    table = GridSchedule((), u_base_phase=p.U_base).voltage_table()
    with pytest.raises(ValueError, match="do not match N = 4"):
        write_netlist(p, table, 2e-5, np.zeros((3, 6, 5), int), state)
    with pytest.raises(ValueError, match="max_step"):
        write_netlist(p, table, 2e-5, np.zeros((3, 6, 4), int), state,
                      opts=SpiceOptions(max_step=4e-5))
    with pytest.raises(ValueError, match="segment_steps"):
        SpiceOptions(segment_steps=0)


def test_read_raw(tmp_path):
    names = ["time", "v(a)", "i(v1)"]
    data = np.arange(12, dtype="<f8").reshape(4, 3)
    head = ("Title: t\nDate: x\nPlotname: Transient Analysis\nFlags: real\n"
            "No. Variables: 3\nNo. Points: 4\nVariables:\n"
            + "".join(f"\t{i}\t{n}\tx\n" for i, n in enumerate(names)) + "Binary:\n")
    f = tmp_path / "a.raw"
    f.write_bytes(head.encode() + data.tobytes())
    v = read_raw(f)
    assert list(v) == names and np.array_equal(v["i(v1)"], data[:, 2])

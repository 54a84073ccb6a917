"""The batched engine: runs side by side in one loop give the bits of their runs alone."""

from __future__ import annotations

import cmath
import math
from dataclasses import replace

import numpy as np
import pytest

from mmcsim.sim.batch import batch_key, run_batch
from mmcsim.sim.batch_kernel import LANES
from mmcsim.sim.engine import run_engine
from mmcsim.sim.prefix import PrefixCache
from mmcsim.sim.simulate import prepare_run, simulate, simulate_batch
from mmcsim.studies.scenario import scenario_from_dict


def sag(ratio, angle_deg, method=4, t_end=0.3, t_start=0.1, **sim):
    """A sequence sag at |U+| = 0.5 pu with |U-| = ratio |U+| at the given angle."""
    un = ratio * 0.5 * cmath.exp(1j * math.radians(angle_deg))
    return scenario_from_dict({
        "sim": {"model": "averaged", "t_end": t_end, "rec_dt": 1e-3, **sim},
        "control": {"method": method},
        "fault": {"kind": "sequence", "u_pos": [0.5, 0.0], "u_neg": [un.real, un.imag],
                  "t_start": t_start, "t_clear": t_start + 0.15}})


def kwargs(sc, prefix=None):
    return sc.simulate_kwargs(prefix=prefix)


def alone(kw):
    s = prepare_run(**kw)
    return s, run_engine(s.params, s.sim, s.table, s.ctrl, op=s.op, plant=s.plant,
                         raise_on_bound=False, state=s.state)


def same_run(a_start, a, b_start, b):
    """Every recorded bit, the status, the stop, the extremes and the end state agree."""
    assert a.status == b.status and a.trip_cause == b.trip_cause
    assert a.stop_time == b.stop_time
    assert a.rec.tobytes() == b.rec.tobytes()
    assert a.last_state.tobytes() == b.last_state.tobytes()
    assert a.attrs["extremes"] == b.attrs["extremes"]
    for f in ("i_arm", "v_sum", "m", "u_arm", "S", "q"):
        assert a_start.plant.st[0][f].tobytes() == b_start.plant.st[0][f].tobytes(), f
    assert a_start.ctrl.st.tobytes() == b_start.ctrl.st.tobytes()
    assert a_start.ctrl.m_state.tobytes() == b_start.ctrl.m_state.tobytes()


@pytest.fixture(scope="module")
def mixed():
    """Ten runs of one batch key: sags of every depth, six methods, a trip, a bound violation."""
    runs = [sag(r, a, m) for r, a, m in [
        (0.2, 0, 4), (1.0825, 30, 5), (1.5, 70, 4), (0.0, 0, 0), (0.6, 120, 6), (2.5, 200, 4),
        (1.2, 300, 3), (0.9, 10, 4), (0.3, 45, 1)]]
    # a lane whose solver guard lies below its fault current: it stops on the bound
    peak = simulate(**kwargs(runs[2])).attrs["i_arm_max_A"]
    runs.append(replace(runs[2], sim=replace(runs[2].sim, i_abort=0.9 * peak)))
    return runs


def test_mixed_batch_matches_runs_alone(mixed):
    singles = [alone(kwargs(sc)) for sc in mixed]
    starts = [prepare_run(**kwargs(sc)) for sc in mixed]
    assert len({batch_key(s) for s in starts}) == 1 and len(starts) > LANES
    outs = run_batch(starts)
    status = [o.status_text for o in outs]
    assert "tripped" in status and "numerical or physical bound violated" in status
    assert status.count("completed") >= 7
    for (sa, a), sb, b in zip(singles, starts, outs, strict=True):
        same_run(sa, a, sb, b)


def test_batch_from_shared_prefixes_matches_runs_alone(mixed):
    """Runs that start from a prefix snapshot (step > 0) batch together, and agree too."""
    cache = PrefixCache()
    simulate(**kwargs(mixed[0], cache))  # stores the prefix
    starts = [prepare_run(**kwargs(sc, cache)) for sc in mixed[:6]]
    steps = {int(s.state[0][0]["step"]) for s in starts}
    assert len(steps) == 1 and steps.pop() > 0
    singles = [alone(kwargs(sc, cache)) for sc in mixed[:6]]
    for (sa, a), sb, b in zip(singles, starts, run_batch(starts), strict=True):
        same_run(sa, a, sb, b)


def test_batch_keys_split_what_cannot_share_a_loop():
    base = sag(0.5, 0)
    other_step = sag(0.5, 0, rec_dt=2e-3)
    other_start = sag(0.5, 0, t_start=0.12)
    sub = replace(base, sim=replace(base.sim, model="submodule"),
                  params=replace(base.params, N=8))
    cache = PrefixCache()
    keys = [batch_key(prepare_run(**kwargs(sc, cache)))
            for sc in (base, other_step, other_start, sub)]
    assert keys[3] is None
    assert len({k for k in keys[:3]}) == 3
    guard = replace(base, sim=replace(base.sim, i_abort=1e4))
    assert batch_key(prepare_run(**kwargs(guard))) == batch_key(prepare_run(**kwargs(base)))


def test_simulate_batch_results_and_errors():
    """simulate_batch gives each call's Result, or the exception the call raised."""
    good = [sag(r, 40) for r in (0.4, 0.8, 1.1)]
    calls = [kwargs(sc) for sc in good]
    calls.insert(1, {**calls[0], "sim": replace(good[0].sim, T_s=2e-4)})  # T_s mismatch
    res = simulate_batch(calls)
    assert isinstance(res[1], ValueError) and "T_s" in str(res[1])
    for r, sc in zip([res[0], *res[2:]], good, strict=True):
        ref = simulate(**kwargs(sc)).to_xarray()
        ds = r.to_xarray()
        for v in ref.data_vars:
            assert np.array_equal(ds[v].values, ref[v].values, equal_nan=True), v


def test_a_failing_batch_runs_its_runs_alone(monkeypatch):
    """A batch whose loop raises gives each run's own result (run again alone)."""
    import mmcsim.sim.batch as batch

    def broken(starts, raise_on_bound):
        raise ZeroDivisionError("division by zero in a lane's controller")

    monkeypatch.setattr(batch, "_run_lanes", broken)
    good = [sag(r, 40) for r in (0.4, 0.8)]
    res = simulate_batch([kwargs(sc) for sc in good])
    for r, sc in zip(res, good, strict=True):
        ref = simulate(**kwargs(sc)).to_xarray()
        assert np.array_equal(r.to_xarray()["i_arm"].values, ref["i_arm"].values)


def test_lanes_of_different_converters_delay_and_start(mixed):
    """Lanes with other parameters, no computation delay, a start between two samples."""
    from mmcsim.sim.engine import run_prefix

    base = mixed[0]
    other = replace(base, params=replace(base.params, C_SM=8e-3, N=400, R_dc=0.5,
                                         L_dc=0.01))
    earthed = replace(base, params=replace(base.params, neutral="earthed"),
                      control=replace(base.control, method=0))
    runs = [base, other, earthed, mixed[5]]
    singles = [alone(kwargs(sc)) for sc in runs]
    starts = [prepare_run(**kwargs(sc)) for sc in runs]
    assert len({batch_key(s) for s in starts}) == 1
    for (sa, a), sb, b in zip(singles, starts, run_batch(starts), strict=True):
        same_run(sa, a, sb, b)
    nodelay = [replace(sc, sim=replace(sc.sim, delay_samples=0)) for sc in runs]
    singles = [alone(kwargs(sc)) for sc in nodelay]
    starts = [prepare_run(**kwargs(sc)) for sc in nodelay]
    for (sa, a), sb, b in zip(singles, starts, run_batch(starts), strict=True):
        same_run(sa, a, sb, b)

    def started_at(sc, n):  # n is not a multiple of the 5 steps per controller sample
        s = prepare_run(**kwargs(sc))
        snap = run_prefix(s.params, s.sim, s.table, s.ctrl, s.plant, n)
        return s._replace(ctrl=snap.ctrl, plant=snap.plant, state=(snap.ls, snap.rec))

    a_starts = [started_at(sc, 2002) for sc in runs[:2]]
    a_outs = [run_engine(s.params, s.sim, s.table, s.ctrl, op=s.op, plant=s.plant,
                         raise_on_bound=False, state=s.state) for s in a_starts]
    b_starts = [started_at(sc, 2002) for sc in runs[:2]]
    for sa, a, sb, b in zip(a_starts, a_outs, b_starts, run_batch(b_starts), strict=True):
        same_run(sa, a, sb, b)

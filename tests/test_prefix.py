"""Runs that share their pre-fault prefix give the same bits as their runs from step 0."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mmcsim.control.controller import frt_table_array
from mmcsim.methods import resolve_method
from mmcsim.methods.registry import _REGISTERED
from mmcsim.results.metrics import run_metrics
from mmcsim.results.outcomes import run_outcome
from mmcsim.sim.prefix import PrefixCache, prefix_key, prefix_steps, run_setup
from mmcsim.studies.scenario import scenario_from_dict

#: one group: Method 0 with a 1 pu arm current trip level, faults from 0.2 s to 0.45 s
SAGS = {"survives": ([0.8, 0.0], [0.0, 0.0]),
        "drifts": ([0.5, 0.0], [0.3, 0.1]),
        "trips": ([0.3, 0.0], [0.3, -0.2])}


def _scenario(sag, method=0, model="averaged", t_start=0.2):
    u_pos, u_neg = sag
    return scenario_from_dict({
        "control": {"method": method, "i_arm_max": 1.0},
        "sim": {"model": model, "t_end": 0.6, "rec_dt": 1e-3},
        "params": {"N": 20} if model == "submodule" else {},
        "fault": {"kind": "sequence", "t_start": t_start, "t_clear": 0.45, "u_pos": u_pos,
                  "u_neg": u_neg}})


def _differs(a, b) -> str | None:
    """The first variable or attribute in which two datasets differ in any bit (None: same)."""
    for k in a.variables:
        x, y = a[k].values, b[k].values
        if x.dtype != y.dtype or x.shape != y.shape:
            return k
        if x.dtype.kind in "fc":
            x, y = x.view(np.uint8), y.view(np.uint8)
        if not np.array_equal(x, y):
            return k
    if set(a.variables) != set(b.variables):
        return "variables"
    ka = {k: v for k, v in a.attrs.items() if k != "wall_time_s"}
    kb = {k: v for k, v in b.attrs.items() if k != "wall_time_s"}
    return None if repr(ka) == repr(kb) else "attrs"


#: a user method whose persistent state changes its output at every sample (a counter)
COUNTER = """
import math
from mmcsim.methods import reference_method

@reference_method(state_size=1)
def counter(inp, par, state, out):
    state[0] += 1.0
    out.Isum_p = complex(50.0 * math.sin(0.003 * state[0]), 0.0)
    out.Isum_n = 0j
    out.scale = 1.0
    out.delivered = 1.0
"""


@pytest.fixture
def counter_method(tmp_path, monkeypatch):
    """The import path of :data:`COUNTER`, in a module outside the source tree."""
    (tmp_path / "prefix_counter.py").write_text(COUNTER, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    return "prefix_counter:counter"


def _same_alone_and_shared(scenarios, cache):
    """Run each scenario from step 0 and with the cache; the names of those that differ."""
    return [i for i, sc in enumerate(scenarios)
            if _differs(sc.run(allow_large=True).to_xarray(),
                        sc.run(allow_large=True, prefix=cache).to_xarray()) is not None]


@pytest.mark.parametrize("model", ["averaged", "submodule"])
def test_a_mixed_group_is_identical_run_by_run(model):
    """A tripping, a drifting and a surviving run of one group, Methods 0 and 5, twice each:
    every run with the shared prefix equals its run from step 0 to the bit, and each group's
    prefix ran once."""
    cache = PrefixCache()
    outcomes = {}
    for method in (0, 5):
        for _ in range(2):
            for name, sag in SAGS.items():
                sc = _scenario(sag, method, model)
                alone = sc.run(allow_large=True).to_xarray()
                shared = sc.run(allow_large=True, prefix=cache).to_xarray()
                assert _differs(alone, shared) is None, (method, name)
                outcomes[method, name] = run_outcome(run_metrics(alone))
    assert cache.misses == 2 and cache.hits == 10 and len(cache) == 2
    # the group is mixed: with the 1 pu arm current level, Method 0 survives, drifts, trips
    if model == "averaged":
        assert [outcomes[0, n] for n in SAGS] == list(SAGS)


def test_the_method_state_and_the_frt_set_point_carry_over(counter_method):
    """A method whose state changes its output every sample (the state at the snapshot must be
    the prefix's, not a fresh one), and runs of one group with different FRT current
    set-points (each continues with its own table): all identical to their runs from step 0,
    and the set-points do change the runs."""
    cache = PrefixCache()
    runs = [_scenario(sag, counter_method) for sag in SAGS.values()]
    for i_s in ([0.0, 0.8], [0.0, -0.5], None):
        fault = {"kind": "sequence", "t_start": 0.2, "t_clear": 0.45, "u_pos": [0.5, 0.0],
                 "u_neg": [0.0, 0.0], **({"i_s_pos": i_s} if i_s else {})}
        runs.append(scenario_from_dict({"control": {"method": 4},
                                        "sim": {"t_end": 0.6, "rec_dt": 1e-3},
                                        "fault": fault}))
    assert _same_alone_and_shared(runs, cache) == []
    assert cache.hits == 4 and cache.misses == 2
    i_s = [sc.run(allow_large=True)["i_s"].values for sc in runs[3:]]
    assert not np.array_equal(i_s[0], i_s[1]) and not np.array_equal(i_s[0], i_s[2])


def test_runs_with_different_prefixes_do_not_share():
    """Another fault start, another method or a run without a fault gets its own prefix (or
    none); each run is still identical to its run from step 0."""
    cache = PrefixCache()
    runs = [_scenario(SAGS["drifts"]), _scenario(SAGS["drifts"], t_start=0.3),
            _scenario(SAGS["drifts"], method=4),
            scenario_from_dict({"sim": {"t_end": 0.3, "rec_dt": 1e-3}})]
    for sc in runs:
        assert _differs(sc.run(allow_large=True).to_xarray(),
                        sc.run(allow_large=True, prefix=cache).to_xarray()) is None
    assert cache.hits == 0 and cache.misses == 3 and len(cache) == 3


def test_prefix_ends_a_controller_period_before_the_first_change():
    every = 5
    table = np.zeros((2, 7))
    for t_change in (0.2, 0.5, 0.50001, 1e-4, 3e-4):
        table[1, 0] = t_change
        n0 = prefix_steps(20e-6, 100e-6, table)
        assert n0 % every == 0 and n0 >= 0
        assert n0 * 20e-6 <= t_change - 100e-6 + 1e-15 or n0 == 0
        assert (n0 + 2 * every) * 20e-6 > t_change  # the last whole period before the margin
    assert prefix_steps(20e-6, 100e-6, np.zeros((1, 7))) == 0


def test_a_method_registered_again_under_its_name_does_not_share():
    """The key holds the method object: a path registered again in the process with another
    kernel (here: Method 4's object under a test name, then Method 2's) starts anew."""
    sc = _scenario(SAGS["drifts"])
    table = sc.grid().voltage_table()
    frt = frt_table_array(sc.grid().frt_table())
    n0 = prefix_steps(sc.sim.dt, sc.sim.T_s, table)
    assert prefix_key(run_setup(sc.params, sc.op, sc.control, sc.sim), table, frt, 0) is None
    keys, held = [], []  # held: as the cache holds its method (no reuse of an id)
    try:
        for m in (4, 2):
            held.append(replace(resolve_method(m), name="tests.prefix:method", builtin=None))
            cc = replace(sc.control, method=held[-1])
            assert cc.method == "tests.prefix:method"
            keys.append(prefix_key(run_setup(sc.params, sc.op, cc, sc.sim), table, frt, n0))
    finally:
        _REGISTERED.pop("tests.prefix:method", None)
    assert keys[0] != keys[1]


def test_the_cache_keeps_the_most_recently_used():
    cache = PrefixCache(size=2)
    res = []
    for t_start in (0.2, 0.3, 0.2, 0.35, 0.3):
        s = _scenario(SAGS["survives"], t_start=t_start)
        res.append(_differs(s.run(allow_large=True).to_xarray(),
                            s.run(allow_large=True, prefix=cache).to_xarray()))
    assert res == [None] * 5
    # 0.2 miss, 0.3 miss, 0.2 hit, 0.35 miss (drops 0.3), 0.3 miss again
    assert (cache.hits, cache.misses, len(cache)) == (1, 4, 2)


def test_the_cache_holds_at_most_its_memory():
    """Snapshots beyond ``max_bytes`` go, the least recently used first; a single snapshot
    larger than the budget is still kept (the next runs of its group use it)."""
    sc = _scenario(SAGS["survives"])
    small = PrefixCache(max_bytes=1)
    for t_start in (0.2, 0.3):
        s = _scenario(SAGS["survives"], t_start=t_start)
        assert _differs(s.run(allow_large=True).to_xarray(),
                        s.run(allow_large=True, prefix=small).to_xarray()) is None
        assert len(small) == 1
    sc.run(allow_large=True, prefix=small)
    assert (small.hits, small.misses) == (0, 3)  # 0.2 was dropped for 0.3

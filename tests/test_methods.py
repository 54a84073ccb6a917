"""The reference-method interface: methods by import path, bad methods, caching, the outputs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import mmcsim
from mmcsim.methods import (
    MethodError,
    builtin_methods,
    method_spec,
    reference_method,
    resolve_method,
)
from mmcsim.sim import MethodFailure, check_method
from mmcsim.studies.paper import paper_scenario

ROOT = Path(__file__).resolve().parents[1]

#: An external package: Method 4's kernel with the clip rule, a method that sets U_diff^0DC
#: to zero and puts nothing on the AC currents, and a counter of its own calls.
EXTPKG = '''
import numpy as np
from numba import njit
from mmcsim.methods import reference_method
from mmcsim.methods.paper import paper_kernel, paper_params, STATE_SIZE

def _clip_params(ctx):
    p = paper_params(4)(ctx)
    p[1], p[2] = 1.0, 1.0   # per-phase limits, the clip rule
    return p

clip4 = reference_method(paper_kernel, params=_clip_params, state_size=STATE_SIZE)

@njit(cache=True)
def nothing(inp, par, state, out):
    out.Isum_p = 0j
    out.Isum_n = 0j
    for k in range(3):
        out.P_und[k] = inp.P_ul[k]
    out.undelivered = (inp.P_ul[0] ** 2 + inp.P_ul[1] ** 2 + inp.P_ul[2] ** 2) ** 0.5
    out.delivered = 0.0
    out.scale = 1.0
    out.hold = 1.0
    out.U0 = 0.0

off = reference_method(nothing, sets=("U0",))

@reference_method(state_size=1)
def counter(inp, par, state, out):
    state[0] += 1.0
    out.Isum_p = complex(1e-6 * state[0], 0.0)
    out.Isum_n = 0j
    out.scale = 1.0
    out.delivered = 1.0
'''


@pytest.fixture(scope="module")
def extpkg(tmp_path_factory):
    """A package in a temporary folder outside the source tree, on sys.path."""
    root = tmp_path_factory.mktemp("ext")
    (root / "extpkg").mkdir()
    (root / "extpkg" / "__init__.py").write_text("")
    (root / "extpkg" / "mod.py").write_text(EXTPKG)
    sys.path.insert(0, str(root))
    yield root
    sys.path.remove(str(root))


def _short(scenario="ac_C", **control):
    s = paper_scenario(scenario, 4, "averaged", rec_dt=1e-3)
    return s.with_(sim={"t_end": 0.3}, fault={"t_start": 0.1, "t_clear": 0.25},
                   control=control)


# ------------------------------------------------------------------------ specs and registry
def test_specs_resolve_to_the_builtins():
    assert [m.builtin for m in builtin_methods()] == [0, 1, 2, 3, 4, 5, 6]
    assert resolve_method("4") is resolve_method(4)
    assert method_spec(" 5 ") == 5
    assert method_spec("6") == 6
    for bad in (7, -1, True, 4.0, "six", "mod:", ":fn", "a b:c", None, [4]):
        with pytest.raises(ValueError, match="parameter 'method'"):
            method_spec(bad)


def test_import_path_errors_name_the_module_and_attribute(extpkg):
    with pytest.raises(ValueError, match="module 'no_such_pkg.mod' does not import"):
        method_spec("no_such_pkg.mod:fn")
    with pytest.raises(ValueError, match="has no attribute 'missing'"):
        method_spec("extpkg.mod:missing")
    with pytest.raises(ValueError, match="is a ndarray, not a function|is a module"):
        method_spec("extpkg.mod:np")
    assert method_spec("extpkg.mod:clip4") == "extpkg.mod:clip4"


def test_method_object_is_registered_under_its_path():
    @reference_method
    def local(inp, par, state, out):
        out.scale = 1.0

    spec = method_spec(local)
    assert spec == "test_methods:test_method_object_is_registered_under_its_path.<locals>.local"
    assert resolve_method(spec) is local
    assert mmcsim.scenario("ac_C", method=local).control.method == spec


# ------------------------------------------------------------------------ the closed loop
def test_builtin_through_the_interface_equals_the_library(extpkg):
    """The external clip4 (the built-in kernel with other parameters) and the built-in
    Method 4 with limit_rule = clip give the same bits: the interface adds nothing."""
    a = _short(limit_rule="clip").run().to_xarray()
    b = _short(method="extpkg.mod:clip4").run().to_xarray()
    for v in ("E_ul_f", "i_arm", "U0dc", "I_sum_pos_re", "I_sum_neg_im", "refcalc_limited"):
        np.testing.assert_array_equal(a[v].values, b[v].values)


def test_optional_outputs_are_read_only_when_declared(extpkg):
    res = _short("internal_D", method="extpkg.mod:off").run()
    ds = res.to_xarray()
    assert np.all(ds["U0dc"].values == 0.0)  # set by the method, no U_diff^0DC loop
    assert np.all(ds["I_sum_pos_re"].values == 0.0)
    assert np.all(ds["refcalc_limited"].values == 0.0)


def test_state_persists_between_updates(extpkg):
    ds = _short(method="extpkg.mod:counter").run().to_xarray()
    n = ds["I_sum_pos_re"].values / 1e-6
    # one update per sample (T_s = 100 us), recorded every 1 ms: 10 updates per row
    np.testing.assert_allclose(np.diff(n[1:-1]), 10.0, rtol=1e-9)


# ------------------------------------------------------------------------ bad methods
BAD = {
    "not_numba": ('''
def fn(inp, par, state, out):
    out.Isum_p = complex(len({"a": open}), 0)
''', "does not compile for the interface"),
    "signature": ('''
def fn(inp, out):
    out.Isum_p = 0j
''', "does not compile for the interface"),
    "state_size": ('''
from mmcsim.methods import reference_method
@reference_method(state_size=2)
def fn(inp, par, state, out):
    state[5] = 1.0
    out.scale = 1.0
''', "outside an array|outside its state"),
    "output_size": ('''
def fn(inp, par, state, out):
    for k in range(4):
        out.P_und[k] = 1.0
''', "outside an array"),
    "nan": ('''
def fn(inp, par, state, out):
    out.Isum_p = complex(np.nan, 0.0)
''', "non-finite Isum_p"),
    "inf_late": ('''
def fn(inp, par, state, out):
    out.scale = 1.0
    out.delivered = 1.0
    if inp.t > 0.05:
        out.sigma_min = np.inf
''', None),
    "uz_earthed": ('''
from mmcsim.methods import reference_method
@reference_method(sets=("U_z",))
def fn(inp, par, state, out):
    out.scale = 1.0
''', "needs an isolated AC neutral"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_method_gets_a_clear_error(case, tmp_path, monkeypatch):
    src, match = BAD[case]
    mod = f"badmethod_{case}"
    (tmp_path / f"{mod}.py").write_text("import numpy as np\n" + textwrap.dedent(src))
    monkeypatch.syspath_prepend(str(tmp_path))
    spec = f"{mod}:fn"
    sc = _short(method=spec)
    if case == "uz_earthed":
        with pytest.raises(MethodError, match=match):
            sc.with_(params={"neutral": "earthed"}).run()
        return
    if match is not None:
        with pytest.raises(MethodError, match=match):
            check_method(spec)
        with pytest.raises(MethodError, match=match):
            sc.run()
        return
    check_method(spec)  # fine at the rated point ...
    with pytest.raises(MethodFailure, match=r"badmethod_inf_late:fn.*non-finite sigma_min at "
                                             r"t = 0\.05\d+ s; its inputs: Ug_p="):
        sc.run()  # ... and stopped, with the time and its inputs, where it broke


# ------------------------------------------------------------------------ command line, cache
def _cli(args, cwd, env):
    return subprocess.run([sys.executable, "-m", "mmcsim", *args], cwd=cwd, env=env,
                          capture_output=True, text=True)


def _ext_env(tmp_path):
    """The subprocess imports the package from ``tmp_path/site`` and the same mmcsim as this
    test run (so its numba cache, not a cold one of the source tree)."""
    here = str(Path(mmcsim.__file__).resolve().parents[1])
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path / "site"), here]),
            "MPLBACKEND": "Agg"}


def _write_extpkg(tmp_path) -> None:
    pkg = tmp_path / "site" / "extpkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "mod.py").write_text(EXTPKG)


STUDY = """
[study]
name = "ext"
[base]
sim = { model = "averaged", t_end = 0.4, rec_dt = 1e-3 }
fault = { kind = "sequence", u_pos = [0.5, 0.0], u_neg = [0.0, 0.0], t_start = 0.1, t_clear = 0.3 }
[axes]
"control.method" = [4, "extpkg.mod:clip4"]
neg_ratio = [0.0, 0.5]
neg_angle_deg = [0.0, 120.0]
"""


def test_external_package_on_a_sweep_and_its_map(tmp_path):
    """An outside method as an axis value of a sweep (two workers import it) and on the
    sequence map drawn from that folder."""
    _write_extpkg(tmp_path)
    env = _ext_env(tmp_path)
    (tmp_path / "study.toml").write_text(STUDY)
    r = _cli(["sweep", "study.toml", "--out", "sw", "--jobs", "2", "-q"], tmp_path, env)
    assert r.returncode == 0, r.stderr
    r = _cli(["map", "sw", "--bound", "no"], tmp_path, env)
    assert r.returncode == 0, r.stderr
    import pandas as pd

    table = pd.read_csv(tmp_path / "sw" / "results.csv")
    mine = table[table["control.method"] == "extpkg.mod:clip4"]
    assert len(mine) == 4 and set(mine["outcome"]) <= {"survives", "drifts", "trips"}
    assert "extpkg.mod:clip4" in (tmp_path / "sw" / "map_summary.csv").read_text()
    assert sorted(p.name for p in (tmp_path / "sw").glob("*.png"))


@pytest.mark.slow
def test_external_package_on_a_scorecard(tmp_path):
    """``mmcsim score`` of an outside method (coarse map of 108 points, one case; about 5 min
    on 2 cores): the command and its files, then the same score.json to the bit again."""
    _write_extpkg(tmp_path)
    env = _ext_env(tmp_path)
    args = ["extpkg.mod:clip4", "--against", "4", "--resolution", "coarse", "--scenarios",
            "ac_C", "--jobs", "2", "-q"]
    r = _cli(["score", *args, "--out", "s"], tmp_path, env)
    assert r.returncode == 0, r.stderr
    score = json.loads((tmp_path / "s" / "score.json").read_text())
    assert score["scored"] == ["extpkg.mod:clip4"] and score["against"] == ["4"]
    n = score["map"]["points"]
    got = score["map"]["methods"]["extpkg.mod:clip4"]
    assert n == 108 and sum(got[o] for o in ("survives", "drifts", "trips", "blow-up",
                                             "error")) == n
    assert set(score["cases"]) == {"ac_C"}
    assert "extpkg.mod:clip4" in (tmp_path / "s" / "report.md").read_text().splitlines()[0]
    assert (tmp_path / "s" / "cases.png").stat().st_size > 0
    r = _cli(["score", *args, "--out", "t", "--no-figures"], tmp_path, env)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "t" / "score.json").read_bytes() == (tmp_path / "s" /
                                                           "score.json").read_bytes()


def test_external_package_on_the_command_line(tmp_path):
    """A method in a folder outside the source tree, not installed: run it, then change its
    source and run again: it recompiles (a cache miss) and the result changes."""
    _write_extpkg(tmp_path)
    pkg = tmp_path / "site" / "extpkg"
    env = _ext_env(tmp_path)
    common = ["--set", "sim.t_end=0.2", "--set", "fault.t_start=0.1", "--set",
              "fault.t_clear=0.15", "--no-figure", "-q"]
    r = _cli(["run", "ac_C", "--method", "extpkg.mod:off", "--out", "a", *common], tmp_path,
             env)
    assert r.returncode == 0, r.stderr
    res = mmcsim.load(tmp_path / "a" / "result.nc")
    assert res.config["control"]["method"] == "extpkg.mod:off"
    assert "extpkg.mod:off" in res.summary()
    u0 = res["U0dc"].values
    assert np.all(u0 == 0.0)
    # a changed source: U_diff^0DC = 1 kV now
    (pkg / "mod.py").write_text(EXTPKG.replace("    out.U0 = 0.0", "    out.U0 = 1000.0"))
    r = _cli(["run", "ac_C", "--method", "extpkg.mod:off", "--out", "b", *common], tmp_path,
             env)
    assert r.returncode == 0, r.stderr
    u0b = mmcsim.load(tmp_path / "b" / "result.nc")["U0dc"].values
    assert np.all((u0b == 1000.0) | (u0b == np.clip(1000.0, 0, u0b)))
    assert u0b.max() == 1000.0
    # a bad path: one line, exit code 2, nothing written
    r = _cli(["run", "ac_C", "--method", "extpkg.mod:nope", "--out", "c", *common], tmp_path,
             env)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "has no attribute 'nope'" in r.stderr and not (tmp_path / "c").exists()


def test_state_matrix_is_the_reshaped_view():
    from numba import njit

    from mmcsim.methods import state_matrix

    @njit
    def both(state):
        a = state_matrix(state, 3, 4, 5)
        b = state[3:23].reshape((4, 5))
        a[1, 2] = -1.0  # a view: writes reach the state
        return a.copy(), b.copy()

    @njit
    def many(state, n):
        # with reference counting on (numba's default), each view holds and drops a
        # reference to the state: a view that dropped one it did not hold freed the state
        t = 0.0
        for _ in range(n):
            v = state_matrix(state, 0, 2, 2)
            v[0, 0] += 1.0
            t += v[1, 1]
        return t

    state = np.arange(30.0)
    a, b = both(state)
    np.testing.assert_array_equal(a, b)
    assert state[3 + 5 + 2] == -1.0 and a.shape == (4, 5)
    s2 = np.zeros(8)
    many(s2, 10000)
    junk = [np.ones(8) for _ in range(1000)]  # would reuse a freed block
    assert s2[0] == 10000.0 and all(j.sum() == 8.0 for j in junk)


@pytest.mark.parametrize("limiter, rule", [("fixed", "scale"), ("headroom", "auto"),
                                           ("fixed", "clip")])
def test_each_limiter_mode_compiles_one_path_that_is_the_library(limiter, rule):
    """Methods 0-4: the kernel a run compiles for its limiter mode (``kernel_for``), and the
    kernel of every mode, give the library kernel's currents and flags to the bit (the fixed
    limiter's scaled solution, or the per-phase limits), over random requests, sags and limits;
    the checked call from Python goes to the chosen kernel."""
    from mmcsim.control.controller import ControlConfig
    from mmcsim.control.interface import method_params, rated_input
    from mmcsim.methods import METHOD_OUTPUT, call_method, resolve_method
    from mmcsim.methods.paper import (
        PAR_LAMBDA,
        PAR_MODE,
        PAR_RULE,
        paper_kernel,
        paper_limited_kernel,
        paper_scaled_kernel,
    )
    from mmcsim.plant.params import MMCParams, OperatingPoint
    from mmcsim.plant.steady import steady_state
    from mmcsim.refcalc.limiter import REF_OUT_SIZE, limited_reference
    from mmcsim.refcalc.vertical import OUT_SIZE, ac_additive_reference

    p, op = MMCParams(), OperatingPoint()
    cc = ControlConfig(limiter=limiter, limit_rule=rule)
    base = rated_input(p, cc, steady_state(p, op))
    rng = np.random.default_rng(7)
    for m in range(5):
        meth = resolve_method(m)
        par = method_params(meth, p, op, cc)
        scaled = par[PAR_MODE] == 0
        chosen = meth.kernel_at(par)
        assert chosen is (paper_scaled_kernel if scaled else paper_limited_kernel)
        assert meth.kernel_at(None) is paper_kernel
        for _ in range(40):
            inp = base.copy()
            r = inp[0]
            r["Ug_n"] = complex(*rng.normal(0.0, 0.3, 2)) * abs(r["Ug_p"])
            r["P_ul"] = rng.normal(0.0, 0.05, 3) * p.S_n
            r["I_max"] = (np.full(3, rng.uniform(0.0, 0.6)) if scaled
                          else rng.uniform(0.0, 0.6, 3)) * p.I_base
            args = (r["Ug_p"], r["Ug_n"], r["Ud_p"], r["Ud_n"], r["Is_p"], r["Is_n"],
                    r["Z_arm"], r["P_ul"], r["I_dc"], r["U0"])
            if scaled:
                lib = np.zeros(OUT_SIZE)
                ac_additive_reference(m, *args, r["I_max"][0], lib)
            else:
                lib = np.zeros(REF_OUT_SIZE)
                limited_reference(m, int(par[PAR_RULE]), par[PAR_LAMBDA], *args, r["I_max"],
                                  lib)
            for kernel in (chosen, paper_kernel):
                out = METHOD_OUTPUT.zeros()
                kernel(inp[0], par, np.zeros(meth.state_size), out[0])
                o = out[0]
                got = [o["Isum_p"].real, o["Isum_p"].imag, o["Isum_n"].real, o["Isum_n"].imag,
                       o["limited"], o["sigma_min"], o["undelivered"], o["singular"]]
                assert np.array_equal(got, lib[:8]), (m, kernel, got, lib)
        direct = METHOD_OUTPUT.zeros()
        chosen(base[0], par, np.zeros(meth.state_size), direct[0])
        via = call_method(meth, base, par, np.zeros(meth.state_size))
        assert via.tobytes() == direct.tobytes()


def test_an_averaged_plant_carries_no_submodule_arrays():
    """The arm-averaged plant's ``sm`` is None: its type, not a run-time flag, selects the
    model, so a run compiles only the branches of its own arm model."""
    from mmcsim.plant.model import build_plant, is_submodule
    from mmcsim.plant.params import MMCParams, OperatingPoint
    from mmcsim.plant.steady import steady_state

    p = MMCParams(N=20)
    ss = steady_state(p, OperatingPoint())
    avg, sub = build_plant(p, "averaged", ss=ss), build_plant(p, "submodule", ss=ss)
    assert avg.sm is None and not is_submodule(avg)
    assert sub.sm is not None and sub.sm.x.shape == (6, 20) and is_submodule(sub)


def test_the_bounds_check_covers_the_kernel_that_runs():
    """A method that names its kernel by its constants (``kernel_for``) is bounds-checked on
    that kernel: one writing past an output field is refused, however clean ``kernel`` is."""
    from numba import njit

    from mmcsim.methods import METHOD_INPUT, MethodError, ReferenceMethod, call_method

    @njit
    def clean(inp, par, state, out):
        out.Isum_p = 0j

    @njit
    def overruns(inp, par, state, out):
        for i in range(5):  # P_und has 3 entries
            out.P_und[i] = 0.0

    inp = METHOD_INPUT.zeros()
    call_method(ReferenceMethod("tests:clean", clean), inp, np.zeros(0), np.zeros(0))
    named = ReferenceMethod("tests:named", clean, kernel_for=lambda par: overruns)
    with pytest.raises(MethodError, match="outside an array"):
        call_method(named, inp, np.zeros(0), np.zeros(0))

"""The architecture as tests: the import layers, no import cycles, typed record layouts.

``docs/architecture.md`` draws the layers; ``pyproject.toml`` ([tool.importlinter]) declares
them. These tests fail on an import that goes up a layer, on any import cycle between modules
(function-local imports included) and on a record layout that does not match its declaration.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

grimp = pytest.importorskip("grimp")

ROOT = Path(__file__).resolve().parents[1]


def _graph():
    return grimp.build_graph("mmcsim", include_external_packages=False,
                             exclude_type_checking_imports=True)


def test_import_layers_contract_kept():
    pytest.importorskip("importlinter")
    exe = Path(sys.executable).parent / "lint-imports"
    cmd = [str(exe)] if exe.exists() else [shutil.which("lint-imports") or "lint-imports"]
    r = subprocess.run([*cmd, "--config", str(ROOT / "pyproject.toml"), "--no-cache"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "1 kept, 0 broken" in r.stdout


def _sccs(nodes, edges):
    """Strongly connected components (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(edges[root]))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter[0]
                    counter[0] += 1
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(edges[nxt])))
                elif nxt in on:
                    low[v] = min(low[v], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(comp)
    return out


def test_no_import_cycles():
    """No module imports itself through others, function-local imports counted."""
    g = _graph()
    nodes = sorted(g.modules)
    edges = {m: sorted(g.find_modules_directly_imported_by(m)) for m in nodes}
    cycles = [sorted(c) for c in _sccs(nodes, edges) if len(c) > 1]
    assert not cycles, cycles


def test_cycle_detector_finds_a_cycle():
    comps = _sccs(["a", "b", "c"], {"a": ["b"], "b": ["a"], "c": []})
    assert sorted(map(sorted, comps)) == [["a", "b"], ["c"]]


def test_step_loop_has_at_most_eight_arguments():
    import inspect

    from mmcsim.sim.kernel import run_loop

    assert len(inspect.signature(run_loop.py_func).parameters) <= 8


# ------------------------------------------------------------------------------------------
# record layouts
# ------------------------------------------------------------------------------------------
def _records():
    from mmcsim.control.controller import CONTROLLER_PARAMS, CONTROLLER_STATE
    from mmcsim.control.signals import CONTROL_OUTPUT, CONTROLLER_SIGNALS
    from mmcsim.plant.circuit import NETWORK
    from mmcsim.plant.model import PLANT_STATE
    from mmcsim.plant.signals import MEASUREMENTS, PLANT_SIGNALS, SUBMODULE_SIGNALS
    from mmcsim.sim.kernel import LOOP_CONFIG, LOOP_STATE
    from mmcsim.sim.signals import DERIVED, RECORD_ROW

    return [CONTROLLER_PARAMS, CONTROLLER_STATE, CONTROL_OUTPUT, CONTROLLER_SIGNALS, NETWORK,
            PLANT_STATE, MEASUREMENTS, PLANT_SIGNALS, SUBMODULE_SIGNALS, LOOP_CONFIG,
            LOOP_STATE, DERIVED, RECORD_ROW]


@pytest.mark.parametrize("rec", _records(), ids=lambda r: r.name)
def test_record_layout_follows_its_declaration(rec):
    """Each field sits right after the previous one, with the declared shape and type."""
    off = 0
    for v in rec:
        f = rec.dtype.fields[v.name]
        assert f[1] == off, (v.name, f[1], off)
        if v.record is None:
            assert f[0].shape == v.shape and f[0].base == np.dtype(v.dtype)
        else:
            assert f[0] == v.record.dtype
        off += 8 * v.size
    assert rec.dtype.itemsize == off
    assert rec.dtype.names == rec.names


def test_a_misaligned_declaration_is_refused():
    from mmcsim.records import Record, Var

    with pytest.raises(ValueError, match="declared twice"):
        Record("r", [Var("a"), Var("a")])
    with pytest.raises(ValueError, match="dtype"):
        Record("r", [Var("a", dtype="f4")])
    with pytest.raises(ValueError, match="dims"):
        Var("x", shape=(3,), dims=("phase", "arm"))


def test_every_recorded_field_reaches_the_result_with_its_unit():
    """A value written into each field of the record row comes out under the field's name.

    Guards the path declaration -> compiled loop -> dataset: a field dropped, renamed or
    shifted on the way would show a wrong value or a missing variable.
    """
    from mmcsim.sim.dataset import to_dataset
    from mmcsim.sim.engine import RunOutput
    from mmcsim.sim.signals import DERIVED, RECORD_ROW, SIGNALS

    rec = RECORD_ROW.zeros(2)
    flat = rec.view(np.float64).reshape(2, -1)
    flat[:] = np.arange(flat.shape[1])[None, :] + 1000.0 * np.arange(2)[:, None]
    out = RunOutput(rec, True, 0, "completed", 1.0, "", np.zeros(13), 0.0, {})
    ds = to_dataset(out, 433, {})
    pos = 0
    for v in RECORD_ROW:
        subs = list(v.record) if v.record is not None else [v]
        for s in subs:
            n = s.size
            if s.name != "t":
                got = ds[s.name].values[1].ravel()
                np.testing.assert_array_equal(got, 1000.0 + np.arange(pos, pos + n))
                assert ds[s.name].attrs["units"] == s.unit
                assert ds[s.name].attrs["long_name"] == s.description
            pos += n
    for v in DERIVED:
        assert v.name in ds and ds[v.name].attrs["units"] == v.unit
    assert set(SIGNALS) == {v for v in ds.data_vars}


def test_each_signal_unit_declared_once_in_the_source():
    """No second table of signal units: the old catalogues are gone."""
    src = (ROOT / "src" / "mmcsim").rglob("*.py")
    offenders = []
    for p in src:
        text = p.read_text()
        for needle in ("SIGNAL_INFO", "_UNITS = {", "REC_NAMES", "REC_PLANT"):
            if needle in text:
                offenders.append((p.name, needle))
    assert not offenders, offenders


def test_stale_numba_caches_are_invalidated(tmp_path):
    """An edit of any compiled module empties the caches, so the loop never runs old code."""
    from mmcsim import _jitcache
    from mmcsim.sim.kernel import run_loop

    stamp = Path(run_loop._cache.cache_path) / _jitcache._STAMP
    assert stamp.read_text().strip() == _jitcache.source_fingerprint()
    assert _jitcache.invalidate_stale(run_loop) is False  # unchanged sources: nothing to do
    # a copy of the package with one compiled module edited has another fingerprint
    import shutil as sh

    pkg = Path(_jitcache.__file__).parent
    copy = tmp_path / "mmcsim"
    sh.copytree(pkg, copy, ignore=sh.ignore_patterns("__pycache__"))
    assert _jitcache.source_fingerprint(copy) == _jitcache.source_fingerprint()
    f = copy / "control" / "controller.py"
    f.write_text(f.read_text() + "\n# edited\n")
    assert _jitcache.source_fingerprint(copy) != _jitcache.source_fingerprint()


def test_the_reference_library_guards_its_own_caches():
    """Importing mmcsim.refcalc alone (no engine) also checks the fingerprint, with a stamp of
    its own beside the refcalc caches (an edit of one refcalc file once left another file's
    cached kernel running an old constant in a refcalc-only script)."""
    from mmcsim import _jitcache
    from mmcsim.refcalc import method5_core
    from mmcsim.sim.kernel import run_loop

    stamp = Path(method5_core._cache.cache_path) / _jitcache._STAMP
    assert stamp.read_text().strip() == _jitcache.source_fingerprint()
    assert Path(method5_core._cache.cache_path) != Path(run_loop._cache.cache_path)

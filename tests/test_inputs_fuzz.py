"""Issue 10, acceptance: a hypothesis fuzz test over scenario dictionaries and command lines.

For every generated input: the exit code is 0, 1 or 2; no traceback (and no "internal error")
appears; no file is written outside the output folder; a boolean given as text is either
applied (``true`` / ``false`` on the command line) or refused.

The value pools mix valid values, values of the wrong type (booleans as text, decimals for
integers, strings for numbers) and values out of range; times and sizes are drawn so that a
run that passes validation stays short.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import shutil
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from mmcsim import cli  # noqa: E402
from mmcsim.config import dumps_toml  # noqa: E402
from mmcsim.studies.scenario import _SECTIONS  # noqa: E402

TEXT_BOOLS = ["false", "true", "False", "True", "no", "yes", "off", "on", "0", "1"]
POOLS = {
    "bool": [True, False, *TEXT_BOOLS, 0, 1],
    "int": [0, 1, 2, 4, 5, -1, 2.0, True, "2", 10**20],
    "float": [0.0, 0.05, 0.5, 1.0, 1.3, -1.0, 1e300, float("nan"), float("inf"), True, "1"],
    "complex": [[1.0, 0.0], [0.5, 0.1], [0.0, 0.0], [1e6, 0.0], "1+0j", [1, 2, 3], True, 0.9,
                [True, 0]],
    "str": ["a", "", "bollen", "none", "sequence", "internal_singular", "averaged",
            "submodule", "C", "D", "G", "b", "earthed", "residual", "x" * 300, 1, True],
    "tuple": [[0.0] * 6, [0.05] * 6, [0.0] * 5, "dev5", [True] * 6, [1e3] * 6],
}
# fields whose size drives the run time: only values that keep a valid run short
SPECIAL = {
    # (1e6 s: refused by the resource check; without it the allocation fails at once)
    ("sim", "t_end"): [0.03, 0.05, 0.0, -1.0, 1e6, "x", True, float("nan")],
    ("sim", "dt"): [20e-6, 10e-6, 0.0, -1.0, 1e-3, "x"],
    ("sim", "rec_dt"): [1e-3, 5e-4, 20e-6, 10.0, -1e-3, 0.0, 2.0, True],
    ("params", "N"): [1, 4, 50, 433, 0, -5, 1.5, 1e20, 100000, True, "433"],
    ("fault", "t_start"): [0.01, 0.02, 0.0, -1.0, 5.0, "x"],
    ("fault", "t_clear"): [0.02, 0.04, 0.01, 10.0, -1.0, "x"],
    ("control", "method"): [0, 1, 2, 3, 4, 5, -1, 2.0, True, "2"],
}
FIELDS = [(sec, f.name, str(f.type).replace(" ", "").removesuffix("|None"))
          for sec, cls in _SECTIONS.items() for f in dataclasses.fields(cls)]
TOP = {"base": ["ac_C", "rated", "internal_D", "nope", 1], "method": [0, 4, 2.0, True, 7],
       "model": ["averaged", "submodule", "x"], "timing": ["short", "paper", "x"],
       "name": ["ok", "../../x", "/abs/x", "a/b", ".h", "", "x" * 200, "nul\0", 3],
       "description": ["d", "x" * 1000, "line\nbreak", 1]}


def value_for(sec: str, name: str, ftype: str):
    return st.sampled_from(SPECIAL.get((sec, name), POOLS.get(ftype, POOLS["str"])))


@st.composite
def scenario_dicts(draw):
    d: dict = {}
    for key in draw(st.lists(st.sampled_from(sorted(TOP)), max_size=3, unique=True)):
        d[key] = draw(st.sampled_from(TOP[key]))
    d.setdefault("base", "ac_C")
    sections = {"sim": {"t_end": 0.05}, "fault": {"t_start": 0.01, "t_clear": 0.03}}
    for sec, name, ftype in draw(st.lists(st.sampled_from(FIELDS), max_size=4, unique=True)):
        sections.setdefault(sec, {})[name] = draw(value_for(sec, name, ftype))
    if draw(st.booleans()):
        sections.setdefault("control", {})[draw(st.sampled_from(["colour", "metod"]))] = 1
    if draw(st.integers(0, 4)) == 0:
        sections["output"] = {"signals": draw(st.sampled_from(
            [["u_g", "E_ul_f"], ["nope"], "u_g", [1], ["u_g", "\0"]]))}
    d.update(sections)
    return d


def _bool_texts(d: dict) -> list[tuple[str, str, object]]:
    """The boolean fields of a scenario dictionary that were given something but a boolean."""
    out = []
    for sec, name, ftype in FIELDS:
        v = d.get(sec, {}).get(name, None) if isinstance(d.get(sec), dict) else None
        if ftype == "bool" and name in d.get(sec, {}) and not isinstance(v, bool):
            out.append((sec, name, v))
    return out


class Sandbox:
    """``root/a/b/work`` as the working folder: writes that escape it are seen in ``root``."""

    def __init__(self) -> None:
        self.root = Path(tempfile.mkdtemp(prefix="mmcsim-fuzz-"))
        self.work = self.root / "a" / "b" / "work"
        self.work.mkdir(parents=True)

    def files(self) -> set[Path]:
        return {p for p in self.root.rglob("*") if p.is_file()}

    def run(self, argv: list[str]) -> tuple[int, str, str]:
        cwd = os.getcwd()
        out, err = io.StringIO(), io.StringIO()
        os.chdir(self.work)
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                rc = cli.main(argv)
        finally:
            os.chdir(cwd)
        return rc, out.getvalue(), err.getvalue()

    def close(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


def check_outcome(rc: int, err: str) -> None:
    assert rc in (0, 1, 2), (rc, err)
    assert "Traceback" not in err and "internal error" not in err, err
    lines = [x for x in err.splitlines() if x.startswith("mmcsim: error")]
    assert len(lines) <= 1, err


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(d=scenario_dicts())
# found by this test: the U_dc refusal a huge U_n causes must name U_n (the key of the file)
@example(d={"base": "ac_C", "sim": {"t_end": 0.05, "sorting": "false"},
            "fault": {"t_start": 0.01, "t_clear": 0.03}, "params": {"N": 1, "U_n": 1e300},
            "output": {"signals": ["u_g", "E_ul_f"]}})
def test_fuzz_scenario_files(d):
    box = Sandbox()
    try:
        try:
            text = dumps_toml(d)
        except TypeError:
            return
        f = box.work / "case.toml"
        f.write_text(text)
        before = box.files()
        rc, out, err = box.run(["run", "case.toml", "--out", "out/x", "-q", "--no-figure"])
        check_outcome(rc, err)
        new = box.files() - before
        assert all((box.work / "out" / "x") in p.parents for p in new), new
        bad_bools = _bool_texts(d)
        if bad_bools:  # a boolean given as anything but a TOML boolean is refused
            assert rc == 2, (bad_bools, err)
            # the refusal names a key: the bad boolean's, or another invalid key of the file
            # (the first error found is reported)
            named = {f"'{sec}.{k}'" for sec, kv in d.items() if isinstance(kv, dict) for k in kv}
            named |= {f"'{k}'" for kv in d.values() if isinstance(kv, dict) for k in kv}
            named |= {f"'{sec}'" for sec in d} | {f"[{sec}]" for sec in d}
            assert any(f"'{s}.{n}'" in err for s, n, _ in bad_bools) or any(
                x in err for x in named), err
        if rc == 0:
            cfg = (box.work / "out" / "x" / "config.toml").read_text()
            for sec, name, ftype in FIELDS:
                v = d.get(sec, {}).get(name) if isinstance(d.get(sec), dict) else None
                if ftype == "bool" and isinstance(v, bool):
                    assert f"{name} = {'true' if v else 'false'}" in cfg
    finally:
        box.close()


SET_KEYS = [f"{s}.{n}" for s, n, _ in FIELDS] + ["name", "method", "control.colour"]
BOOL_KEYS = [f"{s}.{n}" for s, n, t in FIELDS if t == "bool"]
SET_TEXTS = ["true", "false", *TEXT_BOOLS, "0.5", "2", "-1", "1e6", "[1, 0]", "[1e6, 0]",
             '"../../zz"', "../../zz", "D", "b", "none", '"none"', "", "nan", "2.0",
             '"x\\u0000y"', "[0, 0, 0, 0, 0, 0]"]


@st.composite
def run_command_lines(draw):
    argv = ["run", draw(st.sampled_from(["ac_C", "rated", "internal_C", "nope", "x.toml"]))]
    argv += ["--set", "sim.t_end=0.04", "--set", "fault.t_start=0.01", "--set",
             "fault.t_clear=0.02"]
    keys = st.one_of(st.sampled_from(BOOL_KEYS), st.sampled_from(SET_KEYS))
    sets = draw(st.lists(st.tuples(keys, st.sampled_from(SET_TEXTS)), max_size=3))
    for k, v in sets:
        if k in ("sim.t_end", "sim.dt", "params.N") and v in ("1e6", "2"):
            v = "0.5" if k == "sim.t_end" else v
        argv += ["--set", f"{k}={v}"]
    if draw(st.booleans()):
        argv += ["--method", draw(st.sampled_from(["0", "4", "7", "-1", "2.0"]))]
    if draw(st.booleans()):
        argv += ["--rec-dt", draw(st.sampled_from(["1e-3", "-1e-3", "0", "x", "100"]))]
    if draw(st.integers(0, 3)) == 0:
        argv += ["--signals", draw(st.sampled_from(["u_g,E_ul_f", "nope", "", "u_g:zz"]))]
    argv += ["--out", "out/x", "-q", "--no-figure"]
    return argv, sets


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cmd=run_command_lines())
def test_fuzz_run_command_lines(cmd):
    argv, sets = cmd
    box = Sandbox()
    try:
        before = box.files()
        rc, out, err = box.run(argv)
        check_outcome(rc, err)
        new = box.files() - before
        assert all((box.work / "out" / "x") in p.parents for p in new), new
        bool_keys = {f"{s}.{n}" for s, n, t in FIELDS if t == "bool"}
        given_ = dict(sets)
        for k, v in given_.items():
            if k in bool_keys and v not in ("true", "false"):
                assert rc == 2, (k, v, err)  # refused, never applied
                plain = not {"--method", "--rec-dt", "--signals"} & set(argv)
                if len(sets) == 1 and plain and argv[1] in ("ac_C", "rated", "internal_C"):
                    assert k in err, (k, v, err)
        if rc == 0:
            cfg = (box.work / "out" / "x" / "config.toml").read_text()
            for k, v in given_.items():
                if k in bool_keys:
                    assert f"{k.split('.')[1]} = {v}" in cfg
    finally:
        box.close()


@pytest.fixture(scope="module")
def saved_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("fz") / "case"
    assert cli.main(["run", "ac_C", "--set", "sim.t_end=0.05", "--set", "fault.t_start=0.01",
                     "--set", "fault.t_clear=0.03", "--out", str(out), "-q",
                     "--no-figure"]) == 0
    return out / "result.nc"


@st.composite
def io_command_lines(draw):
    cmd = draw(st.sampled_from(["export", "plot"]))
    argv = [cmd, "res/result.nc"]
    if draw(st.booleans()):
        argv.append("res/result.nc")
    if cmd == "export":
        argv += ["--format", draw(st.sampled_from(["csv", "comtrade"]))]
        for flag in ("--binary", "--binary32", "--metrics", "--force"):
            if draw(st.integers(0, 3)) == 0:
                argv.append(flag)
        if draw(st.booleans()):
            argv += ["--rate", draw(st.sampled_from(["1000", "1e9", "-5", "0", "nan", "x"]))]
        if draw(st.booleans()):
            argv += ["--signals", draw(st.sampled_from(["u_g", "U0dc,i_arm:ua", "nope",
                                                        "i_s:zz", ""]))]
    else:
        argv += ["--kind", draw(st.sampled_from(["udiff0", "", "compare", "vertical,spread",
                                                 "pie", ","]))]
        if draw(st.booleans()):
            argv += ["--format", draw(st.sampled_from(["png", "svg", "gif"]))]
    if draw(st.booleans()):
        argv += ["--out", draw(st.sampled_from(["exp/", "exp", "exp.csv", "exp.png",
                                                "res/result.nc", "exp/sub.svg"]))]
    return argv


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(argv=io_command_lines())
def test_fuzz_plot_and_export_command_lines(saved_result, argv):
    box = Sandbox()
    try:
        (box.work / "res").mkdir()
        shutil.copy(saved_result, box.work / "res" / "result.nc")
        original = (box.work / "res" / "result.nc").read_bytes()
        before = box.files()
        rc, out, err = box.run(argv)
        check_outcome(rc, err)
        new = box.files() - before
        assert all(box.work in p.parents for p in new), new
        if "--force" not in argv:  # a result is never overwritten without --force
            assert (box.work / "res" / "result.nc").read_bytes() == original
    finally:
        box.close()

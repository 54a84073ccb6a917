"""Issue 10, class 1 (and 11): one value parser; booleans, integers and numbers are not misread."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmcsim import cli
from mmcsim.config import loads_scenario, parse_set_overrides
from mmcsim.studies.scenario import _SECTIONS, scenario_from_dict

BOOL_FIELDS = [("control", "protection"), ("control", "vertical_control"),
               ("control", "feedforward_zero_sequence"), ("sim", "sorting")]
TEXT_BOOLEANS = ["False", "True", "false ", "no", "off", "on", "yes", "0", "1", "FALSE",
                 '"false"', '"true"', "none", "null"]


def _err(capsys) -> str:
    return capsys.readouterr().err.strip()


@pytest.mark.parametrize(("sec", "key"), BOOL_FIELDS)
@pytest.mark.parametrize("text", ["False", "off", "no", '"false"', "1"])
def test_set_boolean_text_is_refused_naming_the_key(sec, key, text, tmp_path, capsys):
    rc = cli.main(["run", "ac_C", "--set", f"{sec}.{key}={text}", "--out",
                   str(tmp_path / "o"), "-q", "--no-figure"])
    err = _err(capsys)
    assert rc == 2 and f"'{sec}.{key}'" in err and "true or false" in err
    assert "\n" not in err and not (tmp_path / "o").exists()


def test_set_false_is_applied_and_recorded(tmp_path, capsys):
    out = tmp_path / "o"
    rc = cli.main(["run", "ac_C", "--set", "control.protection=false", "--set",
                   "sim.t_end=0.05", "--set", "fault.t_start=0.02", "--set",
                   "fault.t_clear=0.03", "--out", str(out), "-q", "--no-figure"])
    assert rc == 0
    text = (out / "config.toml").read_text()
    assert "protection = false" in text and '"yes"' not in text


@pytest.mark.parametrize(("toml", "needle"), [
    ('[control]\nprotection = "false"\n', "'control.protection' = 'false'"),
    ("[op]\nP = true\n", "'op.P' = true"),
    ("method = 2.0\n", "'method' = 2.0"),
    ("[control]\nmethod = 2.0\n", "'control.method' = 2.0"),
    ("[sim]\nsorting = 1\n", "'sim.sorting' = 1"),
    ("[sim]\ndelay_samples = 1.0\n", "'sim.delay_samples' = 1.0"),
    ("[params]\nN = 433.0\n", "'params.N' = 433.0"),
    ("[params]\nN = true\n", "'params.N' = true"),
    ('[op]\nU_g = "1+0j"\n', "'op.U_g' = '1+0j'"),
    ('[fault]\nkind = "sequence"\ni_s_pos = "none"\n', "'fault.i_s_pos' = 'none'"),
    ("[control]\nrefcalc_every = 2.0\n", "'control.refcalc_every' = 2.0"),
    ("[output]\nallow_large = 1\n", "'output.allow_large' = 1"),
    ("[params]\narm_z_dev = [0, 0, 0, 0, 0, true]\n", "'params.arm_z_dev'"),
])
def test_toml_types_are_checked(toml, needle):
    with pytest.raises(ValueError) as exc:
        loads_scenario(toml, source="case.toml")
    msg = str(exc.value)
    assert msg.startswith("case.toml: ") and needle in msg and "\n" not in msg


def test_study_save_netcdf_must_be_a_boolean():
    from mmcsim.sweep.study import study_from_dict

    with pytest.raises(ValueError, match="'study.save_netcdf' = 'yes'"):
        study_from_dict({"study": {"save_netcdf": "yes"}, "axes": {"fault.V": [0.0]}})
    with pytest.raises(ValueError, match="endpoint"):
        study_from_dict({"axes": {"fault.V": {"start": 0, "stop": 1, "num": 3,
                                              "endpoint": "no"}}})


def test_method_is_a_builtin_number_or_an_import_path_everywhere():
    from mmcsim.studies.paper import paper_scenario

    for bad in (2.0, True, "2.0", 7, "two", "mod:", ["2"]):
        with pytest.raises(ValueError, match="method"):
            paper_scenario("ac_C", method=bad)
        with pytest.raises(ValueError, match="method"):
            scenario_from_dict({"control": {"method": bad}})
    assert scenario_from_dict({"control": {"method": 2}}).control.method == 2
    # a number given as text is the built-in (as on the command line)
    assert scenario_from_dict({"control": {"method": "2"}}).control.method == 2


def test_integers_stay_integers_in_numeric_fields():
    from mmcsim.studies.scenario import field_value

    # the run ids of sweeps hash the values: an integer in a float field is kept as given
    sc = scenario_from_dict({"sim": {"t_end": 1}, "op": {"P": 0}})
    assert sc.sim.t_end == 1 and isinstance(sc.sim.t_end, int)
    assert field_value("op", "U_g", [1, 0]) == 1 + 0j


def test_parse_value_reads_toml_values_and_bare_words():
    from mmcsim.config import parse_value

    assert parse_value("1.5") == 1.5 and parse_value("2") == 2
    assert parse_value("true") is True and parse_value("false") is False
    assert parse_value("[0.1, 0.2]") == [0.1, 0.2]
    assert parse_value("D") == "D" and parse_value("False") == "False"
    assert parse_value('"x"') == "x"
    assert parse_value("1\nx = 2") == "1\nx = 2"  # one value, not a document


def test_reproduce_uses_the_same_parser():
    import inspect

    import mmcsim.cli.reproduce as rep
    import mmcsim.studies.reproduce as lib

    assert not hasattr(lib, "parse_overrides") and not hasattr(lib, "add_arguments")
    assert "parse_set_overrides" in inspect.getsource(rep.main)


def test_reproduce_refuses_text_booleans_before_work(tmp_path, capsys):
    out = tmp_path / "rep"
    rc = cli.main(["reproduce", "--model", "averaged", "--scenarios", "ac_C", "--methods",
                   "4", "--set", "control.protection=no", "--out", str(out), "--quiet"])
    assert rc == 2 and "'control.protection' = 'no'" in _err(capsys)
    assert not out.exists()


def test_set_keys_are_checked():
    with pytest.raises(ValueError, match="section.key"):
        parse_set_overrides(["=1"])
    with pytest.raises(ValueError, match="section.key"):
        parse_set_overrides(["a b.c=1"])
    assert parse_set_overrides(["control.protection=true"]) == {"control": {"protection": True}}


def _field_types() -> list[tuple[str, str, str]]:
    return [(sec, f.name, str(f.type)) for sec, cls in _SECTIONS.items()
            for f in dataclasses.fields(cls)]


@settings(max_examples=200, deadline=None)
@given(field=st.sampled_from(_field_types()),
       value=st.one_of(st.booleans(), st.integers(-5, 5), st.floats(allow_nan=False),
                       st.text(max_size=8), st.lists(st.floats(-2, 2), max_size=3)))
def test_field_value_accepts_only_its_type(field, value):
    from mmcsim.studies.scenario import field_value

    sec, name, ftype = field
    base = ftype.replace(" ", "").removesuffix("|None")
    try:
        out = field_value(sec, name, value)
    except ValueError as exc:
        assert f"'{sec}.{name}'" in str(exc)
        return
    if base == "bool":
        assert isinstance(value, bool) and out is value
    elif base in ("int", "float"):
        assert not isinstance(value, bool) and isinstance(value, int | float)
        assert base == "float" or isinstance(value, int)
    elif base == "complex":
        assert not isinstance(value, bool | str) and isinstance(out, complex)
    elif base == "str":
        assert isinstance(value, str)


@settings(max_examples=60, deadline=None)
@given(field=st.sampled_from(BOOL_FIELDS),
       text=st.one_of(st.sampled_from(TEXT_BOOLEANS),
                      st.text(alphabet="truefalsTRUEFALS01 noyf", min_size=1, max_size=6)))
def test_a_boolean_given_as_text_is_applied_or_refused(field, text):
    """Only ``true`` / ``false`` are booleans; anything else is refused, never read as true."""
    sec, key = field
    try:
        over = parse_set_overrides([f"{sec}.{key}={text}"])
        sc = scenario_from_dict(over)
    except ValueError as exc:
        assert f"{sec}.{key}" in str(exc) or "--set" in str(exc)
        assert text.strip() not in ("true", "false")
        return
    assert text.strip() in ("true", "false")
    assert getattr(getattr(sc, sec), key) is (text.strip() == "true")

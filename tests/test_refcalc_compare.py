import pytest

from mmcsim.cli import main
from mmcsim.refcalc.compare import comparison_rows, operating_point


def test_cases_show_the_expected_singularities():
    internal = {r["method"]: r for r in comparison_rows("internal-C")}
    assert internal[2]["singular"] and internal[3]["singular"]
    assert not internal[4]["singular"] and internal[4]["undelivered"] < 1e-12
    ac = {r["method"]: r for r in comparison_rows("ac-C")}
    assert ac[0]["singular"] and ac[1]["singular"]
    assert not any(ac[m]["singular"] for m in (2, 3, 4))
    rated = comparison_rows("rated")
    assert not any(r["singular"] or r["limited"] for r in rated)


def test_cli_compare_prints(capsys):
    assert main(["compare"]) == 0
    text = capsys.readouterr().out
    assert "internal-C" in text and "undelivered" in text
    assert main(["compare", "--case", "nope"]) == 2


def test_unknown_case():
    with pytest.raises(ValueError):
        operating_point("x")

"""Fault definitions: Bollen sags against their closed forms, the paper's singular sags, the
piecewise-constant grid schedule and its evaluator.

Tolerances: the closed forms and identities are checked at rounding-level bounds (1e-12 ...
1e-15, measured 1e-16 ... 1e-15); comparisons with a number printed in the paper use the
rounding of its last printed digit.
"""

import cmath
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmcsim.faults import (
    INTERNAL_FACTOR_PU,
    NAMED_SAGS,
    U_BASE_PHASE,
    Z_ARM_PU,
    Z_EQ_PU,
    Z_S_PU,
    BalancedPreFault,
    BollenSag,
    GridSchedule,
    InternalSingularSag,
    SequenceSag,
    ac_grid_singular,
    bollen_phase_voltages,
    frt_current_at,
    grid_sequence_at,
    grid_voltage_abc,
    internal_singular,
    segment_index,
    singular_sag_table,
)
from mmcsim.refcalc.sequences import abc_to_seq, seq_to_abc

SQ3 = math.sqrt(3.0)
A = cmath.exp(2j * math.pi / 3)  # e^{j 2pi/3}
ALPHA = {"a": 0.0, "b": -2 * math.pi / 3, "c": 2 * math.pi / 3}
OMEGA = 2 * math.pi * 50
V_VALUES = [0.0, 0.1, 0.37, 0.5, 0.9, 1.0]


def closed_form_phase_a(t, V):
    """Closed-form sequence components (background.md section 6, plus A and B)."""
    return {
        "A": (V, 0.0, 0.0),
        "B": ((2 + V) / 3, -(1 - V) / 3, -(1 - V) / 3),
        "C": ((1 + V) / 2, (1 - V) / 2, 0.0),
        "D": ((1 + V) / 2, -(1 - V) / 2, 0.0),
        "E": ((1 + 2 * V) / 3, (1 - V) / 3, (1 - V) / 3),
        "F": ((1 + 2 * V) / 3, -(1 - V) / 3, 0.0),
        "G": ((1 + 2 * V) / 3, (1 - V) / 3, 0.0),
    }[t]


# --- Bollen sags -----------------------------------------------------------------------------


@pytest.mark.parametrize("phase", ["a", "b", "c"])
@pytest.mark.parametrize("V", V_VALUES)
@pytest.mark.parametrize("sag_type", list("ABCDEFG"))
def test_sequence_components_match_closed_forms(sag_type, V, phase):
    up, un, u0 = closed_form_phase_a(sag_type, V)
    # other symmetric phases: U- rotated by e^{-j alpha_k}, U0 by e^{+j alpha_k}
    un = un * cmath.exp(-1j * ALPHA[phase])
    u0 = u0 * cmath.exp(1j * ALPHA[phase])
    gp, gn, g0 = BollenSag(sag_type, V, phase).sequence_pu()
    assert abs(gp - up) < 1e-12
    assert abs(gn - un) < 1e-12
    assert abs(g0 - u0) < 1e-12


@pytest.mark.parametrize("V", V_VALUES)
@pytest.mark.parametrize("sag_type", list("ABCDEFG"))
def test_phase_voltages_are_the_table(sag_type, V):
    table = {
        "A": (V, -V / 2 - 1j * SQ3 / 2 * V, -V / 2 + 1j * SQ3 / 2 * V),
        "B": (V, -0.5 - 1j * SQ3 / 2, -0.5 + 1j * SQ3 / 2),
        "C": (1, -0.5 - 1j * SQ3 / 2 * V, -0.5 + 1j * SQ3 / 2 * V),
        "D": (V, -V / 2 - 1j * SQ3 / 2, -V / 2 + 1j * SQ3 / 2),
        "E": (1, -V / 2 - 1j * SQ3 / 2 * V, -V / 2 + 1j * SQ3 / 2 * V),
        "F": (V, -V / 2 - 1j * (2 + V) / (2 * SQ3), -V / 2 + 1j * (2 + V) / (2 * SQ3)),
        "G": ((2 + V) / 3, -(2 + V) / 6 - 1j * SQ3 / 2 * V, -(2 + V) / 6 + 1j * SQ3 / 2 * V),
    }[sag_type]
    got = BollenSag(sag_type, V).phase_voltages_pu()
    assert np.allclose(got, table, atol=1e-14)
    assert np.allclose(bollen_phase_voltages(sag_type, V), table, atol=1e-14)
    # the sequence components are those of the phase voltages (single source)
    assert np.allclose(BollenSag(sag_type, V).sequence_pu(), abc_to_seq(*table), atol=1e-14)


@pytest.mark.parametrize("sag_type", list("CDEFG"))
@pytest.mark.parametrize("phase", ["a", "b", "c"])
def test_v_zero_is_singular(sag_type, phase):
    up, un, _ = BollenSag(sag_type, 0.0, phase).sequence_pu()
    assert abs(abs(up) - abs(un)) < 1e-12
    # and away from V = 0 it is not
    up, un, _ = BollenSag(sag_type, 0.2, phase).sequence_pu()
    assert abs(up) - abs(un) > 0.1


@pytest.mark.parametrize("V", [0.0, 0.3, 1.0])
@pytest.mark.parametrize("phase", ["a", "b", "c"])
def test_type_a_is_balanced(V, phase):
    ua, ub, uc = BollenSag("A", V, phase).phase_voltages_pu()
    pre = seq_to_abc(1.0 + 0j, 0j, 0j)
    for u, p in zip((ua, ub, uc), pre, strict=True):
        assert abs(u - V * p) < 1e-12
    up, un, u0 = BollenSag("A", V, phase).sequence_pu()
    assert abs(up - V) < 1e-12 and abs(un) < 1e-12 and abs(u0) < 1e-12


@pytest.mark.parametrize("phase", ["a", "b", "c"])
def test_type_b_drops_only_the_faulted_phase(phase):
    V = 0.25
    u = BollenSag("B", V, phase).phase_voltages_pu()
    pre = seq_to_abc(1.0 + 0j, 0j, 0j)
    k = "abc".index(phase)
    for i in range(3):
        expect = V * pre[i] if i == k else pre[i]
        assert abs(u[i] - expect) < 1e-12
    _, _, u0 = BollenSag("B", V, phase).sequence_pu()
    assert abs(abs(u0) - (1 - V) / 3) < 1e-12


@pytest.mark.parametrize("sag_type", ["B", "D", "F"])
@pytest.mark.parametrize("phase", ["a", "b", "c"])
def test_reduced_phase_is_the_faulted_phase(sag_type, phase):
    V = 0.3
    mags = [abs(u) for u in BollenSag(sag_type, V, phase).phase_voltages_pu()]
    k = "abc".index(phase)
    assert abs(mags[k] - V) < 1e-12
    assert all(mags[i] > V + 0.2 for i in range(3) if i != k)


@pytest.mark.parametrize("sag_type", ["C", "E", "G"])
@pytest.mark.parametrize("phase", ["a", "b", "c"])
def test_symmetric_phase_keeps_its_voltage_c_e(sag_type, phase):
    V = 0.3
    u = BollenSag(sag_type, V, phase).phase_voltages_pu()
    pre = seq_to_abc(1.0 + 0j, 0j, 0j)
    k = "abc".index(phase)
    if sag_type in "CE":
        assert abs(u[k] - pre[k]) < 1e-12
    # the two other phases have equal magnitudes
    others = [abs(u[i]) for i in range(3) if i != k]
    assert abs(others[0] - others[1]) < 1e-12


def test_rotation_direction_type_d_phase_b_explicit():
    V = 0.2
    ua, ub, uc = BollenSag("D", V, "b").phase_voltages_pu()
    # phase b carries the faulted pattern V * e^{j alpha_b}
    assert abs(ub - V * cmath.exp(-2j * math.pi / 3)) < 1e-12
    # U- of phase b = U-(phase a) * e^{+j 2pi/3}
    _, un, _ = BollenSag("D", V, "b").sequence_pu()
    assert abs(un - (-(1 - V) / 2) * A) < 1e-12
    _, un_c, _ = BollenSag("D", V, "c").sequence_pu()
    assert abs(un_c - (-(1 - V) / 2) * A.conjugate()) < 1e-12
    # phase c for symmetric phase c
    _, _, uc_c = BollenSag("D", V, "c").phase_voltages_pu()
    assert abs(uc_c - V * cmath.exp(2j * math.pi / 3)) < 1e-12


@pytest.mark.parametrize("sag_type", list("ABCDEFG"))
def test_prefault_at_v_one(sag_type):
    up, un, u0 = BollenSag(sag_type, 1.0, "b").sequence_pu()
    assert abs(up - 1) < 1e-12 and abs(un) < 1e-12 and abs(u0) < 1e-12


def test_balanced_prefault_and_sequence_sag():
    assert BalancedPreFault().sequence_pu() == (1 + 0j, 0j, 0j)
    s = SequenceSag(0.7 + 0.1j, -0.2j, 0.05, t_start=1.0, t_clear=1.5)
    assert s.sequence_pu() == (0.7 + 0.1j, -0.2j, 0.05 + 0j)
    assert s.frt_current_pu() is None
    assert np.allclose(s.phase_voltages_pu(), seq_to_abc(0.7 + 0.1j, -0.2j, 0.05 + 0j))
    s2 = SequenceSag(0.5, 0.5, i_s_pos=0.9)
    assert s2.frt_current_pu() == 0.9 + 0j
    assert s.is_active(1.0) and s.is_active(1.49) and not s.is_active(1.5)


def test_frozen():
    s = BollenSag("C", 0.5)
    with pytest.raises(AttributeError):
        s.V = 0.3  # type: ignore[misc]


# --- AC-grid singular sags -------------------------------------------------------------------


def test_ac_grid_singular_phase_voltages():
    expect = {
        "C": (1, -0.5, -0.5),
        "D": (0, -1j * SQ3 / 2, 1j * SQ3 / 2),
        "E": (1, 0, 0),
        "F": (0, -1j / SQ3, 1j / SQ3),
        "G": (2 / 3, -1 / 3, -1 / 3),
    }
    for t, u in expect.items():
        got = NAMED_SAGS[f"ac_{t}"]().phase_voltages_pu()
        assert np.allclose(got, u, atol=1e-14), t
        assert ac_grid_singular(t).V == 0.0
    with pytest.raises(ValueError, match="sag_type"):
        ac_grid_singular("A")


# --- internal singular sags ------------------------------------------------------------------


@pytest.mark.parametrize("phase", ["a", "b", "c"])
@pytest.mark.parametrize("sag_type", list("CDEFG"))
def test_internal_singular_kvl(sag_type, phase):
    sag = internal_singular(sag_type, phase)
    ug_p, ug_n, _ = sag.sequence_pu()
    i_p = sag.frt_current_pu()
    i_n = 0.0
    # KVL, computed here independently: U_diff = U_g + Z_eq I_s
    z_eq = Z_S_PU + Z_ARM_PU / 2
    ud_p = ug_p + z_eq * i_p
    ud_n = ug_n + z_eq * i_n
    sign = 1.0 if sag_type in "CEG" else -1.0
    kappa = sign * cmath.exp(-1j * ALPHA[phase])
    assert abs(ud_n - kappa * ud_p) < 1e-12
    assert abs(abs(ud_p) - abs(ud_n)) < 1e-12
    if phase == "a":
        assert abs(ud_p - sign * ud_n) < 1e-12
    # U_g+ real positive with the singular sag's |U+|
    mag = 0.5 if sag_type in "CD" else 1 / 3
    assert abs(ug_p - mag) < 1e-15
    # the grid voltage itself is not singular
    assert abs(abs(ug_p) - abs(ug_n)) > 0.05
    assert abs(sag.kappa - kappa) < 1e-12


def test_internal_singular_default_factor_and_current():
    assert abs(Z_EQ_PU - (0.01 + 0.255j)) < 1e-15
    assert abs(abs(INTERNAL_FACTOR_PU) - 0.24) < 1e-15
    assert abs(math.degrees(cmath.phase(INTERNAL_FACTOR_PU)) - 87.75) < 1e-12
    sag = internal_singular("C")
    i_s = sag.i_s_pos
    # the paper's "0.94 at 0 deg" (measured 0.94045 at -0.0043 deg)
    assert abs(abs(i_s) - 0.94) < 0.001
    assert abs(math.degrees(cmath.phase(i_s))) < 0.01
    assert abs(Z_EQ_PU * i_s - INTERNAL_FACTOR_PU) < 1e-15


def test_paper_angle_misprint():
    """0.5 + 0.24 at 87.75 deg = 0.563 at 25.2 deg; the paper prints 0.56 at 25.49 deg."""
    u_diff = internal_singular("C").u_diff_pos
    assert abs(abs(u_diff) - 0.563) < 5e-4  # last digit of 0.563 (measured 0.56305)
    ang = math.degrees(cmath.phase(u_diff))
    assert abs(ang - 25.2) < 0.05  # last digit of 25.2 (measured 25.209)
    assert abs(ang - 25.49) > 0.25  # the printed angle does not follow from the data
    assert abs(internal_singular("C").u_g_neg - u_diff) < 1e-15


def test_internal_singular_overrides():
    z = 0.02 + 0.3j
    s1 = internal_singular("D", z_eq=z, i_s_pos=0.8 - 0.1j)
    assert abs(s1.internal_factor - z * (0.8 - 0.1j)) < 1e-15
    assert abs(s1.frt_current_pu() - (0.8 - 0.1j)) < 1e-15
    s2 = internal_singular("D", z_eq=z, internal_factor=0.1j)
    assert abs(s2.i_s_pos - 0.1j / z) < 1e-15
    s3 = internal_singular("C", z_s=0.0 + 0.1j, z_arm=0.0 + 0.2j)
    assert abs(s3.z_eq - 0.2j) < 1e-15
    with pytest.raises(ValueError, match="internal_factor.*i_s_pos"):
        internal_singular("C", internal_factor=0.1j, i_s_pos=1.0)
    with pytest.raises(ValueError, match="z_eq"):
        InternalSingularSag("C", z_eq=0j)


def test_internal_zero_sequence_e_versus_g():
    e = internal_singular("E")
    g = internal_singular("G")
    assert abs(e.u_g_pos - g.u_g_pos) < 1e-15 and abs(e.u_g_neg - g.u_g_neg) < 1e-15
    assert abs(e.u_g_zero - e.u_g_neg) < 1e-15  # U_X0/U_X- = 1 for type E on phase a
    assert g.u_g_zero == 0
    for t in "CDF":
        assert internal_singular(t).u_g_zero == 0
    # on phase b the ratio U_X0/U_X- rotates with the pattern
    eb = internal_singular("E", "b")
    _, un, u0 = BollenSag("E", 0.0, "b").sequence_pu()
    assert abs(eb.u_g_zero - u0 / un * eb.u_g_neg) < 1e-15
    assert abs(abs(eb.u_g_zero) - abs(e.u_g_zero)) < 1e-12


def test_docs_table_is_printed_from_code():
    doc = Path(__file__).resolve().parents[1] / "docs" / "faults.md"
    assert singular_sag_table() in doc.read_text(encoding="utf-8")


# --- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"sag_type": "H", "V": 0.5}, r"sag_type.*'A'.*got 'H'"),
        ({"sag_type": "C", "V": 1.5}, r"V .*\[0, 1\].*got 1\.5"),
        ({"sag_type": "C", "V": -0.1}, r"V .*\[0, 1\].*got -0\.1"),
        ({"sag_type": "C", "V": float("nan")}, r"V .*nan"),
        ({"sag_type": "C", "V": "0.5"}, r"V .*'0\.5'"),
        ({"sag_type": "C", "V": 0.5, "phase": "d"}, r"phase.*'a', 'b', 'c'.*'d'"),
        ({"sag_type": "C", "V": 0.5, "t_start": 3.0, "t_clear": 2.0}, r"t_clear.*3\.0.*2\.0"),
        ({"sag_type": "C", "V": 0.5, "t_start": 2.0, "t_clear": 2.0}, r"t_clear.*greater"),
        ({"sag_type": "C", "V": 0.5, "t_start": float("inf")}, r"t_start.*inf"),
        ({"sag_type": "C", "V": 0.5, "t_start": -1.0}, r"t_start.*>= 0.*-1\.0"),
        ({"sag_type": "C", "V": 0.5, "t_clear": float("nan")}, r"t_clear.*nan"),
    ],
)
def test_bollen_validation(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        BollenSag(**kwargs)


def test_other_validation():
    with pytest.raises(ValueError, match=r"u_neg.*nan"):
        SequenceSag(1.0, complex(float("nan"), 0.0))
    with pytest.raises(ValueError, match=r"i_s_pos.*inf"):
        SequenceSag(1.0, i_s_pos=complex(float("inf"), 0))
    with pytest.raises(ValueError, match=r"sag_type.*'B'"):
        internal_singular("B")
    with pytest.raises(ValueError, match=r"phase.*'x'"):
        internal_singular("C", "x")
    with pytest.raises(ValueError, match=r"internal_factor.*nan"):
        internal_singular("C", internal_factor=complex(float("nan"), 0))
    with pytest.raises(ValueError, match="overlap"):
        GridSchedule([BollenSag("C", 0.5, t_start=1, t_clear=3), BollenSag("D", 0, t_start=2)])
    with pytest.raises(ValueError, match=r"t_start must be > 0"):
        GridSchedule([BollenSag("C", 0.5, t_start=0.0, t_clear=3)])
    with pytest.raises(ValueError, match="u_base_phase"):
        GridSchedule([], u_base_phase=-1.0)
    with pytest.raises(ValueError, match=r"sags\[0\]"):
        GridSchedule(["C"])


# --- schedule --------------------------------------------------------------------------------


def test_schedule_layout():
    sag = internal_singular("C")  # paper timing 2 s -> 5 s
    sch = GridSchedule([sag])
    tab = sch.voltage_table()
    frt = sch.frt_table()
    assert tab.shape == (3, 7) and tab.dtype == np.float64 and tab.flags.c_contiguous
    assert frt.shape == (3, 3) and frt.dtype == np.float64
    assert list(tab[:, 0]) == [0.0, 2.0, 5.0] and list(frt[:, 0]) == [0.0, 2.0, 5.0]
    assert np.allclose(tab[0, 1:], [U_BASE_PHASE, 0, 0, 0, 0, 0])
    assert np.allclose(tab[2, 1:], [U_BASE_PHASE, 0, 0, 0, 0, 0])
    up, un, u0 = (U_BASE_PHASE * z for z in sag.sequence_pu())
    assert np.allclose(tab[1, 1:], [up.real, up.imag, un.real, un.imag, u0.real, u0.imag])
    assert abs(U_BASE_PHASE - 325e3 / math.sqrt(3)) < 1e-9
    assert np.isnan(frt[0, 1:]).all() and np.isnan(frt[2, 1:]).all()
    assert np.allclose(frt[1, 1:], [sag.i_s_pos.real, sag.i_s_pos.imag])


def test_schedule_empty_and_adjacent():
    tab = GridSchedule().voltage_table()
    assert tab.shape == (1, 7) and tab[0, 0] == 0.0
    s1 = BollenSag("C", 0.5, t_start=1.0, t_clear=2.0)
    s2 = BollenSag("D", 0.2, "c", t_start=2.0, t_clear=3.0)
    tab = GridSchedule([s2, s1], u_base_phase=1.0).voltage_table()
    assert list(tab[:, 0]) == [0.0, 1.0, 2.0, 3.0]
    assert np.allclose(tab[2, 3] + 1j * tab[2, 4], s2.sequence_pu()[1])
    assert np.all(np.diff(tab[:, 0]) > 0)


def test_segment_index():
    tab = np.array([[0.0], [1.0], [2.5], [4.0]])
    for t, i in [(-1.0, 0), (0.0, 0), (0.99, 0), (1.0, 1), (2.49, 1), (2.5, 2), (4.0, 3), (9, 3)]:
        assert segment_index(tab, t) == i


@pytest.mark.parametrize(
    "sag_factory",
    [
        lambda: internal_singular("E", "b"),
        lambda: BollenSag("F", 0.3, "c"),
        lambda: SequenceSag(0.6 - 0.2j, 0.3j, 0.1 + 0.1j),
    ],
)
def test_evaluator_reproduces_waveforms(sag_factory):
    sag = sag_factory()
    sch = GridSchedule([sag])
    tab = sch.voltage_table()
    out = np.empty(3)
    t = np.linspace(0.0, 7.0, 7001)
    for phasors, sel in [
        (seq_to_abc(1.0 + 0j, 0j, 0j), (t < 2.0)),
        (seq_to_abc(*sag.sequence_pu()), (t >= 2.0) & (t < 5.0)),
        (seq_to_abc(1.0 + 0j, 0j, 0j), (t >= 5.0)),
    ]:
        for tt in t[sel]:
            grid_voltage_abc(tab, tt, OMEGA, out)
            for k in range(3):
                X = U_BASE_PHASE * complex(phasors[k])
                expect = math.sqrt(2) * (X * cmath.exp(1j * OMEGA * tt)).real
                assert abs(out[k] - expect) < 1e-12 * U_BASE_PHASE  # rounding: 6e-16
    # vectorised convenience gives the same
    w = sch.voltage_abc(t[::50], OMEGA)
    assert w.shape == (3, t[::50].size)
    grid_voltage_abc(tab, t[100], OMEGA, out)
    assert np.allclose(w[:, 2], out)


def test_switching_instants():
    sag = BollenSag("D", 0.0, "a", t_start=2.0, t_clear=5.0)
    tab = GridSchedule([sag]).voltage_table()
    eps = 1e-9
    pre = grid_sequence_at(tab, 2.0 - eps)
    dur = grid_sequence_at(tab, 2.0)
    post = grid_sequence_at(tab, 5.0)
    last = grid_sequence_at(tab, 5.0 - eps)
    assert np.allclose(pre, (U_BASE_PHASE, 0, 0))
    assert np.allclose(post, (U_BASE_PHASE, 0, 0))
    expect = tuple(U_BASE_PHASE * z for z in sag.sequence_pu())
    assert np.allclose(dur, expect) and np.allclose(last, expect)
    # phase a collapses to zero at t_start (type D, V = 0) in the waveform
    out = np.empty(3)
    grid_voltage_abc(tab, 2.0 + 0.001, OMEGA, out)
    assert abs(out[0]) < 1e-6  # exactly 0 V (measured); 1e-6 V = 4e-12 of the peak
    grid_voltage_abc(tab, 2.0 - 0.001, OMEGA, out)
    assert abs(out[0]) > 0.1 * U_BASE_PHASE
    frt = GridSchedule([internal_singular("D")]).frt_table()
    assert np.isnan(frt_current_at(frt, 1.999).real)
    assert abs(frt_current_at(frt, 2.0) - internal_singular("D").i_s_pos) < 1e-15
    assert np.isnan(frt_current_at(frt, 5.0).imag)


# --- property test ---------------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(
    kind=st.sampled_from(["bollen", "internal"]),
    sag_type=st.sampled_from(list("ABCDEFG")),
    V=st.floats(0.0, 1.0),
    phase=st.sampled_from(["a", "b", "c"]),
)
def test_property_finite_and_bounded(kind, sag_type, V, phase):
    if kind == "internal":
        if sag_type in "AB":
            sag_type = "C"
        sag = internal_singular(sag_type, phase)
    else:
        sag = BollenSag(sag_type, V, phase)
    seq = sag.sequence_pu()
    assert all(math.isfinite(z.real) and math.isfinite(z.imag) for z in seq)
    assert abs(seq[0]) <= 1 + 1e-12 and abs(seq[1]) <= 1 + 1e-12
    assert abs(seq[0]) >= abs(seq[1]) - 1e-12 or kind == "internal"
    tab = GridSchedule([sag]).voltage_table()
    assert np.isfinite(tab).all()
    out = np.empty(3)
    grid_voltage_abc(tab, 3.0, OMEGA, out)
    assert np.isfinite(out).all() and np.all(np.abs(out) <= 2 * math.sqrt(2) * U_BASE_PHASE)


def test_cached_grid_voltage_is_the_uncached_one_bit_for_bit():
    """The engine's segment cache (faults.schedule.grid_voltage_abc_cached) returns exactly
    grid_voltage_abc_rot, at the switching instants, on either side of them, before the
    first row and after the last, for times in any order (the cache refills itself)."""
    from mmcsim.faults.schedule import (
        GRID_CACHE_SIZE,
        grid_voltage_abc_cached,
        grid_voltage_abc_rot,
    )

    tab = GridSchedule([BollenSag("E", 0.3, "b", t_start=2.0, t_clear=5.0)]).voltage_table()
    cache = np.zeros(GRID_CACHE_SIZE)
    a, b = np.empty(3), np.empty(3)
    rng = np.random.default_rng(2)
    times = [2.0, 5.0, np.nextafter(2.0, 0), np.nextafter(5.0, 0), -1.0, 0.0, 9.0, 1e9]
    times += list(np.sort(rng.uniform(-0.5, 7.5, 300))) + list(rng.uniform(-0.5, 7.5, 300))
    for t in times:
        c, s = math.cos(OMEGA * t), math.sin(OMEGA * t)
        grid_voltage_abc_rot(tab, t, c, s, a)
        grid_voltage_abc_cached(tab, t, c, s, cache, b)
        assert np.array_equal(a, b), t
    cache[:] = np.nan  # an unset cache refills too
    grid_voltage_abc_cached(tab, 3.0, 1.0, 0.0, cache, b)
    grid_voltage_abc_rot(tab, 3.0, 1.0, 0.0, a)
    assert np.array_equal(a, b)

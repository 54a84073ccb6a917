"""Rank tolerance of the pseudoinverse methods (ControlConfig.pinv_rcond)."""

import numpy as np
import pytest

from mmcsim.control.controller import ControlConfig
from mmcsim.refcalc.vertical import RCOND, _reference_core


def _solve(method, Ug_p, Ug_n, rcond):
    out = np.zeros(8)
    w = np.zeros((8, 4))
    _reference_core(method, Ug_p, Ug_n, 0j, 0j, 0j, 0j, 0j, np.array([1.0, -0.5, 0.2]),
                    np.zeros(3), 0.0, 10.0, out, np.zeros((3, 4)), np.zeros((4, 4)),
                    np.zeros((3, 4)), w[0], w[1], w[2], w[3], w[4], w[5], w[6], rcond)
    return out


def test_tolerance_decides_nearly_singular_directions():
    # grid voltages within 1e-6 of the singular condition |U+| = |U-| (Method 1)
    Ug_p, Ug_n = 0.5 + 0j, 0.5 * (1 - 1e-6) + 0j
    exact = _solve(1, Ug_p, Ug_n, RCOND)
    loose = _solve(1, Ug_p, Ug_n, 0.05)
    assert exact[7] == 0.0 and exact[4] == 1.0  # not singular at 1e-10: huge, limited
    assert loose[7] == 1.0 and loose[4] == 0.0  # singular at 0.05: truncated, bounded
    peak = abs(complex(loose[0], loose[1])) + abs(complex(loose[2], loose[3]))
    assert np.isfinite(peak) and peak < 10.0


def test_pinv_rcond_validation():
    with pytest.raises(ValueError, match="pinv_rcond"):
        ControlConfig(pinv_rcond=0.0)
    with pytest.raises(ValueError, match="pinv_rcond"):
        ControlConfig(pinv_rcond=2.0)

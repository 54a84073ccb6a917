"""Discrete-time control building blocks (one import point for the compiled controller).

Every block keeps its state in a 1-D float64 array and its coefficients in another 1-D float64
array computed once by a Python constructor (``*_params``); the per-sample kernels are
``numba.njit(cache=True)`` functions taking only floats, ints and float64 arrays, so a compiled
controller step can call them directly. See docs/control.md for the API and the gain design.

Blocks
------
- PI with limits and clamping anti-windup: :mod:`mmcsim.control.pi`.
- Notch filters, their 50/100 Hz cascade, first-order low-pass: :mod:`mmcsim.control.filters`.
- DSOGI sequence extractor (X+, X-, X0): :mod:`mmcsim.control.sequence`.
- SRF-PLL on the normalised positive-sequence q component: :mod:`mmcsim.control.pll`.
- Resonant terms and PI+R: :mod:`mmcsim.control.resonant`.
- Gain design: :mod:`mmcsim.control.design`.

:func:`block_array` declares a block's state or parameter array as a field of a record, so a
controller's records hold each block's array under a name of its own.
"""

from mmcsim.control.design import (
    design_current_pi,
    design_energy_pi,
    design_pi_double_integrator,
    design_pll_pi,
    design_resonant_rl,
    pll_bandwidth_hz,
    rl_effective_plant,
    settling_time_2pct,
)
from mmcsim.control.filters import (
    BIQUAD_PAR_SIZE,
    BIQUAD_STATE_SIZE,
    LP1_PAR_SIZE,
    LP1_STATE_SIZE,
    NOTCH_Q_DEFAULT,
    biquad_params,
    biquad_preset_dc,
    biquad_step,
    lowpass1_params,
    lowpass1_preset_dc,
    lowpass1_step,
    notch_cascade_params,
    notch_coeffs,
    notch_params,
    notch_preset_dc,
    notch_step,
    sos_params,
    sos_preset_dc,
    sos_state,
    sos_state_size,
    sos_step,
)
from mmcsim.control.pi import (
    PI_PAR_SIZE,
    PI_STATE_SIZE,
    pi_params,
    pi_preset,
    pi_state,
    pi_step,
    pi_step_lim,
)
from mmcsim.control.pll import (
    PLL_EPS,
    PLL_OMEGA,
    PLL_PAR_SIZE,
    PLL_STATE_SIZE,
    PLL_THETA,
    PLL_XPI,
    pll_params,
    pll_preset,
    pll_state,
    pll_step,
    wrap_angle,
)
from mmcsim.control.resonant import (
    RES_PAR_SIZE,
    RES_STATE_SIZE,
    pir_params,
    pir_preset,
    pir_state,
    pir_state_size,
    pir_step,
    res_freqz,
    res_params,
    res_preset,
    res_state,
    res_step,
)
from mmcsim.control.sequence import (
    SEQ_K_DEFAULT,
    SEQ_OUT_SIZE,
    SEQ_PAR_SIZE,
    SEQ_STATE_SIZE,
    seq_alphabeta,
    seq_params,
    seq_phasors,
    seq_preset,
    seq_retune,
    seq_state,
    seq_step,
    seq_update,
)
from mmcsim.records import Var

__all__ = [
    # pi
    "PI_PAR_SIZE",
    "PI_STATE_SIZE",
    "pi_params",
    "pi_state",
    "pi_preset",
    "pi_step",
    "pi_step_lim",
    # filters
    "BIQUAD_PAR_SIZE",
    "BIQUAD_STATE_SIZE",
    "LP1_PAR_SIZE",
    "LP1_STATE_SIZE",
    "NOTCH_Q_DEFAULT",
    "biquad_params",
    "biquad_step",
    "biquad_preset_dc",
    "notch_coeffs",
    "notch_params",
    "notch_step",
    "notch_preset_dc",
    "notch_cascade_params",
    "sos_params",
    "sos_state",
    "sos_state_size",
    "sos_step",
    "sos_preset_dc",
    "lowpass1_params",
    "lowpass1_step",
    "lowpass1_preset_dc",
    # sequence
    "SEQ_K_DEFAULT",
    "SEQ_OUT_SIZE",
    "SEQ_PAR_SIZE",
    "SEQ_STATE_SIZE",
    "seq_params",
    "seq_state",
    "seq_preset",
    "seq_retune",
    "seq_step",
    "seq_phasors",
    "seq_alphabeta",
    "seq_update",
    # pll
    "PLL_EPS",
    "PLL_OMEGA",
    "PLL_PAR_SIZE",
    "PLL_STATE_SIZE",
    "PLL_THETA",
    "PLL_XPI",
    "pll_params",
    "pll_state",
    "pll_preset",
    "pll_step",
    "wrap_angle",
    # resonant
    "RES_PAR_SIZE",
    "RES_STATE_SIZE",
    "res_params",
    "res_state",
    "res_preset",
    "res_step",
    "res_freqz",
    "pir_params",
    "pir_state",
    "pir_state_size",
    "pir_step",
    "pir_preset",
    # design
    "design_current_pi",
    "design_energy_pi",
    "design_pi_double_integrator",
    "design_pll_pi",
    "design_resonant_rl",
    "pll_bandwidth_hz",
    "rl_effective_plant",
    "settling_time_2pct",
    # records
    "block_array",
]


def block_array(name: str, size: int, description: str, rows: int = 0) -> Var:
    """A block's state or parameter array as a record field.

    Parameters
    ----------
    name : str
        Field name.
    size : int
        Length of the block's array (its ``*_STATE_SIZE`` or ``*_PAR_SIZE``).
    description : str
        What the array holds (one line).
    rows : int
        0: one array; n > 0: one array per phase, a field of shape ``(n, size)``.

    Returns
    -------
    Var
        The declaration, dimensions ``(name_i,)`` or ``("phase", name_i)``.
    """
    shape = (rows, size) if rows else (size,)
    dims = ("phase", f"{name}_i") if rows else (f"{name}_i",)
    return Var(name, "", description, shape, dims=dims)

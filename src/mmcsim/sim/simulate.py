"""High-level entry point: simulate the MMC with the paper's controller."""

from __future__ import annotations

import xarray as xr

from mmcsim.control.controller import (
    N_OUT,
    REC_NAMES,
    ControlConfig,
    controller_initial_state,
    controller_params,
)
from mmcsim.faults.schedule import GridSchedule
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.plant.steady import steady_state
from mmcsim.sim.engine import SimConfig, initial_plant_state, run_engine
from mmcsim.sim.kernel import CTRL_PAPER
from mmcsim.sim.results import to_dataset


def simulate(
    params: MMCParams | None = None,
    op: OperatingPoint | None = None,
    control: ControlConfig | None = None,
    sim: SimConfig | None = None,
    grid: GridSchedule | None = None,
    attrs: dict | None = None,
    raise_on_bound: bool = True,
    progress=None,
) -> xr.Dataset:
    """Run one closed-loop simulation from the steady state of the operating point.

    Parameters
    ----------
    params : MMCParams, optional
        Plant parameters (default: the paper's Table II).
    op : OperatingPoint, optional
        Set-points (default: P = 0.95 pu, Q = 0.31 pu, inverter).
    control : ControlConfig, optional
        Controller settings (default: Method 4).
    sim : SimConfig, optional
        Engine settings (default: arm-averaged model, 0.2 s).
    grid : GridSchedule, optional
        Grid voltage and fault schedule (default: balanced 1 pu).
    attrs : dict, optional
        Extra attributes stored with the result (e.g. the scenario name).
    raise_on_bound : bool
        Raise :class:`mmcsim.sim.engine.SimulationError` on a numerical blow-up (otherwise the
        dataset records it in ``attrs["status"]``).
    progress : callable, optional
        ``progress(t_done, t_end)``, called about 50 times during the run.

    Returns
    -------
    xarray.Dataset
        Recorded signals; see :func:`mmcsim.sim.results.to_dataset`.
    """
    params = params or MMCParams()
    op = op or OperatingPoint()
    control = control or ControlConfig()
    sim = sim or SimConfig(T_s=control.T_s)
    if abs(sim.T_s - control.T_s) > 1e-12:
        raise ValueError(
            f"parameter 'T_s' = {sim.T_s!r} of SimConfig differs from ControlConfig.T_s = "
            f"{control.T_s!r}: they must be equal"
        )
    grid = grid or GridSchedule((), u_base_phase=params.U_base)
    ss = steady_state(params, op)
    cpar = controller_params(params, op, control, grid.frt_table(), sim.delay_samples)
    cstate = controller_initial_state(params, cpar, ss, control)
    out = run_engine(
        params, sim, grid.voltage_table(), CTRL_PAPER, cstate, cpar, N_OUT, list(REC_NAMES),
        op=op, initial=initial_plant_state(params, ss, sim.model),
        attrs={"control": control.__dict__, "grid": repr(grid), **(attrs or {})},
        raise_on_bound=raise_on_bound, progress=progress,
    )
    return to_dataset(out, params.N)

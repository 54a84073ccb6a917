"""High-level entry point: simulate the MMC with the paper's controller."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, replace
from typing import Any

from mmcsim._text import shown
from mmcsim.control.controller import ControlConfig
from mmcsim.control.interface import paper_controller
from mmcsim.faults.schedule import GridSchedule
from mmcsim.methods import ReferenceMethod, resolve_method
from mmcsim.plant.model import build_plant
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.plant.steady import steady_state
from mmcsim.results import Result
from mmcsim.sim.dataset import to_dataset
from mmcsim.sim.engine import SimConfig, run_engine


def simulate(
    params: MMCParams | None = None,
    op: OperatingPoint | None = None,
    control: ControlConfig | None = None,
    sim: SimConfig | None = None,
    grid: GridSchedule | None = None,
    attrs: Mapping[str, Any] | None = None,
    config: Mapping[str, Any] | None = None,
    raise_on_bound: bool = True,
    progress=None,
    record_submodules: bool = False,
) -> Result:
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
    attrs : mapping, optional
        Extra run attributes stored with the result (e.g. the scenario name, fault window).
    config : mapping, optional
        Entries of the resolved configuration that the call does not know (a scenario passes
        its name, description and fault); stored with the result.
    raise_on_bound : bool
        Raise :class:`mmcsim.sim.engine.SimulationError` on a numerical blow-up (otherwise the
        result records it in its status).
    progress : callable, optional
        ``progress(t_done, t_end)``, called about 50 times during the run.
    record_submodules : bool
        Also record every submodule's insertion and capacitor voltage (variables ``inserted``
        and ``v_sm``, dimensions time, arm, submodule; per-submodule model only,
        :func:`mmcsim.sim.engine.run_engine`).

    Returns
    -------
    Result
        The recorded signals (:mod:`mmcsim.io.dataset` describes the format).
    """
    params = params or MMCParams()
    op = op or OperatingPoint()
    control = control or ControlConfig()
    sim = sim or SimConfig(T_s=control.T_s)
    if abs(sim.T_s - control.T_s) > 1e-12:
        raise ValueError(
            f"parameter 'T_s' = {shown(sim.T_s)} of SimConfig differs from ControlConfig.T_s = "
            f"{shown(control.T_s)}: they must be equal"
        )
    grid = grid or GridSchedule((), u_base_phase=params.U_base)
    ss = steady_state(params, op)
    ctrl = paper_controller(params, op, control, ss, grid.frt_table(), sim.delay_samples)
    plant = build_plant(params, sim.model, sim.sorting, ss=ss)
    out = run_engine(params, sim, grid.voltage_table(), ctrl, op=op, plant=plant,
                     raise_on_bound=raise_on_bound, progress=progress,
                     record_submodules=record_submodules)
    resolved = {
        "params": params.to_dict(),
        "op": {"P": op.P, "Q": op.Q, "U_g": [complex(op.U_g).real, complex(op.U_g).imag]},
        "control": asdict(control),
        "sim": asdict(sim),
        "grid": repr(grid),
        **(config or {}),
    }
    return Result(to_dataset(out, params.N, resolved, attrs))


def check_method(method, params: MMCParams | None = None, op: OperatingPoint | None = None,
                 control: ControlConfig | None = None) -> ReferenceMethod:
    """Resolve, compile and probe a reference method before any run.

    The controller of the operating point's steady state is built with the method, which
    compiles the method (or loads it from the cache) and calls it twice at that point
    (:func:`mmcsim.control.interface.probe_method`).

    Parameters
    ----------
    method : int, str, ReferenceMethod or callable
        The method (:mod:`mmcsim.methods`).
    params : MMCParams, optional
        Plant parameters (default: Table II).
    op : OperatingPoint, optional
        Set-points (default: the rated point).
    control : ControlConfig, optional
        Controller settings (default: the defaults); its method is replaced by ``method``.

    Returns
    -------
    ReferenceMethod

    Raises
    ------
    ValueError
        The spec names no method, or the method cannot be used
        (:class:`mmcsim.methods.MethodError`).
    """
    params = params or MMCParams()
    op = op or OperatingPoint()
    control = replace(control or ControlConfig(), method=method)
    paper_controller(params, op, control, steady_state(params, op))
    return resolve_method(control.method)

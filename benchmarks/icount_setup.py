"""The closed loop as ``benchmarks/icount.py`` and ``icount_blocks.py`` measure it.

The controller and schedule of ``bench_engine.py`` and the plant and records ``run_engine``
builds (the same calls), so that both programs step ``run_loop`` on the same state.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def loop_setup(model: str, n: int, t_end: float, controller: str, method: str = "4", **sim):
    import numpy as np

    from mmcsim.control.interface import openloop_controller
    from mmcsim.control.openloop import openloop_params
    from mmcsim.plant.params import MMCParams, OperatingPoint
    from mmcsim.plant.steady import steady_state
    from mmcsim.sim.engine import SimConfig

    sys.path.insert(0, str(HERE))
    from bench_engine import grid_table, paper_controller

    p = MMCParams(N=n)
    cfg = SimConfig(model=model, t_end=t_end, **sim)
    if controller == "paper":
        ctrl = paper_controller(p, cfg, method=int(method) if method.isdigit() else method)
    else:
        ss = steady_state(p, OperatingPoint())
        ctrl = openloop_controller(openloop_params(p.omega, ss.A, ss.U_diff))
    return p, cfg, grid_table(p), ctrl, np


def loop_state(p, cfg, sched, ctrl):
    """The plant and the records ``run_engine`` builds (the same calls), to step run_loop."""
    from mmcsim.plant.model import build_plant
    from mmcsim.plant.params import OperatingPoint
    from mmcsim.plant.steady import steady_state
    from mmcsim.sim.engine import loop_records

    plant = build_plant(p, cfg.model, cfg.sorting, ss=steady_state(p, OperatingPoint()))
    lc, ls, rec = loop_records(p, cfg)
    return plant, lc[0], rec, ls[0], int(lc[0]["n_steps"])

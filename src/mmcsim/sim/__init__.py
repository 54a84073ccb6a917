"""The engine: plant and controller in one compiled fixed-step loop.

- :mod:`mmcsim.sim.engine` -- :class:`SimConfig`, :func:`run_engine`;
- :mod:`mmcsim.sim.kernel` -- the compiled loop (sample, control, hold, modulate, record,
  integrate);
- :mod:`mmcsim.sim.signals` -- the signal table of a run;
- :mod:`mmcsim.sim.dataset` -- the record array as a result dataset;
- :mod:`mmcsim.sim.simulate` -- :func:`simulate`, the closed-loop entry point, and
  :func:`check_method` (a reference method compiled and probed before any run).
"""

from mmcsim.sim.engine import MethodFailure, SimConfig, SimulationError, run_engine
from mmcsim.sim.signals import SIGNALS
from mmcsim.sim.simulate import check_method, simulate

__all__ = ["SIGNALS", "MethodFailure", "SimConfig", "SimulationError", "check_method",
           "run_engine", "simulate"]

"""The discrete-time controller of the paper (its Figure 2) and its blocks.

- :mod:`mmcsim.control.controller` -- :class:`ControlConfig` and the compiled controller step,
  one call per block of the diagram;
- the diagram's blocks, each with its own records: :mod:`~mmcsim.control.grid_side`
  (synchronisation, AC current reference and control), :mod:`~mmcsim.control.energy` (energy
  filters and loops, DC additive current references), :mod:`~mmcsim.control.reference` (AC
  additive current references through the reference method, U_diff^0DC loop),
  :mod:`~mmcsim.control.arm_side` (additive current control, arm references, protection);
- :mod:`mmcsim.control.signals` -- what a controller outputs and records;
- :mod:`mmcsim.control.interface` -- the controller as the engine calls it;
- elementary blocks: :mod:`~mmcsim.control.pi`, :mod:`~mmcsim.control.sequence`,
  :mod:`~mmcsim.control.pll`, :mod:`~mmcsim.control.resonant`,
  :mod:`~mmcsim.control.filters`, gain design in :mod:`~mmcsim.control.design`;
- :mod:`mmcsim.control.openloop` -- steady-state references for plant tests.
"""

from mmcsim.control.controller import METHODS, ControlConfig
from mmcsim.control.interface import Controller, openloop_controller, paper_controller
from mmcsim.control.signals import CONTROL_OUTPUT, CONTROLLER_SIGNALS, TRIP_CAUSES

__all__ = ["CONTROLLER_SIGNALS", "CONTROL_OUTPUT", "METHODS", "TRIP_CAUSES", "ControlConfig",
           "Controller", "openloop_controller", "paper_controller"]

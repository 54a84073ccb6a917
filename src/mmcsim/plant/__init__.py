"""The converter circuit: parameters, network, arm models, steady state, declared signals.

- :mod:`mmcsim.plant.params` -- Table II defaults, per-unit bases, Table III deviations;
- :mod:`mmcsim.plant.circuit` -- the ten-unknown network of six arms, reactors and DC poles,
  and its RK4 step with the insertion held;
- :mod:`mmcsim.plant.arms` -- arm-averaged and per-submodule arms (modulator, NLC, sorting,
  capacitor update, measurement); the per-submodule positions' bookkeeping in
  :mod:`mmcsim.plant.arm_positions`, the balancing sort in :mod:`mmcsim.plant.merge_sort`;
- :mod:`mmcsim.plant.model` -- the :class:`Plant` bundle and the calls the engine makes;
- :mod:`mmcsim.plant.steady` -- the phasor steady state a run starts from;
- :mod:`mmcsim.plant.signals` -- the plant's signals and the controller's measurements.
"""

from mmcsim.plant.model import Plant, build_plant
from mmcsim.plant.params import TABLE_III, MMCParams, OperatingPoint
from mmcsim.plant.steady import SteadyState, steady_state

__all__ = ["TABLE_III", "MMCParams", "OperatingPoint", "Plant", "SteadyState", "build_plant",
           "steady_state"]

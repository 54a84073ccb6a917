"""mmcsim: modular multilevel converter simulation and internal-energy control.

Layers (see ``docs/architecture.md``):

- :mod:`mmcsim.refcalc` -- sequence transforms and the AC additive current reference
  methods 0-4 of the paper (usable on their own).
- :mod:`mmcsim.plant` -- the converter circuit (arm-averaged and per-submodule models).
- :mod:`mmcsim.control` -- the discrete-time grid-following controller.
- :mod:`mmcsim.faults` -- voltage-sag definitions (Bollen types A-G, internal singular sags).
- :mod:`mmcsim.sim` -- the fixed-step compiled engine that runs plant and controller.
- :mod:`mmcsim.studies` -- the paper's named case studies.
- :mod:`mmcsim.io` -- result files and exports.
"""

from mmcsim._version import __version__

__all__ = ["__version__"]

"""Checks of mmcsim against independent tools: the per-submodule plant against ngspice.

- :mod:`mmcsim.validation.netlist` -- a per-submodule run's converter as a SPICE netlist, its
  recorded switching replayed;
- :mod:`mmcsim.validation.ngspice` -- ngspice in batch mode, its raw file read back;
- :mod:`mmcsim.validation.replay` -- the closed-loop run, the replay and the comparison.

The top layer of the package (``docs/architecture.md``): nothing in mmcsim imports it.
"""

"""``mmcsim sweep`` in the ``add_arguments(parser)`` / ``main(args)`` form of ``mmcsim.cli``."""

from mmcsim.sweep.cli import add_sweep_arguments as add_arguments
from mmcsim.sweep.cli import sweep_main as main

__all__ = ["add_arguments", "main"]

"""Parameter sweeps and fault-survival maps (``mmcsim sweep``, ``mmcsim map``).

- :mod:`mmcsim.sweep.study`: study files (TOML), axes, grid points and run ids;
- :mod:`mmcsim.sweep.runner`: the run engine (serial, joblib, Dask), streamed table, resume;
- :mod:`mmcsim.sweep.maps`: survival maps with the analytic conditioning beside them;
- the commands ``mmcsim sweep`` and ``mmcsim map`` live in :mod:`mmcsim.cli.sweep` and
  :mod:`mmcsim.cli.map`.

See ``docs/sweeps.md``.
"""

from mmcsim.sweep.runner import (
    BACKENDS,
    SweepResult,
    load_results,
    read_table,
    run_point,
    run_sweep,
    warm_up,
)
from mmcsim.sweep.study import (
    DEFAULT_METRICS,
    DERIVED_AXES,
    GridPoint,
    Study,
    expand_range,
    load_study,
    run_id_of,
    study_from_dict,
)

__all__ = [
    "BACKENDS",
    "DEFAULT_METRICS",
    "DERIVED_AXES",
    "GridPoint",
    "Study",
    "SweepResult",
    "expand_range",
    "load_results",
    "load_study",
    "read_table",
    "run_id_of",
    "run_point",
    "run_sweep",
    "study_from_dict",
    "warm_up",
]

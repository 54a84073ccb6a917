"""The public entry points at the top of the package: ``mmcsim.run`` and friends.

>>> import mmcsim
>>> res = mmcsim.run("internal_D", method=4, model="averaged")      # doctest: +SKIP
>>> res.tripped, res.metrics()["peak_E_ul_rel"]                      # doctest: +SKIP
>>> res = mmcsim.run("my_case.toml")                                 # a scenario file
>>> res = mmcsim.run(mmcsim.Scenario(), overrides={"sim": {"t_end": 0.5}})
>>> res = mmcsim.run("ac_C", method="mypkg.methods:damped_ls")     # doctest: +SKIP

Everything returns a :class:`mmcsim.Result`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from mmcsim.config import load_scenario_file
from mmcsim.methods import method_spec
from mmcsim.results import Result
from mmcsim.studies.paper import PAPER_SCENARIOS, paper_scenario
from mmcsim.studies.scenario import Scenario, scenario_from_dict


def scenario(what: str | os.PathLike | Scenario = "ac_C", *, method: Any = None,
             model: str | None = None, timing: str | None = None,
             overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Resolve a scenario: a built-in name, a TOML scenario file or a :class:`Scenario`.

    Parameters
    ----------
    what : str, path-like or Scenario
        A built-in scenario name (``mmcsim list``: ``"rated"``, ``"ac_C"``, ...,
        ``"internal_D_dev10"``), the path of a TOML scenario file, or a scenario.
    method : int, str, ReferenceMethod or callable, optional
        Reference method (:mod:`mmcsim.methods`): 0-5, an import path
        ``"package.module:function"``, or a method object or kernel function (registered in
        this process under its import path). Built-in scenarios default to 4; otherwise it
        overrides ``control.method``.
    model : {"averaged", "submodule"}, optional
        Arm model (built-in default ``"averaged"``; otherwise overrides ``sim.model``).
    timing : {"short", "paper"}, optional
        Fault timing of a built-in scenario (default ``"short"``).
    overrides : mapping, optional
        Section overrides, e.g. ``{"control": {"I_sum_max": 0.3}, "sim": {"t_end": 1.0}}``.

    Returns
    -------
    Scenario
    """
    if method is not None:
        method = method_spec(method)
    if isinstance(what, Scenario):
        sc = what
    elif isinstance(what, str) and what in PAPER_SCENARIOS:
        sc = paper_scenario(what, 4 if method is None else method, model or "averaged",
                            timing or "short")
        method = model = None
    else:
        path = Path(what)
        if not path.is_file():
            raise ValueError(f"parameter 'what' = {str(what)!r} is not allowed: must be a "
                             f"built-in scenario ({', '.join(PAPER_SCENARIOS)}), a scenario "
                             "file or a Scenario")
        if timing is not None:
            raise ValueError("parameter 'timing' applies to built-in scenarios only")
        sc = load_scenario_file(path).scenario
    extra: dict[str, dict] = {}
    if method is not None:
        extra["control"] = {"method": method}
    if model is not None:
        extra["sim"] = {"model": model}
    for sec, vals in (overrides or {}).items():
        if isinstance(vals, Mapping):
            extra.setdefault(sec, {}).update(vals)
        else:  # name, description
            extra[sec] = vals
    return scenario_from_dict(extra, base=sc) if extra else sc


def run(what: str | os.PathLike | Scenario = "ac_C", *, method: Any = None,
        model: str | None = None, timing: str | None = None,
        overrides: Mapping[str, Any] | None = None,
        progress: Callable[[float, float], None] | None = None) -> Result:
    """Simulate a scenario and return its :class:`Result`.

    Parameters
    ----------
    what : str, path-like or Scenario
        A built-in scenario name, a TOML scenario file or a scenario (see :func:`scenario`).
    method : int, str, ReferenceMethod or callable, optional
        Reference method (see :func:`scenario`).
    model : {"averaged", "submodule"}, optional
        Arm model.
    timing : {"short", "paper"}, optional
        Fault timing of a built-in scenario.
    overrides : mapping, optional
        Section overrides, e.g. ``{"control": {"vertical_control": False}}``.
    progress : callable, optional
        ``progress(t_done, t_end)``, called about 50 times during the run.

    Returns
    -------
    Result
    """
    sc = scenario(what, method=method, model=model, timing=timing, overrides=overrides)
    return sc.run(progress=progress)


def load(path: str | os.PathLike) -> Result:
    """Load a result file written by ``Result.save`` or ``mmcsim run``.

    Parameters
    ----------
    path : path-like
        A ``result.nc`` file.

    Returns
    -------
    Result
    """
    return Result.load(path)

"""The paper's named case studies (Section VI) as scenarios.

Names: ``rated``; ``ac_C`` ... ``ac_G`` (AC-grid singular sags, Bollen types at V = 0);
``internal_C`` ... ``internal_G`` (internal singular sags, eq. int_sing, with their
fault-ride-through current); ``internal_D_dev5`` and ``internal_D_dev10`` (internal singular D
with the arm-impedance sets of Table III, Method 4).

Timing: the paper applies the fault at 2 s, clears it at 5 s and runs to 7 s (``timing =
"paper"``). The default ``timing = "short"`` applies it at 0.5 s, clears at 2.0 s and runs to
3.0 s: the steady-state start makes the first 2 s of the paper's runs unnecessary, and 1.5 s of
fault still covers the paper's latest reported trips (1-1.5 s after inception).
"""

from __future__ import annotations

from mmcsim._text import shown
from mmcsim.control.controller import ControlConfig
from mmcsim.methods import method_spec
from mmcsim.plant.params import TABLE_III, MMCParams
from mmcsim.sim.engine import SimConfig
from mmcsim.studies.scenario import FaultSpec, Scenario

TIMINGS = {"short": (0.5, 2.0, 3.0), "paper": (2.0, 5.0, 7.0)}
SAG_LETTERS = ("C", "D", "E", "F", "G")

_DESCR = {
    "rated": "balanced operation at P = 0.95 pu, Q = 0.31 pu (capacitive)",
    **{f"ac_{x}": f"AC-grid singular sag type {x} (V = 0, |U+| = |U-|)" for x in SAG_LETTERS},
    **{f"internal_{x}": f"internal singular sag type {x} (U_diff+ = +-U_diff-, eq. int_sing)"
       for x in SAG_LETTERS},
    "internal_D_dev5": "internal singular sag D with the +-5 % arm impedances of Table III",
    "internal_D_dev10": "internal singular sag D with the +-10 % arm impedances of Table III",
}

#: Scenario names of the paper's comparison, in the order of its figures.
PAPER_SCENARIOS = tuple(_DESCR)


def describe(name: str) -> str:
    """One-line description of a built-in scenario.

    Parameters
    ----------
    name : str
        One of :data:`PAPER_SCENARIOS`.

    Returns
    -------
    str
    """
    return _DESCR[name]


def paper_scenario(
    name: str,
    method: int | str = 4,
    model: str = "submodule",
    timing: str = "short",
    rec_dt: float = 1e-3,
) -> Scenario:
    """Build a named paper scenario.

    Parameters
    ----------
    name : str
        One of :data:`PAPER_SCENARIOS`.
    method : int or str
        AC additive current reference method: 0-6 or the import path of any other
        (:mod:`mmcsim.methods`; the deviation cases use 4 in the paper but any method is
        accepted).
    model : {"submodule", "averaged"}
        Arm model (the paper used a per-submodule "accelerated" model).
    timing : {"short", "paper"}
        Fault timing, see the module docstring.
    rec_dt : float
        Recording interval in s.

    Returns
    -------
    Scenario
    """
    if not isinstance(name, str) or name not in _DESCR:
        raise ValueError(f"parameter 'scenario' = {shown(name)} is not allowed: must be one of "
                         f"{list(_DESCR)}")
    if not isinstance(timing, str) or timing not in TIMINGS:
        raise ValueError(f"parameter 'timing' = {shown(timing)} is not allowed: must be one of "
                         f"{list(TIMINGS)}")
    method = method_spec(method)
    if isinstance(rec_dt, bool) or not isinstance(rec_dt, (int, float)):
        raise ValueError(f"parameter 'rec_dt' = {shown(rec_dt)} is not allowed: must be a number "
                         "(s)")
    t_start, t_clear, t_end = TIMINGS[timing]
    params = MMCParams()
    fault = FaultSpec()
    if name.startswith("ac_"):
        fault = FaultSpec(kind="bollen", sag_type=name[-1], V=0.0, t_start=t_start,
                          t_clear=t_clear)
    elif name.startswith("internal_"):
        letter = name.split("_")[1]
        fault = FaultSpec(kind="internal_singular", sag_type=letter, t_start=t_start,
                          t_clear=t_clear)
        if name.endswith("dev5") or name.endswith("dev10"):
            params = MMCParams(arm_z_dev=TABLE_III[name.split("_")[-1]])
    control = ControlConfig(method=method)
    sim = SimConfig(model=model, t_end=t_end, rec_dt=rec_dt, T_s=control.T_s)
    return Scenario(name=name, description=_DESCR[name], params=params, control=control,
                    sim=sim, fault=fault)

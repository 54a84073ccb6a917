"""The signal table of a run: every recorded or derived signal, declared once.

A result's variables come from three declarations, each where its quantity is computed:

- the plant's signals (:data:`mmcsim.plant.signals.PLANT_SIGNALS`), sampled at every recording
  instant of the plant step;
- the controller's output and internal signals (:data:`mmcsim.control.signals.CONTROL_OUTPUT`,
  :data:`~mmcsim.control.signals.CONTROLLER_SIGNALS`), held between controller samples;
- the energies derived from the arm energies after the run (:data:`DERIVED`).

:data:`RECORD_ROW` is the row the compiled loop writes (its dtype is the record array's);
:data:`SIGNALS` maps every variable name of a result to its :class:`~mmcsim.records.Var`,
from which the dataset's ``units``/``long_name`` attributes, the export channels and the
user guide's signal table are derived.
"""

from __future__ import annotations

from collections.abc import Iterable

from mmcsim._text import shown_names
from mmcsim.control.signals import CONTROL_OUTPUT, CONTROLLER_SIGNALS
from mmcsim.plant.signals import PLANT_SIGNALS
from mmcsim.records import Record, Var

#: One recorded sample: the plant's state at the start of the step and the held controller
#: output (``ctrl``: the controller's signals, absent from open-loop results).
RECORD_ROW = Record("record row", [
    *(PLANT_SIGNALS[n] for n in ("t", "u_g", "i_s", "i_arm", "u_arm", "v_sum", "v_max",
                                 "v_min", "E_arm", "v_n", "i_dc")),
    CONTROL_OUTPUT["u_ref"],
    Var("ctrl", record=CONTROLLER_SIGNALS, rate="control"),
], doc="one row of the record array written by the compiled loop")

#: Signals computed from the recorded arm energies and capacitor sums (``docs/theory.md``,
#: "Energies"): E_t = sum of the six, leg E^k = E_u^k + E_l^k, E_a->b = E^a - E^b,
#: E_a->c = E^a - E^c, E_u->l^k = E_u^k - E_l^k.
DERIVED = Record("derived signals", [
    Var("v_mean", "V", "mean submodule voltage", (6,), rate="derived"),
    Var("E_t", "J", "total energy", rate="derived"),
    Var("E_ab", "J", "horizontal energy E_a->b", rate="derived"),
    Var("E_ac", "J", "horizontal energy E_a->c", rate="derived"),
    Var("E_ul", "J", "vertical energy E_u->l", (3,), rate="derived"),
], doc="signals derived from the record after the run")


def _catalogue() -> dict[str, Var]:
    out: dict[str, Var] = {}
    for rec in (RECORD_ROW, CONTROLLER_SIGNALS, DERIVED):
        for v in rec:
            if v.record is None and v.name != "t":
                out[v.name] = v
    return out


#: Every time-series variable of a result dataset, by name.
SIGNALS: dict[str, Var] = _catalogue()


def signal_table_markdown() -> str:
    """The user guide's table of signals (name, dims, unit, rate, description).

    Returns
    -------
    str
        A Markdown table.
    """
    rows = ["| signal | dims | unit | rate | description |", "|---|---|---|---|---|"]
    for v in SIGNALS.values():
        dims = ", ".join(("time",) + tuple(v.dims or ()))
        rows.append(f"| `{v.name}` | {dims} | {v.unit or '–'} | {v.rate} | {v.description} |")
    return "\n".join(rows)


def recorded_signals() -> tuple[str, ...]:
    """Every signal a closed-loop run records (plant, controller and derived), sorted.

    Returns
    -------
    tuple of str
    """
    return tuple(sorted(SIGNALS))


def check_signal_names(names: Iterable[str], origin: str) -> None:
    """Refuse signal names a run does not record (before the run).

    Parameters
    ----------
    names : iterable of str
        Signal names (without components).
    origin : str
        Where they were given, e.g. ``"case.toml: parameter 'output.signals'"``.

    Raises
    ------
    ValueError
        Naming the unknown signals and listing the recorded ones.
    """
    known = recorded_signals()
    bad = sorted({n for n in names if n not in known})
    if bad:
        raise ValueError(f"{origin} contains {shown_names(bad)}: not recorded; available are "
                         f"{shown_names(known)} (all of them: mmcsim list signals)")

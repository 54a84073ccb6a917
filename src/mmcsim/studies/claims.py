"""The paper's claims, one row each, and how they are judged on simulated cells.

A *cell* is one (scenario, method) run of the comparison; a *claim* is a statement of the
paper about a set of cells, e.g. "Method 0 trips in the AC-grid singular sags C-F". Each claim
is encoded once (:data:`CLAIMS`) from the paper's Section VI text (``docs/reproduction.md``
quotes it) with the outcome it asserts for each of its cells, an outcome of
:mod:`mmcsim.results.outcomes` or :data:`RIDES`:

- ``"trips"``: the protection trips the converter during the fault (optionally within a window
  after inception, :attr:`Claim.trip_window_s`);
- ``"drifts"``: it rides through with a sustained vertical energy drift at clearance;
- ``"survives"``: it rides through and recovers;
- ``"rides"``: it rides through (drift or not), i.e. it does not trip.

A claim *holds* in a configuration when every one of its cells shows the asserted outcome. The
robustness study (:mod:`mmcsim.sweep.robustness`) evaluates every claim over many
configurations of the parameters the paper leaves unstated.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from mmcsim.results.outcomes import DRIFTS, RIDES_THROUGH, SURVIVES, TRIPS, run_outcome

_AC = tuple(f"ac_{x}" for x in "CDEFG")
_INTERNAL = tuple(f"internal_{x}" for x in "CDEFG")
_DEV = ("internal_D_dev5", "internal_D_dev10")
#: What a claim asserts of a cell that rides through, drift or not (:data:`RIDES_THROUGH`).
RIDES = "rides"
#: The outcomes a claim can assert.
CLAIM_OUTCOMES = (TRIPS, DRIFTS, SURVIVES, RIDES)


@dataclass(frozen=True)
class Claim:
    """One claim of the paper.

    Attributes
    ----------
    key : str
        Short identifier (``claims.csv`` column ``claim``).
    text : str
        The claim in words.
    scenarios : tuple of str
        Its scenarios.
    methods : tuple of int
        Its methods (every scenario x method pair is a cell).
    outcome : {"trips", "drifts", "survives", "rides"}
        The outcome it asserts for every cell.
    trip_window_s : tuple of float or None
        For ``"trips"``: the window after inception in which the trip must happen, s.
    source : str
        Where the paper says it.
    """

    key: str
    text: str
    scenarios: tuple[str, ...]
    methods: tuple[int, ...]
    outcome: str
    trip_window_s: tuple[float, float] | None = None
    source: str = ""

    def __post_init__(self) -> None:
        if self.outcome not in CLAIM_OUTCOMES:
            raise ValueError(f"claim {self.key}: outcome {self.outcome!r} is not allowed: must "
                             f"be one of {CLAIM_OUTCOMES}")

    @property
    def cells(self) -> tuple[tuple[str, int], ...]:
        """The (scenario, method) cells of the claim."""
        return tuple((s, m) for s in self.scenarios for m in self.methods)

    def cell_holds(self, metrics: Mapping, t_start: float) -> bool:
        """Whether one simulated cell shows the asserted outcome.

        Parameters
        ----------
        metrics : mapping
            The run's metrics (:func:`mmcsim.results.metrics.run_metrics`).
        t_start : float
            Fault inception of the run, s.

        Returns
        -------
        bool
        """
        sim = run_outcome(metrics)
        if self.outcome == RIDES:
            return sim in RIDES_THROUGH
        if sim != self.outcome:
            return False
        if self.outcome == TRIPS and self.trip_window_s is not None:
            dt = float(metrics["trip_time_s"]) - t_start
            lo, hi = self.trip_window_s
            return math.isfinite(dt) and lo <= dt <= hi
        return True


CLAIMS: tuple[Claim, ...] = (
    Claim("m0_trips_ac_CF", "Method 0 trips in the AC-grid singular sags C-F",
          _AC[:4], (0,), TRIPS, None, "VI-C"),
    Claim("m0_drifts_ac_G", "Method 0 survives AC-grid singular G marginally, with drift",
          ("ac_G",), (0,), DRIFTS, None, "VI-C"),
    Claim("m13_drift_ac_CEG", "Methods 1 and 3 drift in AC-grid singular C, E and G",
          ("ac_C", "ac_E", "ac_G"), (1, 3), DRIFTS, None, "VI-C"),
    Claim("m13_ride_ac_DF", "Methods 1 and 3 ride through AC-grid singular D and F",
          ("ac_D", "ac_F"), (1, 3), RIDES, None, "VI-C"),
    Claim("m24_survive_ac", "Methods 2 and 4 ride through every AC-grid singular sag and "
          "recover", _AC, (2, 4), SURVIVES, None, "VI-C"),
    Claim("m2_trips_internal_100ms", "Method 2 trips within 100 ms in the internal singular "
          "sags", _INTERNAL, (2,), TRIPS, (0.0, 0.1), "VI-C"),
    Claim("m13_trip_internal_1s", "Methods 1 and 3 trip 1-1.5 s after inception in the "
          "internal singular sags", _INTERNAL, (1, 3), TRIPS, (1.0, 1.5), "VI-C"),
    Claim("m0_manages_internal", "Method 0 manages the internal singular sags", _INTERNAL,
          (0,), RIDES, None, "VI-C"),
    Claim("m4_all_singular_and_dev", "Method 4 rides through every singular sag and both "
          "deviation sets", _AC + _INTERNAL + _DEV, (4,), RIDES, None, "VI-C, VI-D"),
)


def claim_table(rows: Iterable[Mapping], t_start: float) -> dict[str, dict]:
    """Judge every claim on the cells of one configuration.

    Parameters
    ----------
    rows : iterable of mapping
        One row per simulated cell with ``scenario``, ``method`` and the run's metrics.
    t_start : float
        Fault inception, s (the same for every cell of the comparison).

    Returns
    -------
    dict
        claim key -> ``{"holds": bool or None (a cell missing), "cells_holding": int,
        "cells": int, "failing": [ "scenario/method", ...]}``.
    """
    by_cell = {(str(r["scenario"]), int(r["method"])): r for r in rows
               if str(r["method"]).isdigit()}
    out = {}
    for c in CLAIMS:
        failing, n_ok, missing = [], 0, False
        for cell in c.cells:
            r = by_cell.get(cell)
            if r is None:
                missing = True
                continue
            if c.cell_holds(r, t_start):
                n_ok += 1
            else:
                failing.append(f"{cell[0]}/m{cell[1]}")
        out[c.key] = {"holds": None if missing else not failing, "cells_holding": n_ok,
                      "cells": len(c.cells), "failing": failing}
    return out


def classify(fraction: float, robust: float = 0.9, fails: float = 0.1) -> str:
    """Sort a claim by the fraction of configurations in which it holds.

    Parameters
    ----------
    fraction : float
        Fraction of the configurations in which the claim holds.
    robust, fails : float
        Thresholds (a priori: a claim that holds in 90 % of the plausible designs is robust,
        one that holds in fewer than 10 % does not hold in this model).

    Returns
    -------
    str
        ``"holds robustly"``, ``"holds only in a region"`` or ``"does not hold in this model"``.
    """
    if fraction >= robust:
        return "holds robustly"
    if fraction < fails:
        return "does not hold in this model"
    return "holds only in a region"

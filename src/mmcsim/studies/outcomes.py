"""The outcomes the paper reports (Section VI), cell by cell, and their comparison with runs.

The paper reports outcomes in words; they are encoded here once per cell, in the vocabulary of
:mod:`mmcsim.results.outcomes`, so that the reproduction can put the simulated outcome beside
each of them:

- ``"trips"``: the converter is disconnected during the fault (with a reported time window
  after fault inception where the paper gives one);
- ``"drifts"``: it survives with a sustained vertical energy drift at fault clearance;
- ``"survives"``: it survives and recovers.

The claims of :mod:`mmcsim.studies.claims` state the same text over sets of cells and stay a
table of their own: where the paper says only that a method manages a sag, a claim asserts
that it rides through while this table reads it as survives (the comparison's stronger
reading); ``tests/test_robustness.py`` checks that every cell here satisfies its claims.

Sources (paper text): Section VI-A ("only Method 0 leads to the disconnection", "short sustained
drift ... phase a ... Methods 1 and 3"), Section VI-C ("Method 0 result in eventual
disconnections of the converter (faults C to F), but it is able to marginally maintain the
system operating during a type G fault. However, this method results in undesired sustained
energy drifts"; "Methods 1 and 3, during faults E and G, specifically, sustained energy drifts
are observed for phase a, while the remaining phases present slow dynamics. Methods 2 and 4 have
faster dynamics"; "During internal singular voltage conditions, Methods 1 to 3 are unable to
regulate the converter, resulting in eventual protection trips (between 1 to 1.5 s after the
fault's occurrence for Methods 1 and 3 and within 100 ms for Method 2). On the other hand,
Methods 0 and 4 are capable of managing the energy drifts"), Section VI-D (Method 4 survives
both deviation sets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mmcsim.results.outcomes import DRIFTS, SURVIVES, TRIPS, run_outcome


@dataclass(frozen=True)
class PaperOutcome:
    """One reported outcome.

    Attributes
    ----------
    outcome : {"trips", "drifts", "survives"}
        The reported category.
    trip_window_s : tuple of float or None
        Reported trip time window after fault inception, (lo, hi) in s.
    note : str
        The paper's wording, shortened.
    """

    outcome: str
    trip_window_s: tuple[float, float] | None = None
    note: str = ""


def paper_outcome(scenario: str, method: int) -> PaperOutcome | None:
    """The paper's reported outcome for a scenario and method (None if it reports none).

    Parameters
    ----------
    scenario : str
        Built-in scenario name (``ac_C``, ..., ``internal_D_dev10``).
    method : int
        Reference method; the paper reports on 0-4 only (Method 5 is not in the paper: None).

    Returns
    -------
    PaperOutcome or None
    """
    if method not in (0, 1, 2, 3, 4):
        return None
    if scenario.startswith("ac_"):
        x = scenario[-1]
        if method == 0:
            if x == "G":
                return PaperOutcome(DRIFTS, None, "survives marginally, sustained drift")
            return PaperOutcome(TRIPS, None, "disconnected")
        if method in (1, 3):
            if x in "CEG":
                return PaperOutcome(DRIFTS, None, "sustained drift in phase a")
            return PaperOutcome(SURVIVES, None, "slow dynamics")
        return PaperOutcome(SURVIVES, None, "fast recovery")
    if scenario in ("internal_D_dev5", "internal_D_dev10"):
        if method == 4:
            return PaperOutcome(SURVIVES, None, "survives; 100 Hz in AC power, no 50 Hz on DC")
        return None
    if scenario.startswith("internal_"):
        if method in (0, 4):
            return PaperOutcome(SURVIVES, None, "manages the energy drifts")
        if method == 2:
            return PaperOutcome(TRIPS, (0.0, 0.1), "trips within 100 ms")
        return PaperOutcome(TRIPS, (1.0, 1.5), "trips 1-1.5 s after inception")
    return None


def agreement(metrics: dict, scenario: str, method: int, t_start: float) -> dict:
    """Compare a simulated run with the paper's reported outcome.

    Parameters
    ----------
    metrics : dict
        The run's metrics (:func:`mmcsim.studies.run_metrics`).
    scenario : str
        Built-in scenario name.
    method : int
        Reference method 0-4.
    t_start : float
        Fault inception of the run in s (trip delays are measured from it).

    Returns
    -------
    dict
        ``paper_outcome``, ``paper_note``, ``sim_outcome``, ``outcome_agrees`` (True/False/None
        when the paper reports nothing) and ``trip_time_agrees`` (None unless both trip and the
        paper gives a window).
    """
    ref = paper_outcome(scenario, method)
    sim = run_outcome(metrics)
    res = {"paper_outcome": "" if ref is None else ref.outcome,
           "paper_note": "" if ref is None else ref.note,
           "sim_outcome": sim, "outcome_agrees": None, "trip_time_agrees": None}
    if ref is None:
        return res
    res["outcome_agrees"] = sim == ref.outcome
    if ref.outcome == TRIPS and sim == TRIPS and ref.trip_window_s is not None:
        dt = metrics["trip_time_s"] - t_start
        lo, hi = ref.trip_window_s
        res["trip_time_agrees"] = bool(math.isfinite(dt) and lo <= dt <= hi)
    return res

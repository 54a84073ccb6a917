"""The outcome of a run: one vocabulary for the sweeps, the maps, the comparison and the claims.

A run has exactly one of these outcomes (:func:`run_outcome`, from its metrics):

- ``"survives"``: it completes and recovers (no sustained vertical energy drift at clearance);
- ``"drifts"``: it completes with a sustained vertical energy drift at clearance (the metric
  ``sustained_drift``, :func:`mmcsim.results.metrics.run_metrics`);
- ``"trips"``: the protection trips the converter;
- ``"blow-up"``: it stops on a numerical or physical bound (neither completed nor tripped);
- ``"error"``: it raised, so there is no result (a sweep row's ``error`` cell).

The same words stand in the sweep tables (``results.csv``, column ``outcome``), the maps, the
comparison of ``mmcsim reproduce`` (``sim_outcome``, and the paper's reported outcomes in
``paper_outcome``), the claims of the paper and ``mmcsim score``.
"""

from __future__ import annotations

from collections.abc import Mapping

SURVIVES = "survives"
DRIFTS = "drifts"
TRIPS = "trips"
BLOW_UP = "blow-up"
ERROR = "error"
#: Every outcome, in the order of the maps' colour codes.
OUTCOMES = (SURVIVES, DRIFTS, TRIPS, BLOW_UP, ERROR)
#: The outcomes of a run that rides through the fault (it does not trip and has a result).
RIDES_THROUGH = (SURVIVES, DRIFTS)


def run_outcome(metrics: Mapping) -> str:
    """The outcome of a run, in this order: an error, a trip, a blow-up, a drift, else survives.

    Parameters
    ----------
    metrics : mapping
        The run's metrics (:func:`mmcsim.results.metrics.run_metrics`: ``status``,
        ``tripped``, ``sustained_drift``) and, for a sweep row, ``error`` (the exception of a
        run that raised; empty otherwise).

    Returns
    -------
    str
        One of :data:`OUTCOMES`.
    """
    if metrics.get("error"):
        return ERROR
    if metrics.get("tripped"):
        return TRIPS
    if metrics.get("status") not in ("completed", "tripped"):
        return BLOW_UP
    if metrics.get("sustained_drift"):
        return DRIFTS
    return SURVIVES

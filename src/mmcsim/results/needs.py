"""Which recorded signals each command needs, so a trimmed result file says what it lacks.

``[output] signals`` (or ``mmcsim run --signals``) keeps only some signals in ``result.nc``.
The signals in :data:`METRIC_SIGNALS` are always kept as well (a few columns), so the metric
table (``mmcsim export --metrics``, ``Result.metrics()``) works on every saved result. A figure
needs more; :func:`check_signals` names what a file lacks for a figure and what to add,
before anything is drawn.

:func:`mmcsim.sim.signals.check_signal_names` checks ``--signals`` and ``[output] signals``
against the signal table before the simulation.
"""

from __future__ import annotations

from collections.abc import Iterable

#: Signals the metrics read (the filtered energies and the controller's cumulated times).
METRIC_SIGNALS = ("E_ul_f", "E_ab_f", "E_ac_f", "U0_saturated_time", "refcalc_limited_time")

#: The controller's cumulated times at the U_diff^0DC bound and at the current limit, and the
#: signals the metrics count them on in results that lack them (older results).
CUMULATED_TIMES = ("U0_saturated_time", "refcalc_limited_time")
COUNTED_ON = ("U0dc", "U0dc_max", "refcalc_limited")
#: What :func:`mmcsim.results.metrics.run_metrics` reads: the filtered energies, and the
#: cumulated times or the signals they are counted on (a choice of two groups).
METRIC_NEEDS = ("E_ul_f", "E_ab_f", "E_ac_f", (CUMULATED_TIMES, COUNTED_ON))

_ENERGIES = (("E_ul_f", "E_ul"), ("E_ab_f", "E_ab"), ("E_ac_f", "E_ac"))
#: Signals each figure needs; a tuple is a choice (the first one preferred).
PLOT_SIGNALS: dict[str, tuple] = {
    "summary": ("u_g", "i_s", "i_arm", *_ENERGIES, "U0dc", "v_max", "v_min", "v_mean"),
    "energies": _ENERGIES,
    "vertical": (("E_ul_f", "E_ul"),),
    "horizontal": (("E_ab_f", "E_ab"), ("E_ac_f", "E_ac")),
    "udiff0": ("U0dc",),
    "grid_voltage": ("u_g",),
    "grid_current": ("i_s",),
    "arm_currents": ("i_arm",),
    "arm_voltages": ("u_arm",),
    "spread": ("v_max", "v_min", "v_mean"),
    "compare": _ENERGIES,
}


def kept_signals(signals: Iterable[str]) -> tuple[str, ...]:
    """The signals to keep for ``[output] signals``: the chosen ones plus :data:`METRIC_SIGNALS`.

    Parameters
    ----------
    signals : iterable of str
        The chosen signal names.

    Returns
    -------
    tuple of str
        In the given order, then the metric signals not chosen.
    """
    chosen = list(dict.fromkeys(signals))
    return (*chosen, *[s for s in METRIC_SIGNALS if s not in chosen])


def missing_for(available: Iterable[str], kind: str) -> list[str]:
    """Signals a figure (or ``"metrics"``) needs that are not available.

    Parameters
    ----------
    available : iterable of str
        The result's signals.
    kind : str
        A key of :data:`PLOT_SIGNALS` or ``"metrics"``.

    Returns
    -------
    list of str
        The missing names (for a choice, those of the preferred alternative; an alternative
        is one name or a group of names that are all needed).
    """
    have = set(available)
    need = PLOT_SIGNALS.get(kind, ()) if kind != "metrics" else METRIC_NEEDS
    out = []
    for item in need:
        alts = item if isinstance(item, tuple) else (item,)
        groups = [a if isinstance(a, tuple) else (a,) for a in alts]
        if not any(all(g in have for g in group) for group in groups):
            out += [g for g in groups[0] if g not in have]
    return out


def check_signals(available: Iterable[str], kind: str, source: str) -> None:
    """Refuse to draw a figure (or compute metrics) from a result that lacks its signals.

    Parameters
    ----------
    available : iterable of str
        The result's signals.
    kind : str
        A plot kind or ``"metrics"``.
    source : str
        The result file, for the message.

    Raises
    ------
    ValueError
        ``<file>: cannot draw 'summary': the result lacks ['v_max', ...] (it was saved with
        [output] signals); add them to [output] signals, or leave it out to keep every
        signal``.
    """
    miss = missing_for(available, kind)
    if miss:
        what = "compute the metrics" if kind == "metrics" else f"draw {kind!r}"
        raise ValueError(f"{source}: cannot {what}: the result lacks {miss} (it was saved "
                         "with [output] signals or --signals); add them there, or leave it "
                         "out to keep every signal")

"""The names of the files ``mmcsim run``, ``plot`` and ``export`` write: the one place for them.

``mmcsim run`` writes :data:`RUN_FILES` into its folder; ``mmcsim plot`` writes a figure
``<kind>.<format>`` per result and kind (:func:`figure_name`) and the compare pair
``compare_vertical.<format>``, ``compare_horizontal.<format>``; ``mmcsim export`` writes
:data:`SIGNALS_CSV`, a COMTRADE record named after the scenario, or :data:`METRICS_TABLE`.
Into a folder shared by several results each of these names is prefixed with the result's
label and ``_`` (:func:`prefixed`). ``mmcsim run --force`` removes exactly the files these
names describe (:func:`is_output`).
"""

from __future__ import annotations

from collections.abc import Iterable

#: The result (netCDF) of ``mmcsim run``.
RESULT = "result.nc"
#: The resolved configuration, as a scenario file and as JSON.
CONFIG_TOML = "config.toml"
CONFIG_JSON = "config.json"
#: The metrics of the run, one row.
METRICS = "metrics.csv"
#: The figures ``mmcsim plot`` writes in one of these formats (``--format``).
FIGURE_FORMATS = ("png", "pdf", "svg")
#: The quantities of the compare figure pair (``mmcsim plot --kind compare``).
COMPARE_QUANTITIES = ("vertical", "horizontal")
#: The signals of ``mmcsim export --format csv``.
SIGNALS_CSV = "signals.csv"
#: The metric table of ``mmcsim export --metrics``.
METRICS_TABLE = "metrics_table.csv"
#: The file types of a COMTRADE record (``mmcsim export --format comtrade``).
COMTRADE_SUFFIXES = (".cfg", ".dat", ".hdr")


def figure_name(kind: str, fmt: str = "png") -> str:
    """The file name of one figure: ``<kind>.<format>``.

    Parameters
    ----------
    kind : str
        The plot kind (``summary``, ``energies``, ...).
    fmt : str
        One of :data:`FIGURE_FORMATS`.

    Returns
    -------
    str
    """
    return f"{kind}.{fmt}"


def compare_name(quantity: str, fmt: str = "png") -> str:
    """The file name of one figure of the compare pair: ``compare_<quantity>.<format>``.

    Parameters
    ----------
    quantity : str
        One of :data:`COMPARE_QUANTITIES`.
    fmt : str
        One of :data:`FIGURE_FORMATS`.

    Returns
    -------
    str
    """
    return figure_name(f"compare_{quantity}", fmt)


def prefixed(label: str | None, name: str) -> str:
    """``<label>_<name>`` for a folder shared by several results, ``name`` without a label.

    Parameters
    ----------
    label : str or None
        The result's label (a safe file-name component), or None.
    name : str
        The file name (or COMTRADE stem).

    Returns
    -------
    str
    """
    return f"{label}_{name}" if label else name


#: The figure ``mmcsim run`` draws.
SUMMARY_FIGURE = figure_name("summary", "png")
#: Files ``mmcsim run`` writes into its folder.
RUN_FILES = (RESULT, CONFIG_TOML, CONFIG_JSON, METRICS, SUMMARY_FIGURE)


def is_output(name: str, siblings: Iterable[str], plot_kinds: Iterable[str]) -> bool:
    """Whether a file name in a folder is one ``mmcsim run``, ``plot`` or ``export`` writes.

    Parameters
    ----------
    name : str
        The file name.
    siblings : iterable of str
        The names of the other files in the folder (a COMTRADE file counts when the other
        file of its ``.cfg``/``.dat`` pair is there too).
    plot_kinds : iterable of str
        The plot kinds of ``mmcsim plot`` (:data:`mmcsim.results.PLOT_KINDS`).

    Returns
    -------
    bool
    """
    if name in RUN_FILES or name in (SIGNALS_CSV, METRICS_TABLE) or name.endswith(
            "_" + SIGNALS_CSV):
        return True
    stem, dot, ext = name.rpartition(".")
    if not dot:
        return False
    if ext in FIGURE_FORMATS:
        stems = {*plot_kinds, *(f"compare_{q}" for q in COMPARE_QUANTITIES)}
        return stem in stems or any(stem.endswith("_" + k) for k in stems)
    if "." + ext in COMTRADE_SUFFIXES:
        pair = {stem + s for s in COMTRADE_SUFFIXES[:2]} - {name}
        return bool(pair & set(siblings))
    return False

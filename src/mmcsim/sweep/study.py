"""Study files: the axes of a parameter sweep, the base scenario and the metrics to keep.

A study is a Cartesian grid over *axes*. An axis is either a scenario parameter written as a
dotted key (``"fault.V"``, ``"op.P"``, ``"control.method"``, ``"params.arm_z_dev"``, ...) or
one of the derived axes of the sequence-phasor sags:

- ``neg_ratio``: ``|U-| / |U+|`` of the grid voltage during the fault;
- ``neg_angle_deg``: angle of ``U-`` relative to ``U+`` in degrees;
- ``pos_mag``: ``|U+|`` in pu (its angle is kept);
- ``frt_current``: the prescribed positive-sequence grid current ``I_s+`` during the fault, in pu
  of the PLL frame (a number is an active current, ``[re, im]`` a complex one, ``"none"`` the
  normal P/Q references).

Any derived axis turns the fault into ``FaultSpec(kind="sequence", ...)``: the sequence phasors
of the base fault (whatever its kind) are taken from the fault library and then modified.

The grid point order is the axis order of the file (first axis slowest). Every grid point is
resolved into a complete scenario whose plain dictionary (``Scenario.to_dict()``) is hashed into
the stable *run id*; the id does not depend on the grid position, so a resumed or re-ordered
study finds its finished runs again. See ``docs/sweeps.md`` for the file format.
"""

from __future__ import annotations

import cmath
import functools
import hashlib
import itertools
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mmcsim._text import shown, shown_names
from mmcsim.plant.params import TABLE_III
from mmcsim.results.metrics import METRIC_COLUMNS
from mmcsim.studies.scenario import _SECTIONS, Scenario, scenario_from_dict

#: Derived (non-dotted) axes of the sequence-phasor sags.
#: Prefix of an override-set axis (:attr:`Study.sets`).
SET_PREFIX = "set."
DERIVED_AXES = ("neg_ratio", "neg_angle_deg", "pos_mag", "frt_current")

#: Metrics kept when a study does not name any.
DEFAULT_METRICS = (
    "status", "tripped", "trip_time_s", "trip_cause", "peak_E_ul_rel", "peak_E_ab_rel",
    "peak_E_ac_rel", "drift_at_clear_rel", "sustained_drift", "U0_saturated_s",
    "recovery_time_s",
)

#: Columns always present in a sweep table, before the axis and metric columns.
ID_COLUMNS = ("index", "run_id")
#: Columns always present after the metrics.
OUTCOME_COLUMNS = ("outcome", "trip_delay_s", "error")

_RANGE_KEYS = {"start", "stop", "num", "step", "endpoint", "scale"}
_STUDY_KEYS = {"name", "description", "base", "metrics", "save_netcdf", "axes", "paper"}
_PAPER_KEYS = {"scenario", "method", "model", "timing", "rec_dt"}


def _round(x: float) -> float:
    """Round to 12 significant digits (clean range values, stable hashes); -0.0 -> 0.0."""
    if not math.isfinite(x):
        return x
    return float(f"{x:.12g}") + 0.0


def _range_count(key: str, spec: dict) -> int:
    """Number of values of a range, checked, without building it."""
    bad = sorted(set(spec) - _RANGE_KEYS)
    if bad:
        raise ValueError(f"axis {shown(key)}: unknown range key(s) {shown_names(bad)}: allowed are "
                         f"{sorted(_RANGE_KEYS)}")
    if "start" not in spec or "stop" not in spec:
        raise ValueError(f"axis {shown(key)}: a range needs 'start' and 'stop'")
    start, stop = spec["start"], spec["stop"]
    for name, v in (("start", start), ("stop", stop)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"axis {shown(key)}: range {name} = {shown(v)} must be a finite "
                             "number")
    if ("num" in spec) == ("step" in spec):
        raise ValueError(f"axis {shown(key)}: a range needs exactly one of 'num' or 'step'")
    if "endpoint" in spec and not isinstance(spec["endpoint"], bool):
        raise ValueError(f"axis {shown(key)}: endpoint = {shown(spec['endpoint'])} must be a "
                         "boolean: true or false")
    if "step" in spec:
        step = spec["step"]
        if isinstance(step, bool) or not isinstance(step, (int, float)) or step == 0 or not \
                math.isfinite(step) or (stop - start) / step < 0:
            raise ValueError(f"axis {shown(key)}: step = {shown(step)} must be finite, non-zero "
                             "and go from start towards stop")
        q = (stop - start) / step + 1e-9
        if not math.isfinite(q) or q > 1e15:
            raise ValueError(f"axis {shown(key)}: step = {shown(step)} gives too many values")
        return int(math.floor(q)) + 1
    num = spec["num"]
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise ValueError(f"axis {shown(key)}: num = {shown(num)} must be an integer >= 1")
    return num


def expand_range(key: str, spec: dict) -> list:
    """Expand a range ``{start, stop, num}`` or ``{start, stop, step}`` into a list.

    Parameters
    ----------
    key : str
        Axis name (for error messages).
    spec : dict
        ``start`` and ``stop`` (inclusive), and either ``num`` (with optional ``endpoint``,
        default true, and ``scale`` = ``"lin"`` or ``"log"``) or ``step`` (integers stay
        integers).

    Returns
    -------
    list
        The axis values, rounded to 12 significant digits.
    """
    count = _range_count(key, spec)
    start, stop = spec["start"], spec["stop"]
    if "step" in spec:
        step = spec["step"]
        n = count
        vals = [start + i * step for i in range(n)]
        if all(isinstance(v, int) for v in (start, stop, step)):
            return [int(v) for v in vals]
        return [_round(v) for v in vals]
    num = count
    endpoint = spec.get("endpoint", True)
    scale = spec.get("scale", "lin")
    if scale == "lin":
        vals = np.linspace(start, stop, num, endpoint=endpoint)
    elif scale == "log":
        if start <= 0 or stop <= 0:
            raise ValueError(f"axis {shown(key)}: a log range needs start, stop > 0")
        vals = np.geomspace(start, stop, num, endpoint=endpoint)
    else:
        raise ValueError(f"axis {shown(key)}: scale = {shown(scale)} must be 'lin' or 'log'")
    return [_round(float(v)) for v in vals]


def _flatten_axes(axes: dict) -> dict[str, Any]:
    """Accept both ``"fault.V" = [...]`` and ``[axes.fault] V = [...]`` (TOML dotted keys)."""
    out: dict[str, Any] = {}
    for key, val in axes.items():
        if key in _SECTIONS and isinstance(val, dict) and not (set(val) <= _RANGE_KEYS):
            for sub, v in val.items():
                out[f"{key}.{sub}"] = v
        else:
            out[key] = val
    return out


def _check_axis_key(key: str) -> None:
    if key in DERIVED_AXES:
        return
    sec, _, name = key.partition(".")
    if not name or sec not in _SECTIONS:
        raise ValueError(f"unknown axis {shown(key)}: an axis is a dotted scenario key "
                         f"'<section>.<field>' with section in {sorted(_SECTIONS)}, or one of "
                         f"{list(DERIVED_AXES)}")
    fields_ = _SECTIONS[sec].__dataclass_fields__
    if name not in fields_:
        raise ValueError(f"unknown axis {shown(key)}: section [{sec}] has no field {shown(name)}; "
                         f"allowed are {sorted(fields_)}")


def _not_finite(v: Any) -> bool:
    """A float NaN or infinity, also inside a list value (``[nan, 0.0]``; any depth)."""
    stack = [v]
    while stack:
        x = stack.pop()
        if isinstance(x, (list, tuple)):
            stack.extend(x)
        elif isinstance(x, float) and not math.isfinite(x):
            return True
    return False


def _complex(key: str, v: Any) -> complex:
    z = None
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        z = complex(float(v[0]), float(v[1]))
    elif isinstance(v, (int, float)) and not isinstance(v, bool):
        z = complex(float(v))
    if z is None or not (math.isfinite(z.real) and math.isfinite(z.imag)):
        raise ValueError(f"axis {shown(key)}: value {shown(v)} must be a finite number or "
                         "[re, im]")
    return z


def changed_overrides(ov: dict, base: dict) -> dict:
    """The part of a point's overrides that differs from its study's base.

    ``scenario_from_dict(changed_overrides(ov, base), norm)`` is the scenario of
    ``scenario_from_dict(ov, study.base)`` and raises the same errors, with only the fields
    the point changes parsed and checked (``base = study.base.to_dict()``, ``norm`` the base
    with its fields in parsed form, :func:`normalised_base`; :func:`parse_changed`). A field
    counts as unchanged only if its value's ``repr`` is the base's (exact: ``-0.0`` against
    ``0.0``, ``1`` against ``1.0`` count as changed). The two rules of
    :func:`~mmcsim.studies.scenario.scenario_from_dict` that depend on which keys are given
    see the same keys: a changed ``fault.kind`` keeps the whole ``fault`` table, and a changed
    ``control.T_s`` keeps ``sim.T_s``.

    Parameters
    ----------
    ov : dict
        Overrides in ``scenario_from_dict`` format (as :meth:`Study.overrides` gives).
    base : dict
        The base scenario's ``to_dict()``.

    Returns
    -------
    dict
    """
    out: dict[str, Any] = {}
    for key, over in ov.items():
        ref = base.get(key) if key in _SECTIONS else None
        if not isinstance(over, dict) or not isinstance(ref, dict):
            out[key] = over
            continue
        changed = {k: v for k, v in over.items()
                   if k not in ref or not (v is ref[k] or repr(v) == repr(ref[k]))}
        if changed:  # an unchanged table is left out (the base's own, already checked)
            out[key] = changed
    flt, ctl, sim = out.get("fault"), out.get("control"), ov.get("sim")
    if isinstance(flt, dict) and "kind" in flt:
        out["fault"] = ov["fault"]
    if isinstance(ctl, dict) and "T_s" in ctl and isinstance(sim, dict) and "T_s" in sim:
        out["sim"] = {**out.get("sim", {}), "T_s": sim["T_s"]}
    return out


def normalised_base(scenario: Scenario, plain: dict) -> Scenario | None:
    """``scenario`` with every field given as parsing its dictionary gives it, or None.

    A base built in Python (``Scenario.with_``, a dataclass constructor) may hold values in
    another form than :func:`~mmcsim.studies.scenario.scenario_from_dict` gives (a float for a
    complex field, a list for a tuple); the fields a point leaves unchanged are taken from
    this one. None if the base's own dictionary does not parse (then every point is parsed in
    full and raises the base's error, as :func:`parse_changed` does).

    Parameters
    ----------
    scenario : Scenario
        The study's base.
    plain : dict
        ``scenario.to_dict()``.

    Returns
    -------
    Scenario or None
    """
    try:
        return scenario_from_dict(plain, scenario)
    except (ValueError, TypeError):
        return None


def parse_changed(ov: dict, plain: dict, norm: Scenario | None, base: Scenario) -> Scenario:
    """``scenario_from_dict(ov, base)``, parsing only what ``ov`` changes.

    Parameters
    ----------
    ov : dict
        A point's overrides.
    plain, norm, base : dict, Scenario or None, Scenario
        ``base.to_dict()``, :func:`normalised_base` of it, and the base itself.

    Returns
    -------
    Scenario
    """
    if norm is None:
        return scenario_from_dict(ov, base)
    return scenario_from_dict(changed_overrides(ov, plain), norm)


@functools.lru_cache(maxsize=1)
def _default_base() -> tuple:
    """The default scenario's dictionary, normalised form and itself (built once)."""
    sc = Scenario()
    plain = sc.to_dict()
    return plain, normalised_base(sc, plain), sc


@dataclass(frozen=True)
class GridPoint:
    """One point of a study grid.

    Attributes
    ----------
    index : int
        Position in the grid (axis order, first axis slowest).
    values : dict
        Axis name -> value at this point.
    scenario : dict or None
        The resolved scenario (``Scenario.to_dict()``), or None if it did not validate.
    overrides : dict
        The scenario overrides of this point (always available, used when ``scenario`` is
        None so the worker reports the validation error).
    error : str
        The validation error ("" if the scenario is valid).
    run_id : str
        Stable hash of ``scenario`` without its name and description (or of ``overrides``
        for an invalid point).
    resolved : Scenario or None
        The scenario object ``scenario`` is the dictionary of (None if it did not validate),
        handed to the worker so that it need not parse the dictionary again.
    """

    index: int
    values: dict
    scenario: dict | None
    overrides: dict
    error: str
    run_id: str
    resolved: Scenario | None = field(default=None, compare=False, repr=False)


def run_id_of(d: dict) -> str:
    """Stable run id: 16 hex digits of the SHA-256 of the canonical JSON of ``d``.

    Floats are rounded to 12 significant digits and ``-0.0`` is folded into ``0.0``, so ids do
    not change with the last-bit noise of a range computation.

    Parameters
    ----------
    d : dict
        A resolved scenario (or overrides).

    Returns
    -------
    str
    """

    def canon(x):
        if isinstance(x, float):
            return _round(x)
        if isinstance(x, dict):
            return {str(k): canon(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [canon(v) for v in x]
        if isinstance(x, complex):
            return [_round(x.real), _round(x.imag)]
        return x

    s = json.dumps(canon(d), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(s.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Study:
    """A parameter sweep: base scenario, axes and metrics.

    Parameters
    ----------
    name : str
        Study name (also the scenario name of every run).
    axes : dict
        Axis name -> list of values, in grid order (first axis slowest).
    base : Scenario
        The scenario the axis values apply to.
    metrics : tuple of str
        Columns of :data:`mmcsim.results.metrics.METRIC_COLUMNS` to keep.
    description : str
        One line.
    save_netcdf : bool
        Write every run's dataset to ``runs/<run_id>.nc``.
    sets : dict, optional
        Override sets: for an axis named ``set.<name>``, label -> scenario overrides
        (sections ``params``, ``op``, ``control``, ``sim``, ``fault``, each a dict, and
        ``name``/``description``). The axis lists labels; the table shows the label and the
        run applies its overrides (in axis order: a later axis overrides an earlier one's
        field of the same name; give each set only the fields it changes). Used
        for designs that are not a product of single fields, e.g. the robustness study
        (:mod:`mmcsim.sweep.robustness`): a set of paper cells times a set of controller
        configurations.
    """

    name: str
    axes: dict
    base: Scenario = field(default_factory=Scenario)
    metrics: tuple = DEFAULT_METRICS
    description: str = ""
    save_netcdf: bool = False
    sets: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.axes:
            raise ValueError("a study needs at least one axis")
        for key, vals in self.axes.items():
            if key.startswith(SET_PREFIX):
                table = self.sets.get(key)
                if not isinstance(table, dict):
                    raise ValueError(f"axis {shown(key)}: an override-set axis needs "
                                     f"sets[{shown(key)}], a mapping label -> overrides")
                missing = [v for v in vals if v not in table]
                if missing:
                    raise ValueError(f"axis {shown(key)}: labels {shown_names(missing)} have no "
                                     "overrides in "
                                     "sets")
                continue
            _check_axis_key(key)
            if not isinstance(vals, (list, tuple)) or len(vals) == 0:
                raise ValueError(f"axis {shown(key)}: values must be a non-empty list, got "
                                 f"{shown(vals)}")
            for v in vals:
                if _not_finite(v):
                    raise ValueError(f"axis {shown(key)}: value {shown(v)} is not allowed: axis "
                                     "values must be finite numbers (a NaN or an infinity is no "
                                     "grid point, and results.csv writes NaN as an empty cell)")
        bad = [m for m in self.metrics if m not in METRIC_COLUMNS]
        if bad:
            raise ValueError(f"unknown metric(s) {shown_names(bad)}: allowed are "
                             f"{list(METRIC_COLUMNS)}")

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of values per axis."""
        return tuple(len(v) for v in self.axes.values())

    @property
    def size(self) -> int:
        """Number of grid points."""
        return int(np.prod(self.shape))

    @property
    def columns(self) -> tuple[str, ...]:
        """Columns of the sweep table."""
        return (*ID_COLUMNS, *self.axes, *self.metrics, *OUTCOME_COLUMNS)

    def overrides(self, values: dict) -> dict:
        """Scenario overrides (``scenario_from_dict`` format) of one grid point.

        Parameters
        ----------
        values : dict
            Axis name -> value at the point.

        Returns
        -------
        dict
        """
        return self._overrides(values, self.base.to_dict())

    def _overrides(self, values: dict, base: dict) -> dict:
        d: dict[str, Any] = {sec: dict(base[sec]) for sec in _SECTIONS}
        d["name"] = self.name
        d["description"] = self.description or base["description"]
        for key, v in values.items():
            if key in DERIVED_AXES:
                continue
            if key.startswith(SET_PREFIX):
                for sec, ov in self.sets[key][v].items():
                    if sec in ("name", "description"):
                        d[sec] = ov
                    else:
                        d[sec].update(ov)
                continue
            sec, _, name = key.partition(".")
            if key == "params.arm_z_dev" and isinstance(v, str):
                if v == "none":
                    v = [0.0] * 6
                elif v in TABLE_III:
                    v = list(TABLE_III[v])
                else:
                    raise ValueError(f"axis {shown(key)}: value {shown(v)} must be 'none', one of "
                                     f"{sorted(TABLE_III)} or 6 numbers")
            d[sec][name] = v
        if any(k in DERIVED_AXES for k in values):
            self._derived(d, values)
        return d

    @staticmethod
    def _derived(d: dict, values: dict) -> None:
        fault = parse_changed({sec: d[sec] for sec in _SECTIONS}, *_default_base()).fault
        sag = fault.sag()
        up, un, u0 = sag.sequence_pu() if sag is not None else (1 + 0j, 0j, 0j)
        i_s = fault.i_s_pos if fault.kind == "sequence" else (
            sag.frt_current_pu() if sag is not None else None)
        ratio = values.get("neg_ratio", abs(un) / abs(up) if abs(up) > 0 else 0.0)
        mag = values.get("pos_mag", abs(up))
        if isinstance(mag, bool) or not isinstance(mag, (int, float)) or not (
                math.isfinite(mag) and mag > 0):
            raise ValueError(f"axis 'pos_mag': value {shown(mag)} must be a finite number > 0")
        up = cmath.rect(float(mag), cmath.phase(up) if abs(up) > 0 else 0.0)
        if isinstance(ratio, bool) or not isinstance(ratio, (int, float)) or not (
                math.isfinite(ratio) and ratio >= 0):
            raise ValueError(f"axis 'neg_ratio': value {shown(ratio)} must be a finite number >= "
                             "0")
        if "neg_angle_deg" in values:
            ang = values["neg_angle_deg"]
            if isinstance(ang, bool) or not isinstance(ang, (int, float)) or not math.isfinite(
                    ang):
                raise ValueError(f"axis 'neg_angle_deg': value {shown(ang)} must be a finite "
                                 "number")
            rel = math.radians(ang)
        else:
            rel = cmath.phase(un) - cmath.phase(up) if abs(un) > 0 else 0.0
        un = cmath.rect(float(ratio) * abs(up), cmath.phase(up) + rel)
        if "frt_current" in values:
            v = values["frt_current"]
            i_s = None if (isinstance(v, str) and v.lower() == "none") else _complex(
                "frt_current", v)

        def c(z: complex) -> list[float]:
            tiny = 1e-12 * abs(z)  # fold the rounding residue of phase rotations into 0
            return [_round(z.real) if abs(z.real) > tiny else 0.0,
                    _round(z.imag) if abs(z.imag) > tiny else 0.0]

        f = {k: v for k, v in d["fault"].items() if k in ("t_start", "t_clear", "phase")}
        f.update(kind="sequence", u_pos=c(up), u_neg=c(un), u_zero=c(u0))
        if i_s is not None:
            f["i_s_pos"] = c(i_s)
        d["fault"] = f

    def points(self) -> list[GridPoint]:
        """All grid points, resolved and hashed, in grid order."""
        return list(self.iter_points())

    def iter_points(self) -> Iterator[GridPoint]:
        """Yield the grid points one by one (resolved and hashed), in grid order.

        Yields
        ------
        GridPoint
        """
        keys = list(self.axes)
        base = self.base.to_dict()
        norm = normalised_base(self.base, base)
        for i, combo in enumerate(itertools.product(*self.axes.values())):
            values = dict(zip(keys, combo, strict=True))
            try:
                ov = self._overrides(values, base)
            except (ValueError, TypeError) as exc:
                ov = {"name": self.name, "axes": values}
                yield GridPoint(i, values, None, ov, f"{type(exc).__name__}: {exc}",
                                run_id_of(ov))
                continue
            try:
                obj = parse_changed(ov, base, norm, self.base)
                sc = obj.to_dict()
            except (ValueError, TypeError) as exc:
                yield GridPoint(i, values, None, ov, f"{type(exc).__name__}: {exc}",
                                run_id_of(ov))
                continue
            physics = {k: v for k, v in sc.items() if k not in ("name", "description")}
            yield GridPoint(i, values, sc, ov, "", run_id_of(physics), obj)

    def to_dict(self) -> dict:
        """Plain description (written as ``study.json`` next to the table)."""
        out = {"name": self.name, "description": self.description, "axes": self.axes,
               "metrics": list(self.metrics), "save_netcdf": self.save_netcdf,
               "base": self.base.to_dict()}
        if self.sets:
            out["sets"] = self.sets
        return out


def _base_scenario(paper: dict | None, base: dict | None) -> Scenario:
    sc = Scenario()
    if paper is not None:
        from mmcsim.studies.paper import paper_scenario

        bad = sorted(set(paper) - _PAPER_KEYS)
        if bad:
            raise ValueError(f"unknown key(s) {shown_names(bad)} in [study.paper]: allowed are "
                             f"{sorted(_PAPER_KEYS)}")
        kw = dict(paper)
        name = kw.pop("scenario", "rated")
        kw.setdefault("model", "averaged")
        sc = paper_scenario(name, **kw)
    if base:
        sc = scenario_from_dict(base, sc)
    return sc


def _axis_count(key: str, val: Any) -> int:
    if isinstance(val, dict):
        return _range_count(key, val)
    return len(val) if isinstance(val, list) else 1


def study_from_dict(d: dict, allow_large: bool = False,
                    limits: dict | None = None) -> Study:
    """Build a study from the parsed TOML (see ``docs/sweeps.md``).

    Parameters
    ----------
    d : dict
        Top-level tables ``[study]`` (name, description, metrics, save_netcdf, optional
        ``[study.paper]`` naming a paper scenario as the starting point), ``[base]`` (scenario
        overrides, sections ``params``/``op``/``control``/``sim``/``fault``) and ``[axes]``.
    allow_large : bool
        Lift the limit on the number of grid points (:data:`mmcsim.studies.budget.LIMITS`),
        which is checked from the axis lengths before any axis is expanded.
    limits : dict, optional
        Overrides of :data:`mmcsim.studies.budget.LIMITS`.

    Returns
    -------
    Study

    Raises
    ------
    ValueError
        Unknown tables or keys (named), bad ranges, unknown axes or metrics, values of the
        wrong type, too many grid points (:class:`mmcsim.studies.budget.BudgetError`).
    """
    from mmcsim.io.paths import check_name
    from mmcsim.studies.budget import check, estimate_sweep

    allowed = {"study", "base", "axes"}
    bad = sorted(set(d) - allowed)
    if bad:
        raise ValueError(f"unknown table(s) {shown_names(bad)} in study file: allowed are "
                         f"{sorted(allowed)}")
    st = d.get("study", {})
    if not isinstance(st, dict):
        raise ValueError(f"parameter 'study' = {shown(st)} is not allowed: must be a table [study]")
    st = dict(st)
    bad = sorted(set(st) - _STUDY_KEYS)
    if bad:
        raise ValueError(f"unknown key(s) {shown_names(bad)} in [study]: allowed are "
                         f"{sorted(_STUDY_KEYS)}")
    name = check_name(st.get("name", "sweep"), "study.name")
    description = st.get("description", "")
    if not isinstance(description, str):
        raise ValueError(f"parameter 'study.description' = {shown(description)} is not allowed: "
                         "must be a string")
    save_netcdf = st.get("save_netcdf", False)
    if not isinstance(save_netcdf, bool):
        raise ValueError(f"parameter 'study.save_netcdf' = {shown(save_netcdf)} is not allowed: "
                         "must be a boolean: true or false")
    metrics = st.get("metrics", DEFAULT_METRICS)
    if isinstance(metrics, list) and all(isinstance(m, str) for m in metrics):
        metrics = tuple(metrics)
    elif not isinstance(metrics, tuple):
        raise ValueError(f"parameter 'study.metrics' = {shown(metrics)} is not allowed: must be a "
                         "list of metric names")
    axes_in = d.get("axes", st.get("axes"))
    if not isinstance(axes_in, dict) or not axes_in:
        raise ValueError("a study file needs an [axes] table with at least one axis")
    flat = _flatten_axes(axes_in)
    n_points = 1
    for key, val in flat.items():
        _check_axis_key(key)
        n_points *= _axis_count(key, val)
    check(estimate_sweep(n_points), limits, allow_large, "pass --allow-large")
    axes: dict[str, list] = {}
    for key, val in flat.items():
        if isinstance(val, dict):
            axes[key] = expand_range(key, val)
        elif isinstance(val, list):
            axes[key] = [_round(v) if isinstance(v, float) else v for v in val]
        else:
            axes[key] = [val]
    paper = st.get("paper")
    if paper is not None and not isinstance(paper, dict):
        raise ValueError(f"parameter 'study.paper' = {shown(paper)} is not allowed: must be a "
                         "table")
    base_in = d.get("base", st.get("base"))
    if base_in is not None and not isinstance(base_in, dict):
        raise ValueError(f"parameter 'base' = {shown(base_in)} is not allowed: must be a table")
    base = _base_scenario(paper, base_in)
    return Study(name=name, axes=axes, base=base, metrics=metrics, description=description,
                 save_netcdf=save_netcdf)


def load_study(path: str | Path, allow_large: bool = False) -> Study:
    """Read a TOML study file.

    Parameters
    ----------
    path : str or Path
        The study file.
    allow_large : bool
        Lift the limit on the number of grid points (see :func:`study_from_dict`).

    Returns
    -------
    Study

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    ValueError
        Invalid TOML or contents, naming the file.
    """
    from mmcsim.config import read_toml

    d = read_toml(path, "study file")
    try:
        return study_from_dict(d, allow_large=allow_large)
    except ValueError as exc:
        raise type(exc)(f"{path}: {exc}") from None


#: Built-in map studies (``mmcsim map --preset NAME``): resolution -> (grid sizes). The
#: ``sequence`` ratios are ``num`` values 0-1.5 plus each method's exactly singular ratio
#: (:func:`preset_ratios`).
PRESETS = {
    # "dense": the 10,000-run map of docs/benchmarks.md (6 methods x 48 ratios x 36 angles)
    "sequence": {"coarse": (7, 12), "fine": (31, 36), "dense": (45, 36)},
    "bollen": {"coarse": (6,), "fine": (21,)},
}


#: ``|U+|`` of the ``sequence`` preset (pu).
PRESET_POS_MAG = 0.5


def preset_ratios(num: int, base: Scenario, u_pos: float = PRESET_POS_MAG,
                  stop: float = 1.5) -> list[float]:
    """``neg_ratio`` values of the ``sequence`` preset: a linear grid plus the singular rings.

    The linear grid ``0 .. stop`` (``num`` values) is completed with the ratios at which each
    method's matrix is exactly singular in the preset's plane
    (:func:`mmcsim.refcalc.conditioning.singular_ratios`: 1 for Methods 0/1, 1.126 for
    Methods 2/3, 1.083 for Method 4 with the preset's ``|U+|`` and FRT current), so that the
    map samples every ring instead of straddling it.

    Parameters
    ----------
    num : int
        Values of the linear grid.
    base : Scenario
        The preset's base scenario with its prescribed FRT current (``fault.i_s_pos``): gives
        the impedances, the current limit and the current.
    u_pos : float
        ``|U+|`` (pu).
    stop : float
        Largest ratio.

    Returns
    -------
    list of float
        Sorted, distinct, rounded to 12 significant digits.
    """
    from mmcsim.refcalc.conditioning import controller_current, singular_ratios

    i_s = complex(controller_current(np.array([u_pos]), base.op.P, base.op.Q,
                                     base.control.i_lim, base.fault.i_s_pos)[0])
    sing = singular_ratios(u_pos, i_s, base.params.z_s_pu, base.params.z_arm_pu, r_max=stop)
    vals = {_round(float(v)) for v in np.linspace(0.0, stop, num)}
    vals |= {_round(r) for rs in sing.values() for r in rs}
    return sorted(vals)


def preset_study(name: str, resolution: str = "coarse",
                 methods: tuple = (0, 1, 2, 3, 4, 5)) -> Study:
    """Build a built-in survival-map study (1.5 s arm-averaged runs, fault 0.5 s -> 1.25 s).

    Parameters
    ----------
    name : {"sequence", "bollen"}
        ``"sequence"``: methods x ``neg_ratio`` (0-1.5) x ``neg_angle_deg`` (0-360), with
        ``|U+| = 0.5`` pu and the paper's internal-singular FRT current ``I_s+ = 0.24 at
        87.75 deg / Z_eq`` (= 0.94 pu, active), so both the AC-grid and the internal singular
        sags of types C and D lie in the plane; the ratios include the exactly singular ones
        of every method (1, 1.083, 1.126: :func:`preset_ratios`). ``"bollen"``: methods x
        sag type C-G x V (0-1) x symmetric phase a, b, c with the normal P/Q references (the
        only singular value of that plane, V = 0 for Methods 0/1, is a grid value).
    resolution : {"coarse", "fine", "dense"}
        Grid size, see :data:`PRESETS` (``coarse`` sequence: 6 x 9 x 12 = 648 points,
        ``fine``: 6 x 33 x 36 = 7128; ``dense``, sequence only: 6 x 48 x 36 = 10368).
    methods : tuple of int
        The reference methods (default all six, Method 5 included).

    Returns
    -------
    Study
    """
    from mmcsim.faults import internal_singular

    if name not in PRESETS:
        raise ValueError(f"parameter 'preset' = {shown(name)} is not allowed: must be one of "
                         f"{sorted(PRESETS)}")
    if resolution not in PRESETS[name]:
        raise ValueError(f"parameter 'resolution' = {shown(resolution)} is not allowed: must be "
                         f"one of {sorted(PRESETS[name])}")
    sizes = PRESETS[name][resolution]
    base = {"sim": {"model": "averaged", "t_end": 1.5, "rec_dt": 1e-3},
            "fault": {"kind": "bollen", "sag_type": "C", "V": 0.0, "t_start": 0.5,
                      "t_clear": 1.25}}
    axes: dict[str, Any] = {"control.method": list(methods)}
    if name == "sequence":
        i_s = internal_singular("C").i_s_pos
        sc = scenario_from_dict({**base, "fault": {**base["fault"], "i_s_pos": [
            _round(i_s.real), _round(i_s.imag)]}})
        axes["neg_ratio"] = preset_ratios(sizes[0], sc)
        axes["neg_angle_deg"] = {"start": 0.0, "stop": 360.0, "num": sizes[1],
                                 "endpoint": False}
        axes["pos_mag"] = [PRESET_POS_MAG]
        axes["frt_current"] = [[_round(i_s.real), _round(i_s.imag)]]
        desc = "survival map over U-/U+, |U+| = 0.5 pu, paper's internal FRT current"
    else:
        axes["fault.sag_type"] = list("CDEFG")
        axes["fault.V"] = {"start": 0.0, "stop": 1.0, "num": sizes[0]}
        axes["fault.phase"] = ["a", "b", "c"]
        desc = "survival map over (V, symmetric phase) for Bollen sags C-G"
    return study_from_dict({"study": {"name": f"map_{name}_{resolution}", "description": desc},
                            "base": base, "axes": axes})

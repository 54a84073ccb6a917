"""A scenario: everything one simulation run needs, as one frozen, serialisable object.

A :class:`Scenario` bundles the plant parameters, the operating point, the controller settings,
the engine settings and the fault. ``Scenario.to_dict()`` gives plain types (the "resolved
configuration" written next to every result) and :func:`scenario_from_dict` rebuilds and
validates one, rejecting unknown keys with an error that names them.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field, fields, replace
from typing import Any

from mmcsim._text import shown, shown_names
from mmcsim.control.controller import ControlConfig
from mmcsim.faults import (
    PAPER_T_CLEAR,
    PAPER_T_START,
    BollenSag,
    GridSchedule,
    Sag,
    SequenceSag,
    internal_singular,
)
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.results import Result
from mmcsim.sim.engine import SimConfig
from mmcsim.sim.simulate import simulate

FAULT_KINDS = ("none", "bollen", "internal_singular", "sequence")
#: Keys a ``[fault]`` table must give when it changes the fault's ``kind``: the sag type is
#: never taken from the default (``"C"``) silently. (``V`` defaults to 0, the singular sags;
#: a sweep may give it as an axis.)
FAULT_KIND_KEYS = {"bollen": ("sag_type",), "internal_singular": ("sag_type",),
                   "sequence": ()}
#: Largest magnitude of a sequence voltage phasor or internal factor of a fault, pu. The
#: operating point allows ``|U_g| <= 1.5`` pu; a larger grid voltage exceeds what the arms can
#: insert (U_dc > 1.2 x the rated peak phase voltage) and only produces a numerical blow-up.
PHASOR_MAX_PU = 1.5
#: Largest magnitude of a prescribed fault-ride-through current ``fault.i_s_pos``, pu (twice
#: the rated current; the controller's own limit ``control.i_lim`` is 1 pu by default).
CURRENT_MAX_PU = 2.0
#: Longest scenario description, in characters: it is one line of listings and figure titles.
DESCRIPTION_MAX_CHARS = 300


@dataclass(frozen=True)
class FaultSpec:
    """Description of the grid fault of a scenario.

    Parameters
    ----------
    kind : {"none", "bollen", "internal_singular", "sequence"}
        ``"bollen"``: Bollen sag ``sag_type`` with retained voltage ``V`` (the AC-grid
        singular sags are ``V = 0``, types C-G); ``"internal_singular"``: the paper's internal
        singular sag of ``sag_type`` (eq. int_sing) with its fault-ride-through current;
        ``"sequence"``: a sag given by its sequence phasors.
    sag_type : str
        Bollen type A-G (C-G for internal singular sags).
    V : float
        Retained voltage in pu (Bollen sags).
    phase : {"a", "b", "c"}
        Bollen's symmetric phase.
    t_start, t_clear : float
        Fault inception and clearance in s.
    u_pos, u_neg, u_zero : complex
        Sequence phasors in pu (``kind = "sequence"``).
    i_s_pos : complex or None
        Prescribed positive-sequence grid current in pu during the fault (``"sequence"``), or
        None for the normal P/Q references.
    internal_factor : complex or None
        Z_eq I_s+ in pu for internal singular sags (None: the paper's 0.24 at 87.75 deg).
    """

    kind: str = "none"
    sag_type: str = "C"
    V: float = 0.0
    phase: str = "a"
    t_start: float = PAPER_T_START
    t_clear: float = PAPER_T_CLEAR
    u_pos: complex = 1.0 + 0j
    u_neg: complex = 0j
    u_zero: complex = 0j
    i_s_pos: complex | None = None
    internal_factor: complex | None = None

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"parameter 'fault.kind' = {shown(self.kind)} is not allowed: must be "
                             f"one of {FAULT_KINDS}")
        for name in ("t_start", "t_clear"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"parameter 'fault.{name}' = {shown(v)} is not allowed: must be a "
                                 "finite time > 0 s")
        if self.kind != "none" and not self.t_clear > self.t_start:
            raise ValueError(f"parameter 'fault.t_clear' = {shown(self.t_clear)} is not allowed: "
                             f"must be after fault.t_start = {shown(self.t_start)}")
        for name, limit in (("u_pos", PHASOR_MAX_PU), ("u_neg", PHASOR_MAX_PU),
                            ("u_zero", PHASOR_MAX_PU), ("i_s_pos", CURRENT_MAX_PU),
                            ("internal_factor", PHASOR_MAX_PU)):
            v = getattr(self, name)
            if v is None:
                continue
            z = _as_complex(v)
            if z is None or not (math.isfinite(z.real) and math.isfinite(z.imag)) or \
                    abs(z) > limit:
                raise ValueError(f"parameter 'fault.{name}' = {_show(v)} is not allowed: must "
                                 "be a finite complex number [re, im] with magnitude <= "
                                 f"{limit} pu")
        self.sag()  # validates type, V, phase through the fault library
        if self.kind in ("none", "sequence"):  # unused by these kinds, but never a misread
            BollenSag(self.sag_type, self.V, self.phase)

    def sag(self) -> Sag | None:
        """The fault library object (None for ``kind = "none"``)."""
        times = {"t_start": self.t_start, "t_clear": self.t_clear}
        if self.kind == "none":
            return None
        if self.kind == "bollen":
            return BollenSag(self.sag_type, self.V, self.phase, **times)
        if self.kind == "internal_singular":
            kw = {} if self.internal_factor is None else {
                "internal_factor": complex(self.internal_factor)}
            return internal_singular(self.sag_type, self.phase, **kw, **times)
        return SequenceSag(complex(self.u_pos), complex(self.u_neg), complex(self.u_zero),
                           i_s_pos=None if self.i_s_pos is None else complex(self.i_s_pos),
                           **times)


@dataclass(frozen=True)
class Scenario:
    """One simulation run: plant, operating point, controller, engine and fault.

    Parameters
    ----------
    name : str
        Short identifier (e.g. ``"ac_C"``).
    description : str
        One line for listings.
    params, op, control, sim, fault
        The configuration sections (see their classes).
    """

    name: str = "rated"
    description: str = "balanced rated operation"
    params: MMCParams = field(default_factory=MMCParams)
    op: OperatingPoint = field(default_factory=OperatingPoint)
    control: ControlConfig = field(default_factory=ControlConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    fault: FaultSpec = field(default_factory=FaultSpec)

    def __post_init__(self) -> None:
        from mmcsim.io.paths import check_name

        check_name(self.name, "name")
        d = self.description
        if not isinstance(d, str) or len(d) > DESCRIPTION_MAX_CHARS or any(
                ord(c) < 32 or ord(c) == 127 for c in d):
            raise ValueError(f"parameter 'description' = {shown(d, 60)} is not allowed: must be "
                             "one line of text (no control characters) of at most "
                             f"{DESCRIPTION_MAX_CHARS} characters")
        if not self.sim.rec_dt <= self.sim.t_end:
            raise ValueError(f"parameter 'sim.rec_dt' = {shown(self.sim.rec_dt)} is not allowed: "
                             f"must be <= sim.t_end = {shown(self.sim.t_end)} s (a run records at "
                             "least two samples)")
        ia = self.sim.i_abort
        if ia is not None and not (_is_real(ia) and math.isfinite(ia) and ia > 0):
            raise ValueError(f"parameter 'sim.i_abort' = {shown(ia)} is not allowed: must be a "
                             "finite arm current > 0 A (leave it out for the default, 20 pu peak)")
        nyquist = 0.5 / self.control.T_s
        if not 2.0 * self.params.f_n < nyquist:
            raise ValueError(f"parameter 'params.f_n' = {shown(self.params.f_n)} is not allowed "
                             f"with control.T_s = {shown(self.control.T_s)} s: the controller's "
                             "resonant regulators and notch filters at f_n and 2 f_n need 2 f_n "
                             f"below the Nyquist frequency 1/(2 T_s) = {nyquist:.6g} Hz")
        if abs(self.sim.T_s - self.control.T_s) > 1e-12:
            raise ValueError(f"parameter 'sim.T_s' = {shown(self.sim.T_s)} is not allowed: must "
                             f"equal control.T_s = {shown(self.control.T_s)}")
        if self.fault.kind != "none" and self.fault.t_start >= self.sim.t_end:
            raise ValueError(f"parameter 'fault.t_start' = {shown(self.fault.t_start)} is not "
                             f"allowed: must be before sim.t_end = {shown(self.sim.t_end)}")

    def grid(self) -> GridSchedule:
        """The grid-voltage schedule of the scenario."""
        sag = self.fault.sag()
        return GridSchedule(() if sag is None else (sag,), u_base_phase=self.params.U_base)

    def with_(self, **sections: Any) -> Scenario:
        """Copy with sections or fields replaced, e.g. ``with_(control={"method": 2})``.

        Parameters
        ----------
        **sections
            ``section={field: value}`` (the fields replaced, validated) or
            ``section=<object>`` (the whole section); ``name=``, ``description=``.

        Returns
        -------
        Scenario
        """
        kw = {}
        for key, val in sections.items():
            cur = getattr(self, key)
            kw[key] = replace(cur, **val) if isinstance(val, dict) and dataclasses.is_dataclass(
                cur) else val
        return replace(self, **kw)

    def run(self, progress=None, raise_on_bound: bool = False,
            allow_large: bool = False, record_submodules: bool = False,
            prefix=None, signals=None) -> Result:
        """Simulate the scenario; the result carries the resolved configuration.

        Parameters
        ----------
        progress : callable, optional
            ``progress(t_done, t_end)`` callback.
        raise_on_bound : bool
            Raise on a numerical blow-up instead of recording it in the result status.
        allow_large : bool
            Run even if the estimated memory, file size or time exceeds
            :data:`mmcsim.io.budget.LIMITS` (checked before anything is allocated).
        record_submodules : bool
            Also record every submodule's insertion and capacitor voltage at every recorded
            row (per-submodule model; :func:`mmcsim.sim.simulate.simulate`).
        prefix : PrefixCache, optional
            Share the steps before the fault with earlier runs of the same configuration
            (:class:`mmcsim.sim.prefix.PrefixCache`; the same result to the bit).
        signals : collection of str, optional
            Keep only these signals in the result (default: all).

        Returns
        -------
        Result

        Raises
        ------
        ValueError
            An infeasible operating point, or a run above the limits
            (:class:`mmcsim.io.budget.BudgetError`).
        """
        return simulate(**self.simulate_kwargs(progress, raise_on_bound, allow_large,
                                               record_submodules, prefix, signals))

    def simulate_kwargs(self, progress=None, raise_on_bound: bool = False,
                        allow_large: bool = False, record_submodules: bool = False,
                        prefix=None, signals=None) -> dict:
        """Check the scenario and give the keyword arguments of its simulation.

        What :meth:`run` passes to :func:`~mmcsim.sim.simulate.simulate`.

        Parameters
        ----------
        progress, raise_on_bound, allow_large, record_submodules, prefix, signals
            As for :meth:`run`.

        Returns
        -------
        dict

        Raises
        ------
        ValueError
            An infeasible operating point, or a run above the limits.
        """
        from mmcsim.studies.budget import check_scenario

        check_scenario(self, allow_large=allow_large)
        check_operating_point(self)
        faulted = self.fault.kind != "none"
        return dict(
            params=self.params, op=self.op, control=self.control, sim=self.sim,
            grid=self.grid(),
            attrs={"scenario": self.name,
                   "fault_t_start_s": self.fault.t_start if faulted else -1.0,
                   "fault_t_clear_s": self.fault.t_clear if faulted else -1.0},
            config=self.to_dict(), raise_on_bound=raise_on_bound, progress=progress,
            record_submodules=record_submodules, prefix=prefix, signals=signals)

    @classmethod
    def from_result(cls, res: Result) -> Scenario:
        """The scenario that produced a result (rebuilt from its resolved configuration).

        Parameters
        ----------
        res : Result
            A result of :meth:`run`.

        Returns
        -------
        Scenario
        """
        cfg = res.config
        if not cfg or "fault" not in cfg:
            raise ValueError("this result carries no scenario configuration")
        return scenario_from_dict({k: v for k, v in cfg.items() if k in (
            "name", "description", *_SECTIONS)})

    def to_dict(self) -> dict:
        """Plain-type dictionary (complex numbers as ``[re, im]``, None omitted)."""
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        for sec in ("params", "op", "control", "sim", "fault"):
            out[sec] = _plain(dataclasses.asdict(getattr(self, sec)))
        return out


_SECTIONS = {"params": MMCParams, "op": OperatingPoint, "control": ControlConfig,
             "sim": SimConfig, "fault": FaultSpec}


def _plain(d: dict) -> dict:
    res = {}
    for k, v in d.items():
        if v is None:
            continue
        if isinstance(v, complex):
            res[k] = [v.real, v.imag]
        elif isinstance(v, tuple):
            res[k] = list(v)
        else:
            res[k] = v
    return res


def _is_bool(v: Any) -> bool:
    return isinstance(v, bool) or type(v).__name__ == "bool_"  # numpy.bool_ too


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not _is_bool(v)


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not _is_bool(v)


def _as_complex(v: Any) -> complex | None:
    """A number or ``[re, im]`` as complex; None for anything else (strings, booleans)."""
    if isinstance(v, (list, tuple)):
        if len(v) == 2 and all(_is_real(x) for x in v):
            return complex(float(v[0]), float(v[1]))
        return None
    if isinstance(v, numbers.Complex) and not _is_bool(v):
        return complex(v)
    return None


def _show(v: Any) -> str:
    return shown(v)


#: What each field type accepts, for the messages of :func:`field_value`.
TYPE_RULES = {
    "bool": "a boolean: true or false (a TOML boolean)",
    "int": "an integer",
    "float": "a number",
    "complex": "a complex number written [re, im] (or a real number)",
    "str": "a string",
    "tuple": "a list of numbers",
}


def kind_of(value: Any) -> str:
    """What a value is, in the words of the messages (``"a list of 3 values"``).

    Parameters
    ----------
    value : object
        A value as parsed from TOML (or given in Python).

    Returns
    -------
    str
    """
    if _is_bool(value):
        return "a boolean"
    if _is_int(value):
        return "an integer"
    if _is_real(value):
        return "a decimal number"
    if isinstance(value, numbers.Complex):
        return "a complex number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple)):
        n = len(value)
        return f"a list of {n} value{'s' if n != 1 else ''}" + (
            "" if all(_is_real(x) for x in value) else
            " (not all of them numbers)" if n else "")
    if isinstance(value, dict):
        return "a table"
    if type(value).__module__ == "datetime":
        return "a date or time"
    return f"a {type(value).__name__}"


def field_value(section: str, name: str, value: Any) -> Any:
    """Check one scenario field value against the field's type: the one value parser.

    Every scenario input goes through here (scenario files, ``--set``, sweep axes and bases,
    ``reproduce --set``, :func:`scenario_from_dict` in Python): a boolean field accepts only a
    boolean, an integer field only an integer, a numeric field a number but not a boolean, a
    complex field ``[re, im]`` or a number but not a string; ``None`` only where the field may
    be None. Ranges are checked by the section's own validation afterwards.

    Parameters
    ----------
    section : str
        ``params``, ``op``, ``control``, ``sim`` or ``fault``.
    name : str
        The field.
    value : object
        The value as given (already parsed from TOML).

    Returns
    -------
    object
        The value in the field's type: complex numbers from ``[re, im]``, tuples from lists;
        integers and floats are returned unchanged (an integer stays an integer).

    Raises
    ------
    ValueError
        ``parameter 'section.name' = value is not allowed: must be ...``.
    """
    cls = _SECTIONS[section]
    ftype = str(cls.__dataclass_fields__[name].type).replace(" ", "")
    optional = ftype.endswith("|None")
    base = ftype.removesuffix("|None")
    key = f"{section}.{name}"

    def bad() -> ValueError:
        rule = TYPE_RULES.get(base, base)
        if optional:
            rule += " (leave the key out for none)"
        return ValueError(f"parameter {shown(key)} = {_show(value)} is not allowed: must be "
                          f"{rule}; got {kind_of(value)}")

    if value is None:
        if optional:
            return None
        raise bad()
    if base == "bool":
        if not _is_bool(value):
            raise bad()
        return bool(value)
    if base == "int":
        if not _is_int(value):
            raise bad()
        return value
    if base == "float":
        if not _is_real(value):
            raise bad()
        return value
    if base == "complex":
        z = _as_complex(value)
        if z is None:
            raise bad()
        return z
    if base == "str":
        if not isinstance(value, str):
            raise bad()
        return value
    if base == "tuple":
        if not isinstance(value, (list, tuple)) or not all(_is_real(x) for x in value):
            raise bad()
        return tuple(value)
    return value


def scenario_warnings(sc: Scenario) -> list[str]:
    """Settings that are allowed but probably not what was meant, one line each.

    Parameters
    ----------
    sc : Scenario
        The scenario.

    Returns
    -------
    list of str
        Empty, or e.g. a fault that does not clear before the end of the run.
    """
    out = []
    f = sc.fault
    if f.kind != "none" and f.t_clear >= sc.sim.t_end:
        out.append(f"fault.t_clear = {f.t_clear:g} s is not before sim.t_end = "
                   f"{sc.sim.t_end:g} s: the fault is not cleared in this run (set "
                   "fault.t_clear or sim.t_end to see the recovery)")
    s_pu = abs(complex(sc.op.P, sc.op.Q))
    u_pu = abs(complex(sc.op.U_g))
    if s_pu / u_pu > sc.control.i_lim * (1 + 1e-9):
        out.append(f"the pre-fault grid current |S|/|U_g| = {s_pu / u_pu:.3g} pu exceeds "
                   f"control.i_lim = {sc.control.i_lim:g} pu: the run starts from a steady "
                   "state the controller cannot hold")
    return out


def check_operating_point(sc: Scenario) -> None:
    """Check that the scenario's operating point has a steady state, before any run.

    Parameters
    ----------
    sc : Scenario
        The scenario.

    Raises
    ------
    ValueError
        Naming the operating point and why it is infeasible (see
        :func:`mmcsim.plant.steady.steady_state`).
    """
    from mmcsim.plant.steady import steady_state

    steady_state(sc.params, sc.op)


def scenario_from_dict(d: dict, base: Scenario | None = None) -> Scenario:
    """Build a scenario from a (possibly partial) dictionary of overrides.

    Parameters
    ----------
    d : dict
        Keys ``name``, ``description`` and the sections ``params``, ``op``, ``control``,
        ``sim``, ``fault``, each a dict of field overrides.
    base : Scenario, optional
        The scenario the overrides apply to (default: :class:`Scenario`'s defaults).

    Returns
    -------
    Scenario

    Raises
    ------
    ValueError
        Unknown sections or keys (named, with the allowed ones) and invalid values.
    """
    base = base or Scenario()
    allowed_top = {"name", "description", *_SECTIONS}
    unknown = sorted(set(d) - allowed_top)
    if unknown:
        raise ValueError(f"unknown key(s) {shown_names(unknown)} in scenario: allowed are "
                         f"{sorted(allowed_top)}")
    kw: dict[str, Any] = {}
    for key in ("name", "description"):
        if key in d:
            if not isinstance(d[key], str):
                raise ValueError(f"parameter {shown(key)} = {_show(d[key])} is not allowed: must "
                                 "be a string")
            kw[key] = d[key]
    for sec, cls in _SECTIONS.items():
        if sec not in d:
            continue
        over = d[sec]
        if not isinstance(over, dict):
            raise ValueError(f"section {shown(sec)} must be a table of keys, got {shown(over)}")
        names = {f.name for f in fields(cls)}
        bad = sorted(set(over) - names)
        if bad:
            raise ValueError(f"unknown key(s) {shown_names(bad)} in section [{sec}]: allowed are "
                             f"{sorted(names)}")
        vals = {k: field_value(sec, k, v) for k, v in over.items()}
        kw[sec] = replace(getattr(base, sec), **vals)  # the values' own checks first
        if sec == "fault" and "kind" in vals and vals["kind"] != base.fault.kind:
            need = [k for k in FAULT_KIND_KEYS.get(vals["kind"], ()) if k not in vals]
            if need:
                raise ValueError(f"parameter 'fault.kind' = {shown(vals['kind'])} needs "
                                 f"{', '.join('fault.' + k for k in need)} as well: give "
                                 "them in the same [fault] table (no default sag is assumed)")
    # keep the engine's T_s equal to the controller's unless both are given
    if "control" in kw and "T_s" in d.get("control", {}) and "T_s" not in d.get("sim", {}):
        kw["sim"] = replace(kw.get("sim", base.sim), T_s=kw["control"].T_s)
    return replace(base, **kw)

"""Scenario files in TOML: read into a :class:`~mmcsim.studies.scenario.Scenario`, written back.

A scenario file overrides any default. Its optional top-level keys choose a starting point,
then the sections ``[params]``, ``[op]``, ``[control]``, ``[sim]`` and ``[fault]`` override
single fields (names and meanings in ``docs/user-guide.md``)::

    base = "ac_C"          # a built-in scenario (mmcsim list); default "rated"
    method = 2             # AC additive current reference method 0-6 (= control.method)
    model = "averaged"     # "averaged" or "submodule" (= sim.model)
    timing = "short"       # fault timing of the built-in scenario: "short" or "paper"
    name = "ac_C_method2"
    description = "AC-grid singular sag C with Method 2"

    [sim]
    t_end = 1.5
    rec_dt = 5e-4

    [fault]
    t_start = 0.3
    t_clear = 1.0

    [control]
    v_sm_max = 1.3         # trip thresholds are controller settings

    [output]
    signals = ["u_g", "i_s", "i_arm", "E_ul_f", "U0dc"]   # keep only these in result.nc
    allow_large = false    # true: lift the memory/time/size limits of mmcsim.studies.budget

Defaults of a file (:data:`FILE_DEFAULTS`): a file without ``base`` starts from the built-in
``rated`` scenario, exactly as ``base = "rated"``; every file starts with Method 4, the
arm-averaged model, the ``short`` timing (run to 3.0 s; a fault it adds without times lasts
from 0.5 s to 2.0 s) and a recording interval of 0.5 ms (:data:`DEFAULT_REC_DT`), the same as
the built-in scenarios on the command line.

Complex numbers are written ``[re, im]``. Values are checked against each field's type by
:func:`mmcsim.studies.scenario.field_value` (a boolean only ``true``/``false``, an integer
only an integer, a number never a boolean or a string). Unknown keys and out-of-range values
are errors that name the file, the key, the value and what is allowed. :func:`dumps_toml`
writes plain dictionaries (strings, numbers, booleans, lists, nested tables) with a small
built-in writer, so the
resolved configuration ``config.toml`` written next to each result can be read back by
:func:`load_scenario_file` to the same scenario.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mmcsim._text import shown, shown_names

if TYPE_CHECKING:  # pragma: no cover - imported where used (keeps ``import mmcsim.cli`` light)
    from mmcsim.studies.scenario import Scenario

#: Top-level keys of a scenario file besides the sections.
FILE_KEYS = ("base", "method", "model", "timing", "name", "description")
SECTIONS = ("params", "op", "control", "sim", "fault")
#: Keys of the ``[output]`` table.
OUTPUT_KEYS = ("signals", "allow_large")
#: Recording interval of the built-in scenarios on the command line and of scenario files, s
#: (2 kHz, 40 samples per 50 Hz cycle).
DEFAULT_REC_DT = 5e-4
#: What a scenario file starts from when it does not say (see the module docstring).
FILE_DEFAULTS = {"base": "rated", "method": 4, "model": "averaged", "timing": "short",
                 "rec_dt": DEFAULT_REC_DT}


@dataclass(frozen=True)
class ScenarioFile:
    """A parsed scenario file.

    Attributes
    ----------
    scenario : Scenario
        The resolved scenario.
    signals : tuple of str or None
        ``[output] signals``: the signals to keep in the saved result (None: all).
    source : str
        Where it came from (a path or ``"<string>"``).
    raw : dict
        The sections as read (after the top-level keys were taken out).
    allow_large : bool
        ``[output] allow_large``: lift the resource limits (:mod:`mmcsim.studies.budget`).
    """

    scenario: Scenario
    signals: tuple[str, ...] | None = None
    source: str = "<string>"
    raw: dict = field(default_factory=dict, repr=False)
    allow_large: bool = False


def _qualify(exc: ValueError, d: Mapping, base: Scenario) -> str:
    """Prefix an unqualified ``parameter 'x'`` message with its section (``params.x``)."""
    from mmcsim.studies.scenario import scenario_from_dict

    msg = str(exc)
    m = re.match(r"parameter '([A-Za-z_0-9]+)'", msg)
    key = m.group(1) if m else (msg.split(" ", 1)[0] if msg else "")
    for sec in SECTIONS:
        over = d.get(sec)
        if isinstance(over, Mapping) and key in over:
            try:
                scenario_from_dict({sec: over}, base=base)
            except ValueError:
                if m:
                    return msg.replace(f"parameter '{key}'", f"parameter '{sec}.{key}'", 1)
                return f"parameter '{sec}.{key}' = {shown(over[key])} is not allowed: {msg}"
    return msg


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def scenario_from_config(d: Mapping[str, Any], source: str = "<string>") -> ScenarioFile:
    """Resolve a scenario-file dictionary (already parsed from TOML).

    Parameters
    ----------
    d : mapping
        Top-level keys :data:`FILE_KEYS`, the sections :data:`SECTIONS` and ``output``.
    source : str
        Name used in error messages.

    Returns
    -------
    ScenarioFile

    Raises
    ------
    ValueError
        Naming the offending key, its value and what is allowed.
    """
    from mmcsim.methods import method_spec
    from mmcsim.sim.engine import MODELS
    from mmcsim.studies.paper import PAPER_SCENARIOS, TIMINGS
    from mmcsim.studies.scenario import scenario_from_dict

    d = dict(d)
    allowed = (*FILE_KEYS, *SECTIONS, "output")
    unknown = sorted(str(k) for k in set(d) - set(allowed))
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {shown_names(unknown)}: allowed at the top "
                         "level are "
                         f"{list(allowed)}")
    base_name = d.pop("base", None)
    timing = d.pop("timing", None)
    method = d.pop("method", None)
    model = d.pop("model", None)
    output = d.pop("output", {})
    if not isinstance(output, Mapping):
        raise ValueError(f"{source}: parameter 'output' = {shown(output)} is not allowed: must be "
                         "a table ([output])")
    bad = sorted(str(k) for k in set(output) - set(OUTPUT_KEYS))
    if bad:
        raise ValueError(f"{source}: unknown key(s) {shown_names(bad)} in section [output]: "
                         "allowed are "
                         f"{list(OUTPUT_KEYS)}")
    if method is not None:
        try:
            method = method_spec(method)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None
    if model is not None and model not in MODELS:
        raise ValueError(f"{source}: parameter 'model' = {shown(model)} is not allowed: must be "
                         f"one of {list(MODELS)}")
    if timing is not None and (not isinstance(timing, str) or timing not in TIMINGS):
        raise ValueError(f"{source}: parameter 'timing' = {shown(timing)} is not allowed: must be "
                         f"one of {list(TIMINGS)}")
    if base_name is not None and (not isinstance(base_name, str)
                                  or base_name not in PAPER_SCENARIOS):
        raise ValueError(f"{source}: parameter 'base' = {shown(base_name)} is not allowed: must "
                         f"be one of {list(PAPER_SCENARIOS)}")
    for key, sec, val in (("method", "control", method), ("model", "sim", model)):
        inner = (d.get(sec) or {}).get(key) if isinstance(d.get(sec), Mapping) else None
        if val is not None and inner is not None and inner != val:
            raise ValueError(f"{source}: parameter '{key}' = {shown(val)} contradicts "
                             f"'{sec}.{key}' = {shown(inner)}: give it once")
    allow_large = output.get("allow_large", False)
    if not isinstance(allow_large, bool):
        raise ValueError(f"{source}: parameter 'output.allow_large' = {shown(allow_large)} is not "
                         "allowed: must be a boolean: true or false")
    base = file_base(base_name, method, model, timing)
    sections = {k: dict(v) if isinstance(v, Mapping) else v for k, v in d.items()}
    if method is not None:
        sections.setdefault("control", {})["method"] = method
    if model is not None:
        sections.setdefault("sim", {})["model"] = model
    try:
        sc = scenario_from_dict(sections, base=base)
    except ValueError as exc:
        raise ValueError(f"{source}: {_qualify(exc, sections, base)}") from None
    except TypeError as exc:  # e.g. a table where a number belongs
        raise ValueError(f"{source}: {exc}") from None
    sig = output.get("signals")
    if sig is not None:
        given = sig
        if isinstance(sig, str):
            sig = [s for s in re.split(r"[\s,]+", sig) if s]
        if not (isinstance(sig, list) and all(isinstance(s, str) for s in sig)):
            raise ValueError(f"{source}: parameter 'output.signals' = {shown(given)} is not "
                             "allowed: must be a list of signal names")
        if not sig:
            raise ValueError(f"{source}: parameter 'output.signals' = {shown(given)} is not "
                             "allowed: name at least one signal, e.g. [\"u_g\", \"i_s\"] (leave "
                             "the key out to keep every signal)")
        sig = tuple(sig)
    return ScenarioFile(scenario=sc, signals=sig, source=source, raw=dict(d),
                        allow_large=allow_large)


def file_base(base: str | None = None, method: int | str | None = None,
              model: str | None = None,
              timing: str | None = None) -> Scenario:
    """The scenario a file starts from (:data:`FILE_DEFAULTS` for what it does not say).

    Parameters
    ----------
    base : str, optional
        A built-in scenario (default ``"rated"``).
    method : int or str, optional
        Reference method (default 4): a built-in number or an import path (:mod:`mmcsim.methods`).
    model : str, optional
        Arm model (default ``"averaged"``).
    timing : str, optional
        Fault timing (default ``"short"``).

    Returns
    -------
    Scenario
        The built-in scenario recorded at :data:`DEFAULT_REC_DT`. For ``rated`` (no fault)
        the fault times are those of the timing, so a ``[fault]`` that adds a fault without
        times lasts from its inception to its clearance within the run.
    """
    from mmcsim.studies.paper import TIMINGS, paper_scenario

    name = FILE_DEFAULTS["base"] if base is None else base
    timing = FILE_DEFAULTS["timing"] if timing is None else timing
    sc = paper_scenario(name, method=FILE_DEFAULTS["method"] if method is None else method,
                        model=FILE_DEFAULTS["model"] if model is None else model,
                        timing=timing, rec_dt=FILE_DEFAULTS["rec_dt"])
    if sc.fault.kind == "none":
        t_start, t_clear, _ = TIMINGS[timing]
        sc = sc.with_(fault={"t_start": t_start, "t_clear": t_clear})
    return sc


#: Deepest nesting of arrays and tables a TOML document may have (a section is one level,
#: ``[axes]`` with ``"frt_current" = [[0.0, 0.94]]`` three): mmcsim's own files need at most
#: four; a fixed bound, so that no reader below (tomllib, the checks, the hashes) runs into
#: Python's recursion limit, which depends on how deep the caller's stack already is.
TOML_MAX_DEPTH = 32
TOML_NESTING_RULE = (f"values nested at most {TOML_MAX_DEPTH} arrays or tables deep (mmcsim's "
                     "own files need at most four)")


def _depth(doc: Any) -> int:
    """Nesting depth of arrays and tables (iterative: any depth)."""
    deepest, stack = 0, [(doc, 0)]
    while stack:
        obj, d = stack.pop()
        if isinstance(obj, dict):
            obj = obj.values()
        elif not isinstance(obj, list):
            continue
        deepest = max(deepest, d)
        stack.extend((x, d + 1) for x in obj)
    return deepest


def parse_toml(text: str, source: str) -> dict:
    """Parse TOML text with one-line errors naming where it came from: the one TOML reader.

    Parameters
    ----------
    text : str
        The TOML text.
    source : str
        The file (or ``"<string>"``, ``"--set x"``) for the message.

    Returns
    -------
    dict
        The parsed document.

    Raises
    ------
    ValueError
        Not valid TOML; values nested deeper than :data:`TOML_MAX_DEPTH`; an integer with
        more digits than Python converts (4300).
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:
        doc = None
    except ValueError as exc:  # int(): "Exceeds the limit (4300 digits) ..."
        digits = "integer string conversion" in str(exc)
        raise ValueError(f"{source}: not allowed: " + (
            "an integer has more than 4300 digits (the most Python reads); no setting needs "
            "more than 19" if digits else f"not readable as TOML: {exc}")) from None
    if doc is None or _depth(doc) > TOML_MAX_DEPTH:
        raise ValueError(f"{source}: not allowed: a value is nested too deeply; allowed are "
                         f"{TOML_NESTING_RULE}")
    return doc


def read_toml(path: str | os.PathLike, key: str = "file") -> dict:
    """Read a TOML file (scenario or study file) with one-line errors naming it.

    Parameters
    ----------
    path : path-like
        The file.
    key : str
        What it is, for the messages (``"scenario file"``, ``"study file"``).

    Returns
    -------
    dict
        The parsed document.

    Raises
    ------
    FileNotFoundError
        If it does not exist.
    IsADirectoryError
        If it is a folder.
    ValueError
        If it is not a regular file (a FIFO, a device), not UTF-8 text or not valid TOML
        (:func:`parse_toml`).
    """
    from mmcsim.io.paths import input_file

    p = input_file(path, key)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{p}: not a text file (UTF-8): {exc}") from None
    return parse_toml(text, str(p))


def loads_scenario(text: str, source: str = "<string>") -> ScenarioFile:
    """Parse scenario-file text (TOML); see :func:`scenario_from_config`.

    Parameters
    ----------
    text : str
        The TOML text.
    source : str
        Name used in error messages.

    Returns
    -------
    ScenarioFile
    """
    return scenario_from_config(parse_toml(text, source), source=source)


def load_scenario_file(path: str | os.PathLike) -> ScenarioFile:
    """Read a TOML scenario file.

    Parameters
    ----------
    path : path-like
        The ``.toml`` file.

    Returns
    -------
    ScenarioFile
        ``.scenario`` is the resolved :class:`Scenario`.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    ValueError
        Invalid TOML, keys or values, naming the file.
    """
    d = read_toml(path, "scenario file")
    return scenario_from_config(d, source=str(path))


# --- a small TOML writer for plain types -----------------------------------------------------

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else _string(k)


def _string(s: str) -> str:
    out = s.replace("\\", "\\\\").replace('"', '\\"')
    out = out.replace("\n", "\\n").replace("\r", "\\r").replace("\t", "\\t")
    out = re.sub(r"[\x00-\x1f\x7f]", lambda m: f"\\u{ord(m.group()):04x}", out)
    return f'"{out}"'


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        r = repr(v)
        return r if any(c in r for c in ".en") else r + ".0"
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, complex):
        return _value([v.real, v.imag])
    if hasattr(v, "item"):  # numpy scalars
        return _value(v.item())
    raise TypeError(f"cannot write {type(v).__name__} value {shown(v)} as TOML")


def dumps_toml(d: Mapping[str, Any], header: str | None = None,
               comments: Mapping[str, str] | None = None) -> str:
    """Serialise a dictionary of plain types as TOML.

    Parameters
    ----------
    d : mapping
        Values: str, int, float (nan/inf allowed), bool, lists of those, nested mappings
        (written as tables). TOML has no null: a ``None`` value is written as the comment
        line ``# key = none``, i.e. the key is absent when read back.
    comments : mapping of str to str, optional
        Text appended to the ``# key = none`` line of a None value, by dotted key
        (``"sim.balancing_period"``).
    header : str, optional
        Comment lines put at the top.

    Returns
    -------
    str
    """
    lines: list[str] = []
    if header:
        lines += [f"# {h}".rstrip() for h in header.splitlines()]

    def table(prefix: str, m: Mapping[str, Any]) -> None:
        scal = [(k, v) for k, v in m.items() if not isinstance(v, Mapping)]
        subs = [(k, v) for k, v in m.items() if isinstance(v, Mapping)]
        if prefix and (scal or not subs):
            if lines:
                lines.append("")
            lines.append(f"[{prefix}]")
        for k, v in scal:
            if v is None:
                note = (comments or {}).get(f"{prefix}.{k}" if prefix else k)
                lines.append(f"# {_key(k)} = none" + (f"  ({note})" if note else ""))
            else:
                lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in subs:
            table(f"{prefix}.{_key(k)}" if prefix else _key(k), v)

    table("", d)
    return "\n".join(lines) + "\n"


#: What a None value of a scenario field means, written next to it in ``config.toml``.
NONE_MEANINGS = {
    "sim.balancing_period": "TOML has no null: left out = the default, sorting every T_s",
    "sim.i_abort": "TOML has no null: left out = the default, 20 pu peak arm current",
    "fault.i_s_pos": "TOML has no null: left out = the default, the normal P/Q references",
    "fault.internal_factor": "TOML has no null: left out = the default, the paper's "
                             "Z_eq I_s+ = 0.24 pu at 87.75 deg",
}


def _resolved_dict(sc: Scenario, signals: tuple[str, ...] | None = None,
                   allow_large: bool = False) -> dict:
    """``sc.to_dict()`` with every field, None ones included (``to_dict`` omits them)."""
    import dataclasses

    d = sc.to_dict()
    for sec in SECTIONS:
        obj = getattr(sc, sec)
        sub = d.setdefault(sec, {})
        for f in dataclasses.fields(obj):
            if getattr(obj, f.name) is None:
                if f.default is not None:  # an absent key would read back as the default
                    raise TypeError(f"cannot write '{sec}.{f.name}' = None as TOML: its "
                                    f"default is {shown(f.default)}, not None")
                sub[f.name] = None
        d[sec] = {f.name: sub[f.name] for f in dataclasses.fields(obj) if f.name in sub}
    if signals or allow_large:
        d["output"] = {}
        if signals:
            d["output"]["signals"] = list(signals)
        if allow_large:
            d["output"]["allow_large"] = True
    return d


def scenario_toml(sc: Scenario, signals: tuple[str, ...] | None = None,
                  allow_large: bool = False) -> str:
    """Return the resolved configuration as TOML (loadable by :func:`loads_scenario`).

    Every field is written; fields whose value is None (TOML has no null) as a comment line
    ``# key = none (...)``. The file has no ``base``, so an absent key takes the field's
    default, which is None for every field that can be None: reading the file back gives
    the same scenario.

    Parameters
    ----------
    sc : Scenario
        The scenario.
    signals : tuple of str, optional
        ``[output] signals`` to write.
    allow_large : bool
        Write ``[output] allow_large = true``.

    Returns
    -------
    str
    """
    from mmcsim import __version__

    head = (f"Resolved configuration written by mmcsim {__version__}.\n"
            "Every value is explicit; run it again with:  mmcsim run <this file>")
    return dumps_toml(_resolved_dict(sc, signals, allow_large), header=head,
                      comments=NONE_MEANINGS)


def write_config(sc: Scenario, folder: str | os.PathLike,
                 signals: tuple[str, ...] | None = None,
                 allow_large: bool = False) -> tuple[Path, Path]:
    """Write ``config.toml`` and ``config.json`` (the resolved configuration) into a folder.

    Both files are written atomically.

    Parameters
    ----------
    sc : Scenario
        The scenario.
    folder : path-like
        The output folder.
    signals : tuple of str, optional
        ``[output] signals``.
    allow_large : bool
        ``[output] allow_large``.

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        The TOML and JSON paths.
    """
    import json

    from mmcsim.io._atomic import write_text_atomic

    folder = Path(folder)
    d = _resolved_dict(sc, signals, allow_large)  # None values as JSON null
    p_toml = write_text_atomic(folder / "config.toml", scenario_toml(sc, signals, allow_large))
    p_json = write_text_atomic(folder / "config.json", json.dumps(d, indent=2) + "\n")
    return p_toml, p_json


_SET_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)?$")


def parse_value(text: str) -> Any:
    """Read one value typed on the command line: the one text-to-value parser.

    The text is read as a TOML value: ``1.5``, ``2``, ``true``, ``false``, ``"text"``,
    ``[0.1, 0.2]``. Text that is not a TOML value is taken as a string, so ``sag_type=D``
    works unquoted; ``False``, ``no`` or ``off`` are therefore strings, which a boolean field
    refuses (:func:`mmcsim.studies.scenario.field_value`): on the command line a boolean is
    ``true`` or ``false``.

    Parameters
    ----------
    text : str
        The value as typed.

    Returns
    -------
    object
        A TOML value (bool, int, float, str, list, table) or the text itself.

    Raises
    ------
    ValueError
        For a value the TOML reader refuses although it is TOML (nested deeper than
        :data:`TOML_MAX_DEPTH`, an integer of more than 4300 digits; :func:`parse_toml`).
    """
    val = text.strip()
    try:
        tomllib.loads(f"v = {val}")
    except tomllib.TOMLDecodeError:
        return val
    except (RecursionError, ValueError):  # too deep, an integer of > 4300 digits: below
        pass
    doc = parse_toml(f"v = {val}", "the value")  # the checks of every TOML document
    if set(doc) != {"v"}:  # "1\nx = 2": more than one value
        return val
    return doc["v"]


def parse_set_overrides(items: list[str] | None, option: str = "--set") -> dict[str, Any]:
    """Parse command-line overrides ``section.key=value`` (or top-level ``key=value``).

    Values are read by :func:`parse_value` (TOML values; other text is a string). This is the
    parser of ``mmcsim run --set``, ``mmcsim reproduce --set`` and any other ``--set``.

    Parameters
    ----------
    items : list of str or None
        The ``--set`` arguments.
    option : str
        The option name, for the messages.

    Returns
    -------
    dict
        ``{section: {key: value}}`` and ``{key: value}`` for top-level keys.

    Raises
    ------
    ValueError
        For an item without ``=``, with a key that is not ``name`` or ``section.name``, or
        with a key given before with another value.
    """
    out: dict[str, Any] = {}
    for it in items or []:
        if "=" not in it:
            raise ValueError(f"parameter '{option}' = {shown(it)} is not allowed: write "
                             "section.key=value, e.g. control.I_sum_max=0.3")
        key, val = it.split("=", 1)
        key = key.strip()
        if not _SET_KEY.match(key):
            raise ValueError(f"parameter '{option}' = {shown(it)} is not allowed: the key "
                             f"{shown(key)} must be section.key or key (letters, digits, _), e.g. "
                             "control.protection=false")
        try:
            v = parse_value(val)
        except ValueError as exc:
            raise ValueError(f"parameter '{option} {key}' = {shown(val)} is not allowed: "
                             f"{str(exc).split(': not allowed: ', 1)[-1]}") from None
        if "." in key:
            sec, name = key.split(".", 1)
            if not isinstance(out.setdefault(sec, {}), dict):
                raise ValueError(f"parameter '{option}' = {shown(it)} is not allowed: "
                                 f"{shown(sec)} was also given as a value")
            table = out[sec]
        else:
            if isinstance(out.get(key), dict):
                raise ValueError(f"parameter '{option}' = {shown(it)} is not allowed: "
                                 f"{shown(key)} is also given as a section")
            table, name = out, key
        if name in table and table[name] != v:
            raise ValueError(f"parameter '{option}' = {shown(it)} contradicts '{option} "
                             f"{key}={shown(table[name])}' given before it: give it once")
        table[name] = v
    return out

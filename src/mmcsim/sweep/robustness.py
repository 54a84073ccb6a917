r"""The robustness of each claim of the paper to the parameters the paper leaves unstated.

The paper gives the circuit (Table II), the methods and the U_diff^0DC gains, but not the AC
additive current limit or the limiter, the energy-loop bandwidths, the protection levels, the
PLL and sequence-extraction tuning, the zero-sequence feed-forward or the pseudoinverse
tolerance. Each of the paper's claims (:data:`mmcsim.studies.claims.CLAIMS`) is evaluated over
a design of experiments across plausible ranges of those parameters (:data:`PARAMETERS`, each
range stated with its reason before any run), on the sweep machinery: the 52 comparison cells
times ``n`` configurations form one :class:`~mmcsim.sweep.study.Study` with two override-set
axes (``set.config`` slowest, ``set.cell``), run with :func:`~mmcsim.sweep.runner.run_sweep`
(joblib locally, Dask on a cluster, resumable).

:func:`summarise` writes ``claims.csv`` (claim, cells, configurations, the fraction in which it
holds, the configurations where it fails) and ``configs.csv`` (every configuration with its
agreement with the paper's 52 cells), and draws ``claims.png``. Configuration ``c000`` is the
project's default; the configuration with the best agreement on half of the cells (the *fit*
cells) is reported as *fitted*, with its agreement on the other half (held out).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mmcsim.studies.claims import CLAIMS, claim_table, classify
from mmcsim.studies.outcomes import agreement
from mmcsim.studies.paper import TIMINGS, paper_scenario
from mmcsim.studies.reproduce import run_matrix
from mmcsim.sweep.study import Study


@dataclass(frozen=True)
class Parameter:
    """One unstated parameter of the design.

    Attributes
    ----------
    key : str
        Scenario key ``control.<field>`` it sets.
    kind : {"uniform", "log", "choice"}
        Sampling: uniform or log-uniform between ``lo`` and ``hi``, or one of ``choices``.
    lo, hi : float
        Range (``uniform``/``log``).
    choices : tuple
        Values (``choice``).
    reason : str
        Why this range is plausible (stated a priori).
    """

    key: str
    kind: str
    lo: float = 0.0
    hi: float = 0.0
    choices: tuple = ()
    reason: str = ""

    def value(self, u: float) -> Any:
        """The parameter value at the unit-interval coordinate ``u`` of the design.

        Parameters
        ----------
        u : float
            In [0, 1).

        Returns
        -------
        Any
        """
        if self.kind == "choice":
            return self.choices[min(int(u * len(self.choices)), len(self.choices) - 1)]
        if self.kind == "log":
            return float(self.lo * (self.hi / self.lo) ** u)
        return float(self.lo + (self.hi - self.lo) * u)


#: The files :func:`summarise` writes into the study's folder.
CLAIMS_CSV = "claims.csv"
CONFIGS_CSV = "configs.csv"
CLAIMS_FIGURE = "claims.png"

#: The unstated parameters and their plausible ranges (chosen before any run, from ratings and
#: the usual design rules of MMC control; ``docs/reproduction.md``, "Robustness").
PARAMETERS: tuple[Parameter, ...] = (
    Parameter("control.I_sum_max", "uniform", 0.2, 0.6, reason=(
        "AC additive current limit, pu of the rated current: 0.2 pu is the smallest that moves "
        "the rated vertical power of a sag, 0.6 pu loads the arms to about 1.4x their rated "
        "RMS current")),
    Parameter("control.f_E_vertical", "log", 1.0, 10.0, reason=(
        "vertical energy loops: at least a decade below the 50 Hz notch and the current "
        "loops, fast enough to act within a fault")),
    Parameter("control.f_E_horizontal", "log", 2.0, 10.0, reason="horizontal energy loops"),
    Parameter("control.f_E_total", "log", 2.0, 10.0, reason="total energy loop"),
    Parameter("control.f_pll", "log", 10.0, 40.0, reason=(
        "PLL natural frequency: tens of Hz, the usual grid-following range")),
    Parameter("control.v_sm_max", "uniform", 1.3, 1.5, reason=(
        "submodule over-voltage trip, pu of U_dc/N: the rating margin of the capacitors")),
    Parameter("control.v_arm_min", "uniform", 0.4, 0.7, reason=(
        "arm under-voltage trip, pu: below about 0.7 pu the arm cannot synthesise its "
        "reference; 0.4 pu keeps some margin to the arm's peak voltage demand")),
    Parameter("control.feedforward_zero_sequence", "choice", choices=(False, True), reason=(
        "the paper does not say whether the grid zero sequence is fed forward")),
    Parameter("control.pinv_rcond", "log", 1e-10, 0.1, reason=(
        "rank tolerance of the pseudoinverse (Methods 1 and 3), from exact to the accuracy "
        "of the methods' voltage model")),
)


def design(n: int, seed: int = 0, parameters: Sequence[Parameter] = PARAMETERS
           ) -> list[dict[str, dict]]:
    """A Latin-hypercube design of ``n`` configurations; the first is the project's default.

    Parameters
    ----------
    n : int
        Number of configurations (>= 1).
    seed : int
        Seed of the design (the same seed gives the same design).
    parameters : sequence of Parameter
        The parameters and ranges.

    Returns
    -------
    list of dict
        Scenario overrides per configuration (``{"control": {...}}``); entry 0 is ``{}``.
    """
    from scipy.stats import qmc

    if n < 1:
        raise ValueError(f"parameter 'n' = {n!r} is not allowed: must be >= 1")
    out: list[dict[str, dict]] = [{}]
    if n == 1:
        return out
    u = qmc.LatinHypercube(d=len(parameters), seed=seed).random(n - 1)
    for row in u:
        ov: dict[str, dict] = {}
        for p, x in zip(parameters, row, strict=True):
            sec, _, name = p.key.partition(".")
            ov.setdefault(sec, {})[name] = p.value(float(x))
        out.append(ov)
    return out


def cell_label(scenario: str, method: int | str) -> str:
    """Label of a comparison cell, ``"<scenario>/m<method>"``.

    Parameters
    ----------
    scenario : str
        Scenario name.
    method : int or str
        Method spec (a number, or an import path for a method of your own).

    Returns
    -------
    str
    """
    return f"{scenario}/m{method}"


def robustness_study(n_configs: int = 200, seed: int = 0, model: str = "averaged",
                     timing: str = "short", base_overrides: Mapping[str, dict] | None = None,
                     methods: tuple = (0, 1, 2, 3, 4),
                     scenarios: Sequence[str] | None = None) -> Study:
    """The study: every comparison cell under every configuration of the design.

    Parameters
    ----------
    n_configs : int
        Configurations (configuration ``c000`` is the default).
    seed : int
        Seed of the design.
    model : {"averaged", "submodule"}
        Arm model.
    timing : {"short", "paper"}
        Fault timing of the cells.
    base_overrides : mapping, optional
        Overrides applied to every cell before the configuration's (e.g. a limiter choice).
    methods : tuple of int or str
        Methods of the comparison: the paper's 0-4, whose cells the claims judge, and any
        other (Method 5, an import path) as extra cells that no claim judges.
    scenarios : sequence of str, optional
        Scenarios (default: all of the comparison; fewer only for tests).

    Returns
    -------
    Study
    """
    from mmcsim.studies.scenario import Scenario

    default = Scenario().to_dict()
    cells = {}
    for scen, m in run_matrix(list(scenarios) if scenarios else None, methods):
        d = paper_scenario(scen, m, model, timing).to_dict()
        # only what the cell changes, so that a configuration's fields are not overwritten
        ov: dict[str, Any] = {}
        for sec in ("params", "op", "control", "sim", "fault"):
            diff = {k: v for k, v in d[sec].items() if default[sec].get(k) != v}
            if sec == "fault" and diff:
                diff = dict(d["fault"])  # a fault is replaced whole
            if diff:
                ov[sec] = diff
        for sec, vals in (base_overrides or {}).items():
            ov.setdefault(sec, {}).update(vals)
        ov["name"] = scen
        cells[cell_label(scen, m)] = ov
    configs = {f"c{i:03d}": ov for i, ov in enumerate(design(n_configs, seed))}
    return Study(name="robustness", axes={"set.config": list(configs), "set.cell": list(cells)},
                 metrics=("status", "tripped", "trip_time_s", "trip_cause", "sustained_drift",
                          "peak_E_ul_rel", "peak_E_ab_rel", "drift_at_clear_rel"),
                 description=f"paper claims over {n_configs} configurations ({model}, {timing})",
                 sets={"set.config": configs, "set.cell": cells})


def _rows_by_config(table_rows: Sequence[Mapping]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for r in table_rows:
        scen, _, m = str(r["set.cell"]).partition("/m")
        row = dict(r)
        row.update(scenario=scen, method=int(m) if m.isdigit() else m)
        out.setdefault(str(r["set.config"]), []).append(row)
    return out


def _agreement_count(rows: Sequence[Mapping], t_start: float,
                     cells: set[tuple[str, int]] | None = None) -> tuple[int, int]:
    n_ok = n = 0
    for r in rows:
        if cells is not None and (r["scenario"], r["method"]) not in cells:
            continue
        a = agreement(r, r["scenario"], r["method"], t_start)
        if a["outcome_agrees"] is None:
            continue
        n += 1
        n_ok += bool(a["outcome_agrees"])
    return n_ok, n


def summarise(out_dir: str | Path, timing: str = "short", figure: bool = True) -> dict:
    """Judge every claim in every configuration of a finished robustness sweep.

    Parameters
    ----------
    out_dir : str or Path
        The sweep folder (``results.csv``, ``study.json``).
    timing : {"short", "paper"}
        The cells' timing (for the trip windows).
    figure : bool
        Draw ``claims.png``.

    Returns
    -------
    dict
        ``claims`` (rows of ``claims.csv``), ``configs`` (rows of ``configs.csv``),
        ``default`` and ``fitted`` (agreement of configuration c000 and of the fitted one).
    """
    import json

    from mmcsim.io._atomic import write_text_atomic
    from mmcsim.sweep.runner import load_results

    out = Path(out_dir)
    table = load_results(out)
    rows = table.to_dict("records") if hasattr(table, "to_dict") else list(table)
    for r in rows:
        for k, v in list(r.items()):
            if isinstance(v, float) and math.isnan(v) and k in ("tripped", "sustained_drift"):
                r[k] = False
    study = json.loads((out / "study.json").read_text())
    configs = study.get("sets", {}).get("set.config", {})
    t_start = TIMINGS[timing][0]
    by_cfg = _rows_by_config(rows)
    n_cells = len(study["axes"]["set.cell"])
    complete = {c: rs for c, rs in by_cfg.items() if len(rs) == n_cells}
    judged = {c: claim_table(rs, t_start) for c, rs in complete.items()}
    claim_rows = []
    for cl in CLAIMS:
        held = [c for c, j in judged.items() if j[cl.key]["holds"]]
        fails = sorted(c for c, j in judged.items() if j[cl.key]["holds"] is False)
        # a claim whose cells were not all run (a study on a subset of the scenarios) is not
        # judged: it neither holds nor fails
        n_judged = len(held) + len(fails)
        frac = len(held) / n_judged if n_judged else math.nan
        cells_failing: dict[str, int] = {}
        for c in fails:
            for cell in judged[c][cl.key]["failing"]:
                cells_failing[cell] = cells_failing.get(cell, 0) + 1
        worst = sorted(cells_failing.items(), key=lambda kv: -kv[1])[:6]
        claim_rows.append({
            "claim": cl.key, "text": cl.text, "outcome": cl.outcome,
            "cells": ";".join(f"{s}/m{m}" for s, m in cl.cells), "n_cells": len(cl.cells),
            "configurations": n_judged, "fraction_holds": frac,
            "verdict": classify(frac) if n_judged else "not judged (cells not run)",
            "holds_in_default": judged.get("c000", {}).get(cl.key, {}).get("holds"),
            "cells_failing_most": ";".join(f"{k} ({v})" for k, v in worst),
            "failing_configurations": ";".join(fails),
        })
    # agreement with the paper's 52 reported outcomes; the fit uses every other cell
    cells_all = sorted({(r["scenario"], r["method"]) for rs in complete.values() for r in rs
                        if isinstance(r["method"], int)})
    fit_cells = set(cells_all[0::2])
    held_cells = set(cells_all[1::2])
    cfg_rows = []
    for c, rs in sorted(complete.items()):
        tot = _agreement_count(rs, t_start)
        fit = _agreement_count(rs, t_start, fit_cells)
        hold = _agreement_count(rs, t_start, held_cells)
        cfg_rows.append({"config": c, **{f"{sec}.{k}": v for sec, d in configs.get(c, {}).items()
                                         for k, v in d.items()},
                         "agree": tot[0], "of": tot[1], "agree_fit": fit[0], "of_fit": fit[1],
                         "agree_held_out": hold[0], "of_held_out": hold[1],
                         "claims_holding": sum(bool(judged[c][k.key]["holds"]) for k in CLAIMS)})
    best = max(cfg_rows, key=lambda r: (r["agree_fit"], r["agree"]), default=None)
    default = next((r for r in cfg_rows if r["config"] == "c000"), None)
    _write_csv(out / CLAIMS_CSV, claim_rows, write_text_atomic)
    _write_csv(out / CONFIGS_CSV, cfg_rows, write_text_atomic)
    if figure and claim_rows and judged:
        _figure(out / CLAIMS_FIGURE, claim_rows, cfg_rows)
    return {"claims": claim_rows, "configs": cfg_rows, "default": default, "fitted": best}


def _write_csv(path: Path, rows: list[dict], writer) -> None:
    import io

    from mmcsim.sweep.runner import format_value

    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([format_value(r.get(k, "")) for k in cols])
    writer(path, buf.getvalue())


def _figure(path: Path, claim_rows: list[dict], cfg_rows: list[dict]) -> None:
    import matplotlib.pyplot as plt

    from mmcsim.plots import house_style, save_figure

    colors = {"holds robustly": "#4daf4a", "holds only in a region": "#ffbf00",
              "does not hold in this model": "#e41a1c"}
    with house_style():
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.8), layout="constrained",
                                      gridspec_kw={"width_ratios": [2.2, 1]})
    y = np.arange(len(claim_rows))[::-1]
    fr = [r["fraction_holds"] for r in claim_rows]
    ax.barh(y, fr, color=[colors.get(r["verdict"], "#999999") for r in claim_rows])
    for yi, r in zip(y, claim_rows, strict=True):
        mark = {True: "  default: holds", False: "  default: fails", None: ""}[
            r["holds_in_default"]]
        ax.text(1.01, yi, f"{r['fraction_holds']:.0%}{mark}", va="center", fontsize=7)
    ax.set_yticks(y, [r["text"] for r in claim_rows], fontsize=7)
    ax.set_xlim(0, 1.35)
    ax.set_xlabel(f"fraction of the {max(r['configurations'] for r in claim_rows)} "
                  "configurations in "
                  "which the claim holds")
    ax.set_title("The paper's claims across the unstated parameters")
    ag = [r["agree"] for r in cfg_rows]
    ax2.hist(ag, bins=range(min(ag), max(ag) + 2), color="#6c6c6c", align="left")
    d = next((r for r in cfg_rows if r["config"] == "c000"), None)
    if d is not None:
        ax2.axvline(d["agree"], color="#b00020", ls="--", label=f"default ({d['agree']})")
        ax2.legend(loc="upper left", fontsize=7)
    ax2.set_xlabel(f"cells agreeing with the paper (of {cfg_rows[0]['of']})")
    ax2.set_ylabel("configurations")
    ax2.set_title("Agreement with the paper's outcomes")
    save_figure(fig, path)

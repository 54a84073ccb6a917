"""``mmcsim reproduce``: the paper's comparison (:func:`mmcsim.studies.reproduce.reproduce`)."""

from __future__ import annotations

import argparse
import sys
import time

from mmcsim._text import shown
from mmcsim.cli._common import (
    EXIT_CODES_HELP,
    EXIT_FAILED,
    EXIT_OK,
    add_allow_large,
    parse_methods,
    parse_scenarios,
)

NAME = "reproduce"
HELP = "run the paper's case studies (Methods 0-4, and Method 5) and write the comparison report"
DESCRIPTION = (
    "Run the paper's case studies (Methods 0-4, and Method 5 as an extra column that is not a "
    "paper claim) in parallel and write the comparison table (comparison.csv/.md), the "
    "paper's figures and report.md into --out. Every scenario and override is checked, and "
    "the runs estimated, before the first run starts. With --robustness N it runs instead the "
    "robustness study of the paper's claims (every cell of Methods 0-4 under N configurations "
    "of the parameters the paper leaves unstated, on the sweep machinery) and writes "
    "claims.csv, configs.csv and claims.png."
)
EPILOG = (
    "example:\n  mmcsim reproduce --model averaged --scenarios ac_C,internal_C --out "
    "reproduce_out\n  mmcsim reproduce --set control.I_sum_max=0.2 --set "
    "control.protection=true\n  mmcsim reproduce --robustness 200 --jobs 2 --out robustness  "
    "# ~10,000 averaged runs\n\n" + EXIT_CODES_HELP
)


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``mmcsim reproduce``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The (sub)parser.

    Returns
    -------
    argparse.ArgumentParser
        The same parser.
    """
    p.add_argument("--out", default="reproduce_out", help="output folder")
    p.add_argument("--model", default=None, choices=("submodule", "averaged"),
                   help="arm model (default: submodule, as in the paper; averaged with "
                        "--robustness)")
    p.add_argument("--paper-timing", action="store_true",
                   help="fault at 2 s, cleared at 5 s, run to 7 s (default: 0.5/2.0/3.0 s)")
    p.add_argument("--scenarios", default=None,
                   help="comma-separated subset, e.g. ac_C,internal_C")
    p.add_argument("--methods", default="0,1,2,3,4,5",
                   help="comma-separated methods: 0-4 the paper's; 5 (joint allocation) and "
                        "import paths package.module:function of your own are extra columns, "
                        "not paper claims")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: cores)")
    p.add_argument("--no-figures", action="store_true", help="table only")
    p.add_argument("--set", action="append", default=None, metavar="SECTION.KEY=VALUE",
                   help="override for every scenario, e.g. --set control.I_sum_max=0.5 "
                        "(repeatable; booleans true/false)")
    g = p.add_argument_group("robustness study (sweep machinery)")
    g.add_argument("--robustness", type=int, nargs="?", const=200, default=None, metavar="N",
                   help="run the robustness study of the paper's claims over N configurations "
                        "(default N = 200, configuration c000 = the defaults) instead of the "
                        "comparison; Methods 0-4, --set applies to every configuration")
    g.add_argument("--seed", type=int, default=0, help="seed of the robustness design")
    g.add_argument("--backend", choices=("joblib", "serial", "dask"), default="joblib",
                   help="where the robustness runs execute")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address (implies --backend dask)")
    g.add_argument("--resume", action="store_true",
                   help="continue an interrupted robustness study in --out")
    add_allow_large(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(args: argparse.Namespace) -> int:
    """Run ``mmcsim reproduce``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (:func:`add_arguments`).

    Returns
    -------
    int
        The exit code.
    """
    from mmcsim.cli.sweep import check_run_options
    from mmcsim.config import parse_set_overrides
    from mmcsim.io.paths import check_output_folder
    from mmcsim.studies.paper import PAPER_SCENARIOS
    from mmcsim.studies.reproduce import reproduce

    methods = parse_methods(args.methods, "--methods")
    scen = parse_scenarios(args.scenarios, PAPER_SCENARIOS)
    check_run_options(args)
    overrides = parse_set_overrides(args.set)
    top = sorted(k for k, v in overrides.items() if not isinstance(v, dict))
    if top:
        raise ValueError(f"parameter '--set' with {top} is not allowed: reproduce takes "
                         "section.key=value overrides (the scenarios, methods and model are "
                         "--scenarios, --methods and --model)")
    if args.robustness is not None:
        return _robustness(args, scen, overrides, methods)
    for flag, bad in (("--seed", args.seed != 0), ("--backend", args.backend != "joblib"),
                      ("--scheduler", args.scheduler), ("--resume", args.resume)):
        if bad:
            raise ValueError(f"parameter '{flag}' is not allowed without --robustness")
    out = check_output_folder(args.out)
    t0 = time.perf_counter()
    rows = reproduce(out, model=args.model or "submodule",
                     timing="paper" if args.paper_timing else "short", scenarios=scen,
                     methods=tuple(methods), jobs=args.jobs,
                     progress=not args.quiet, figures=not args.no_figures,
                     overrides=overrides, allow_large=args.allow_large)
    n = sum(r["outcome_agrees"] is not None for r in rows)
    agree = sum(bool(r["outcome_agrees"]) for r in rows)
    print(f"mmcsim reproduce: {len(rows)} runs in {time.perf_counter() - t0:.0f} s; outcome "
          f"agreement with the paper {agree}/{n}; results in {args.out}")
    return EXIT_OK


def _robustness(args: argparse.Namespace, scenarios: list[str] | None, overrides: dict,
                methods_given: list) -> int:
    """``mmcsim reproduce --robustness N``: the claims over N configurations."""
    from mmcsim.io.paths import check_output_folder
    from mmcsim.sweep.robustness import (
        CLAIMS_CSV,
        CLAIMS_FIGURE,
        CONFIGS_CSV,
        robustness_study,
        summarise,
    )
    from mmcsim.sweep.runner import run_sweep

    n = args.robustness
    if n < 1:
        raise ValueError(f"parameter '--robustness' = {n} is not allowed: must be >= 1")
    if args.seed < 0:
        raise ValueError(f"parameter '--seed' = {args.seed} is not allowed: must be >= 0")
    methods: tuple = (0, 1, 2, 3, 4)
    if str(args.methods).replace(" ", "") != "0,1,2,3,4,5":
        given = tuple(methods_given)
        if not set(methods).issubset(given):
            raise ValueError(f"parameter '--methods' = {shown(args.methods)} is not allowed with "
                             "--robustness: the study judges the paper's claims on Methods "
                             "0-4, so it needs 0,1,2,3,4 (other methods are extra cells)")
        methods = methods + tuple(m for m in given if m not in methods)
    timing = "paper" if args.paper_timing else "short"
    model = args.model or "averaged"
    study = robustness_study(n, seed=args.seed, model=model, timing=timing,
                             base_overrides=overrides or None, scenarios=scenarios,
                             methods=methods)
    out = check_output_folder(args.out)
    t0 = time.perf_counter()
    res = run_sweep(study, out, backend=args.backend, n_jobs=args.jobs,
                    scheduler=args.scheduler, resume=args.resume, progress=not args.quiet,
                    allow_large=args.allow_large)
    s = summarise(out, timing=timing, figure=not args.no_figures)
    verdicts: dict[str, int] = {}
    for r in s["claims"]:
        verdicts[r["verdict"]] = verdicts.get(r["verdict"], 0) + 1
    d, f = s["default"], s["fitted"]
    print(f"mmcsim reproduce --robustness: {study.size} runs ({n} configurations x "
          f"{study.size // n} cells, {model}) in {time.perf_counter() - t0:.0f} s; "
          f"claims: {', '.join(f'{v} {k}' for k, v in sorted(verdicts.items()))}")
    if d is not None:
        print(f"  default configuration c000: agreement {d['agree']}/{d['of']}")
    if f is not None:
        print(f"  fitted configuration {f['config']}: agreement {f['agree']}/{f['of']}, "
              f"{f['agree_held_out']}/{f['of_held_out']} on the held-out cells")
    print(f"  results in {out} ({CLAIMS_CSV}, {CONFIGS_CSV}"
          f"{', ' + CLAIMS_FIGURE if not args.no_figures else ''})")
    if res.n_failed:
        print(f"  {res.n_failed} runs failed (outcome 'error' in results.csv); their "
              f"configurations are left out of {CLAIMS_CSV}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK

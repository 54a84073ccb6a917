"""``mmcsim compare``: the reference methods 0-5 (and any other) at one paper operating point."""

from __future__ import annotations

import argparse

from mmcsim.cli._common import EXIT_CODES_HELP, EXIT_OK

NAME = "compare"
HELP = "compare reference methods 0-5 at one paper operating point"
DESCRIPTION = "Evaluate the AC additive current reference methods 0-5 at a paper case."
EPILOG = ("examples:\n  mmcsim compare --case internal-C\n"
          "  mmcsim compare --case ac-C --method mypkg.methods:damped_ls\n\n" + EXIT_CODES_HELP)
CASES = ("internal-C", "ac-C", "rated")


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the arguments of ``mmcsim compare``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The (sub)parser.

    Returns
    -------
    argparse.ArgumentParser
        The same parser.
    """
    p.add_argument("--case", default="internal-C", choices=CASES,
                   help="operating point (default internal-C)")
    p.add_argument("--method", action="append", default=None, metavar="METHOD",
                   help="also evaluate this method (an import path package.module:function, "
                        "repeatable) through the reference-method interface")
    return p


def main(args: argparse.Namespace) -> int:
    """Run ``mmcsim compare``.

    Parameters
    ----------
    args : argparse.Namespace
        ``case``.

    Returns
    -------
    int
        The exit code.
    """
    from mmcsim.methods import method_spec
    from mmcsim.refcalc.compare import print_comparison

    extra = [method_spec(m) for m in args.method or []]
    print_comparison(case=args.case)
    for spec in extra:
        r = interface_row(spec, args.case)
        print(f"{spec}: I_sum+ {r['I_sum_p']:.4f} pu, I_sum- {r['I_sum_n']:.4f} pu, U_diff^0DC "
              f"{r['U0dc']:+.4f} pu, limited {'yes' if r['limited'] else 'no'}, singular "
              f"{'yes' if r['singular'] else 'no'}, undelivered {r['undelivered']:.2e} pu")
    return EXIT_OK


def interface_row(spec, case: str) -> dict:
    """One method at a comparison case through the reference-method interface (pu).

    The case's phasors, demand and limit (:mod:`mmcsim.refcalc.compare`, per unit on the phase
    base) are given to the method in SI as the controller would (Table II, the default
    control settings) and its answer is returned in per unit.

    Parameters
    ----------
    spec : int or str
        The method (:mod:`mmcsim.methods`).
    case : str
        ``internal-C``, ``ac-C`` or ``rated``.

    Returns
    -------
    dict
        ``I_sum_p``, ``I_sum_n`` (complex, pu), ``U0dc`` (pu; NaN if the method leaves it to
        the controller), ``limited``, ``singular``, ``undelivered`` (pu).
    """
    import numpy as np

    from mmcsim.control import ControlConfig
    from mmcsim.control.interface import method_params
    from mmcsim.methods import METHOD_INPUT, call_method, resolve_method
    from mmcsim.plant.params import MMCParams, OperatingPoint
    from mmcsim.refcalc.compare import I_MAX, P_DEMAND, operating_point
    from mmcsim.refcalc.udiff0 import udiff0_bound

    m = resolve_method(spec)
    p = MMCParams()
    op = operating_point(case)
    Ub, Ib = p.U_base, p.I_base
    inp = METHOD_INPUT.zeros()
    r = inp[0]
    for name in ("Ug_p", "Ug_n", "Ud_p", "Ud_n"):
        r[name] = getattr(op, name) * Ub
    r["Is_p"], r["Is_n"], r["Z_arm"] = op.Is_p * Ib, op.Is_n * Ib, op.Z_arm * Ub / Ib
    r["P_ul"] = P_DEMAND * Ub * Ib
    r["I_dc"] = op.I_dc * Ib
    r["I_max"] = I_MAX * Ib
    r["U0_max"] = udiff0_bound(p.U_dc, complex(r["Ud_p"]), complex(r["Ud_n"]),
                               0.05 * p.U_dc / 2, -1.0)
    r["v_sum"] = p.U_dc
    r["U_dc"], r["omega"], r["T"] = p.U_dc, p.omega, 100e-6
    cc = ControlConfig(method=spec)
    par = method_params(m, p, OperatingPoint(), cc)
    o = call_method(m, inp, par, np.zeros(m.state_size))[0]
    return {"I_sum_p": complex(o["Isum_p"]) / Ib, "I_sum_n": complex(o["Isum_n"]) / Ib,
            "U0dc": float(o["U0"]) / Ub if "U0" in m.sets else float("nan"),
            "limited": bool(o["limited"] > 0.5), "singular": bool(o["singular"] > 0.5),
            "undelivered": float(o["undelivered"]) / (Ub * Ib)}

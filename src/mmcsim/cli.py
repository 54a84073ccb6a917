"""Command-line interface: ``mmcsim <subcommand>`` (also ``python -m mmcsim``)."""

from __future__ import annotations

import argparse
import sys

from mmcsim import __version__


def _cmd_compare(args: argparse.Namespace) -> int:
    from mmcsim.refcalc.compare import print_comparison

    print_comparison(case=args.case)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with all subcommands."""
    p = argparse.ArgumentParser(
        prog="mmcsim",
        description="MMC simulation and AC additive current reference methods 0-4.",
    )
    p.add_argument("--version", action="version", version=f"mmcsim {__version__}")
    sub = p.add_subparsers(dest="command", metavar="<command>")

    pc = sub.add_parser(
        "compare",
        help="compare reference methods 0-4 at one paper operating point",
        description="Evaluate the AC additive current reference methods 0-4 at a paper case.",
        epilog="example: mmcsim compare --case internal-C",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    pc.add_argument("--case", default="internal-C", help="operating point (default internal-C)")
    pc.set_defaults(func=_cmd_compare)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``mmcsim`` command; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"mmcsim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

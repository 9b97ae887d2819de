"""The ``beermat-fmi`` command line: a thin layer over the Python API."""

from __future__ import annotations

import argparse
import json
import sys


def _check(args: argparse.Namespace) -> int:
    from beermat_fmi.model.checks import format_table, run_all
    results = run_all()
    failed = [r.name for r in results if not r.passed]
    if args.json:
        print(json.dumps({"passed": not failed, "checks": [
            {"name": r.name, "measured": r.error, "tolerance": r.tolerance,
             "at_least": r.at_least, "unit": r.unit, "passed": r.passed, "detail": r.detail}
            for r in results]}))
    else:
        print(format_table(results))
        print(f"\n{len(results) - len(failed)} of {len(results)} checks passed")
    return 1 if failed else 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="beermat-fmi",
        description="Flying spinning thin disks: CasADi models, their checks and FMI units.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    check = sub.add_parser("check", help="run the symbolic derivation checks of the models",
                           description="Run every derivation check (EOM from the Lagrangian, "
                                       "Jacobians, conservation laws, charts, effective theory) "
                                       "and print a table; exit 1 if any fails.")
    check.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    check.set_defaults(func=_check)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())

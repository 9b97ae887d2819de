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


def _build(args: argparse.Namespace) -> int:
    from beermat_fmi.fmu_build.fmu import build_all
    models = ("full", "effective") if args.model == "all" else (args.model,)
    versions = (2, 3) if args.fmi_version == "all" else (int(args.fmi_version),)
    paths = build_all(args.out, models, versions)
    if args.json:
        print(json.dumps({"fmus": [str(p) for p in paths]}))
    else:
        for path in paths:
            print(path)
    return 0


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
    build = sub.add_parser("build", help="build the FMUs (FMI 2.0 / 3.0, Model Exchange + Co-Simulation)",
                           description="Generate C from the CasADi models, compile it with the system C "
                                       "compiler and pack the FMUs BeerMat-fmi2.fmu, BeerMat-fmi3.fmu, "
                                       "BeerMatEffective-fmi2.fmu, BeerMatEffective-fmi3.fmu.")
    build.add_argument("--out", default="build", help="output folder (default: build)")
    build.add_argument("--model", choices=("full", "effective", "all"), default="all")
    build.add_argument("--fmi-version", choices=("2", "3", "all"), default="all")
    build.add_argument("--json", action="store_true", help="print the paths as one JSON object")
    build.set_defaults(func=_build)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, RuntimeError, OSError) as err:   # bad input or a failed build: a clear message
        print(f"beermat-fmi {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""The ``beermat-fmi`` command line: a thin layer over the Python API, one module per group of commands
(models: check, build; flights: simulate, predict, sweep; fits: identify, calibrate; reports: demo,
figures)."""

from __future__ import annotations

import argparse
import sys

from . import common, fits, flights, model_fits, models, reports
from .common import installed_version

#: each command's parser, in the order of --help
COMMANDS = (models.add_check, models.add_build, flights.add_simulate, flights.add_predict, flights.add_sweep,
            fits.add_identify, fits.add_calibrate, reports.add_demo, reports.add_figures)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="beermat-fmi",
        description="Flying spinning thin disks: CasADi models, their checks and FMI units.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {installed_version()}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error")
    talk = parser.add_mutually_exclusive_group()
    talk.add_argument("-q", "--quiet", action="store_true",
                      help="no notes, warnings or progress on stderr (errors only); stdout is unchanged")
    talk.add_argument("-v", "--verbose", action="store_true",
                      help="more on stderr: the FMU's own log (initialisation, chart changes, events) in simulate")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(model_fits.route(sys.argv[1:] if argv is None else argv))
    common.QUIET[0] = args.quiet
    from beermat_fmi import progress
    progress.SILENCED[0] = args.quiet
    try:
        return args.func(args)
    except (ValueError, RuntimeError, OSError, KeyError) as err:   # bad input or a failed build: a clear message
        if args.debug:
            raise
        print(f"beermat-fmi {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""The commands that report: demo (the main job) and figures (the paper's figures)."""

from __future__ import annotations

import argparse
import json

from .common import json_option


def _demo(args: argparse.Namespace) -> int:
    from beermat_fmi.demo import run_demo
    report = run_demo(args.out, build_dir=args.build)
    print(json.dumps(report) if args.json else report["text"])
    return 0


def _figures(args: argparse.Namespace) -> int:
    from beermat_fmi.figures import write_figures
    paths = write_figures(args.out)
    if args.json:
        print(json.dumps({"figures": [str(p) for p in paths]}))
    else:
        print("\n".join(map(str, paths)))
    return 0



def add_demo(sub) -> None:
    """The `demo` command's parser."""
    demo = sub.add_parser("demo", help="the main job: build, fly the paper's beer mat (ME and CS), fit, plot",
                          description="Build the FMUs if needed, fly set 1 through FMPy in ME and CS, identify "
                                      "lambda0 and lambda1 from the paper's tables, write plots into --out.")
    demo.add_argument("--out", default="out", help="folder for the plots (default: out)")
    demo.add_argument("--build", default="build", help="folder of the FMUs (default: build)")
    json_option(demo)
    demo.set_defaults(func=_demo)


def add_figures(sub) -> None:
    """The `figures` command's parser."""
    figs = sub.add_parser("figures", help="write the paper's figures (orientation experiments, lambda fit, y(t))",
                          description="The three orientation experiments of the appendix, the lambda fit to the "
                                      "paper's table and a flight's y(t) with the closed form, as PNG files.")
    figs.add_argument("--out", default="figures", help="folder for the figures (default: figures)")
    figs.add_argument("--json", action="store_true", help="print the paths as one JSON object")
    figs.set_defaults(func=_figures)

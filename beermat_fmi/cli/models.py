"""The commands on models: check (the derivation checks) and build (FMUs)."""

from __future__ import annotations

import argparse
import json

from .common import note


def _check_model(args: argparse.Namespace) -> int:
    """check --model: the model's generated C against its CasADi description."""
    from beermat_fmi.fmu_build.verify import format_checks, verify
    from beermat_fmi.runtime.fmu_files import model_reference
    checks = verify(model_reference(args.model), points=args.points, seed=args.seed, sources=args.sources)
    failed = [c.name for c in checks if not c.passed]
    if args.json:
        print(json.dumps({"passed": not failed, "model": args.model, "checks": [
            {"name": c.name, "measured": c.error, "tolerance": c.tolerance, "points": c.points, "passed": c.passed,
             "detail": c.detail} for c in checks]}))
    else:
        print(format_checks(checks))
        for c in checks:
            if c.detail and not c.points:
                print(f"note: {c.name}: {c.detail}")
        print(f"\n{len(checks) - len(failed)} of {len(checks)} checks passed"
              + (f"; failed: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


def _check(args: argparse.Namespace) -> int:
    if args.model:
        return _check_model(args)
    if args.sources:
        raise ValueError("--sources belongs to --model (the generated C of that model)")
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
    from beermat_fmi.fmu_build.fmu import build_fmu, load_interface
    from beermat_fmi.fmu_build.platforms import resolve
    from beermat_fmi.progress import bar
    models = ("full", "effective") if args.model == "all" else (args.model,)
    versions = (2, 3) if args.fmi_version == "all" else (int(args.fmi_version),)
    names = None if args.platforms is None else [n.strip() for n in args.platforms.split(",") if n.strip()]
    targets, skipped = resolve(names)          # before any work: a missing compiler is an error here
    for p in skipped:
        note(f"beermat-fmi build: skipped {p.name}: {p.missing()}")
    chosen = [p.name for p in targets]
    from beermat_fmi.runtime.fmu_files import model_reference
    units = [(load_interface(model_reference(model)), version) for model in models for version in versions]
    paths = [build_fmu(itf, version, args.out, platforms=chosen)
             for itf, version in bar(units, desc="beermat-fmi build", unit="FMU")]
    if args.json:
        print(json.dumps({"fmus": [str(p) for p in paths], "platforms": chosen,
                          "skipped": [p.name for p in skipped]}))
    else:
        for path in paths:
            print(path)
    return 0


def _model_choice(text: str) -> str:
    if text in ("full", "effective", "all") or ":" in text:
        return text
    raise argparse.ArgumentTypeError(f"{text!r}: give full, effective, all or path/to/file.py:function")



def add_check(sub) -> None:
    """The `check` command's parser."""
    check = sub.add_parser("check", help="run the symbolic derivation checks of the models",
                           description="Run every derivation check (EOM from the Lagrangian, "
                                       "Jacobians, conservation laws, charts, effective theory) "
                                       "and print a table; exit 1 if any fails.")
    check.add_argument("--model", metavar="FILE.py:function|MODULE:function|full|effective",
                       help="instead: check the model's generated C (rhs, Jacobians, directional and adjoint "
                            "derivatives, outputs, event indicators, resets, charts, initial state) against its "
                            "CasADi description at random points; exit 1 on a mismatch")
    check.add_argument("--sources", metavar="DIR", help="check these generated C sources of the model (e.g. an FMU's "
                       "sources/ folder) instead of generating them (--model)")
    check.add_argument("--points", type=int, default=20, help="random points per chart and variant (--model)")
    check.add_argument("--seed", type=int, default=0, help="seed of the random points (--model)")
    check.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    check.set_defaults(func=_check)


def add_build(sub) -> None:
    """The `build` command's parser."""
    build = sub.add_parser("build", help="build the FMUs (FMI 2.0 / 3.0, Model Exchange + Co-Simulation)",
                           description="Generate C from the CasADi models, compile it with the system C "
                                       "compiler and pack the FMUs BeerMat-fmi2.fmu, BeerMat-fmi3.fmu, "
                                       "BeerMatEffective-fmi2.fmu, BeerMatEffective-fmi3.fmu -- or those of your "
                                       "own model: --model path/to/file.py:function, where the function "
                                       "returns a beermat_fmi.fmu_build.OdeModel (writes <Id>-fmi2.fmu, "
                                       "<Id>-fmi3.fmu).")
    build.add_argument("--out", default="build", help="output folder (default: build)")
    build.add_argument("--model", default="all", type=_model_choice,
                       help="full, effective, all (default) or path/to/file.py:function (your own OdeModel)")
    build.add_argument("--fmi-version", choices=("2", "3", "all"), default="all", help="FMI version (default: both)")
    build.add_argument("--platforms", metavar="LIST",
                       help="comma-separated: linux64, win64, aarch64-linux, native (default: every platform "
                            "whose C compiler is on this machine, the native one always)")
    build.add_argument("--json", action="store_true", help="print the paths as one JSON object")
    build.set_defaults(func=_build)

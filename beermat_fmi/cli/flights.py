"""The commands that fly: simulate, predict (tau_max, a throw's tau) and sweep."""

from __future__ import annotations

import argparse
import json
import math
import sys

from beermat_fmi.model import paper

from .common import interval, json_option, note, parse_set, print_report, triple, warn


def names(text: str | None) -> list[str] | None:
    """NAME,... as a list (None for none given)."""
    return [n.strip() for n in text.split(",") if n.strip()] if text else None


def _simulate(args: argparse.Namespace) -> int:
    from beermat_fmi.runtime.simulate import check_noise, simulate
    from beermat_fmi.model.throws import parse_rpm
    interval = args.output_interval
    if args.fps is not None:
        if not (math.isfinite(args.fps) and args.fps > 0):
            raise ValueError(f"--fps must be a frame rate > 0 in 1/s, got {args.fps!r}")
        interval = 1.0 / args.fps
    check_noise(args.noise)                  # before the flight, as to_flight_csv would after it
    if args.noise and not (args.csv or args.outputs_csv):
        raise ValueError("--noise goes with --csv or --outputs-csv (the files it is added to)")
    result = simulate(args.fmu, interface=args.interface, fmi_version=int(args.fmi_version), preset=args.preset,
                      values=parse_set(args.set), stop_time=args.stop_time, output_interval=interval,
                      wind=triple(args.wind, "--wind") if args.wind else None,
                      rpm=parse_rpm(args.rpm) if args.rpm else None, until_landing=not args.after_landing,
                      log_events=args.verbose, relative_tolerance=args.tolerance, outputs=names(args.outputs))
    for _status, category, message in result.log:
        note(f"beermat-fmi simulate: FMU [{category}] {message}")
    if args.preset:
        from beermat_fmi.model import preset
        warn("simulate", [f"preset {args.preset}: {w}" for w in preset(args.preset).validity()])
    if args.csv:
        result.to_flight_csv(args.csv, noise=args.noise, seed=args.seed, after_landing=args.after_landing)
    if args.outputs_csv:
        result.to_csv(args.outputs_csv, noise=args.noise, seed=args.seed)
    if args.plot:
        result.plot(args.plot, names(args.outputs))
    summary = result.summary()
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"FMU: {summary['fmu']} ({summary['interface']})")
    if not result.is_disk:
        print(f"recorded {summary['samples']} samples up to t = {summary['stop_time']:.6g} s; "
              f"{len(summary['events'])} event(s)" + (f" at t = {', '.join(f'{e:.6g}' for e in summary['events'][:10])} s"
                                                      if summary["events"] else ""))
        for name, value in summary["final"].items():
            print(f"  {name} = {value:.6g}" if isinstance(value, float) else f"  {name} = {value}")
        return 0
    if summary["landing_time"] is None:
        print(f"did not land by t = {summary['stop_time']:.4g} s")
    else:
        print(f"landed at t = {summary['landing_time']:.4f} s at (x, y) = ({summary['landing_x']:.3f}, "
              f"{summary['landing_y']:.3f}) m")
    print("t_tilt_halved (the tilt from backspin halved): " + ("not reached in the samples"
                                                               if summary["t_tilt_halved"] is None
                                                               else f"{summary['t_tilt_halved']:.3f} s"))
    print(f"final tilt from backspin: {summary['final_tilt_deg']:.1f} deg")
    ended = "stopped at the landing" if summary["ended"] == "landing" else "the stop time"
    print(f"recorded {summary['samples']} samples up to t = {summary['stop_time']:.4g} s ({ended})")
    return 0


def _predict(args: argparse.Namespace) -> int:
    from beermat_fmi.model import Disk, preset
    from beermat_fmi.model.throws import LAUNCH_HEIGHT
    from beermat_fmi.fits.predict import PAPER_LAMBDA0, PAPER_LAMBDA1, Lambdas, fitted_lambdas, prediction, prediction_table
    if (args.v0 is None) != (args.omega0 is None):
        raise ValueError("give --v0 and --omega0 together (a throw), or neither (tau_max only)")
    if args.fit:
        if args.lambda0 is not None or args.lambda1 is not None:
            raise ValueError("give either --fit or --lambda0/--lambda1, not both")
        lambdas = fitted_lambdas(args.fit)
    elif args.lambda0 is None and args.lambda1 is None:
        lambdas = Lambdas.paper()
    else:
        lambdas = Lambdas(PAPER_LAMBDA0 if args.lambda0 is None else args.lambda0,
                          PAPER_LAMBDA1 if args.lambda1 is None else args.lambda1, source="given (no errors)")
    if args.model == "full" and (args.all or args.v0 is None and args.mass is not None):
        raise ValueError("--model full predicts the tau of one throw: give a --preset, or --v0 and --omega0")
    if args.all:
        rows = prediction_table(lambdas, args.rho)
        if args.json:
            print(json.dumps({"predictions": rows}))
        else:
            print(f"lambda0 = {lambdas.lambda0:.3g} +- {lambdas.lambda0_err:.2g} 1/s ({lambdas.source})")
            print(f"{'disk':<14}{'m / kg':>10}{'r / m':>9}{'tau_max / s':>13}{'1-sigma / s':>14}")
            for row in rows:
                print(f"{row['disk']:<14}{row['m']:>10.4g}{row['r']:>9.4g}{row['tau_max']:>13.3f}"
                      f"{interval(row['tau_max_interval']):>14}")
        return 0
    if args.mass is not None or args.radius is not None:
        if args.mass is None or args.radius is None:
            raise ValueError("give both --mass and --radius (or a --preset)")
        disk, name = Disk(m=args.mass, r=args.radius, **({} if args.thickness is None else {"d": args.thickness})), \
            "custom"
        height = LAUNCH_HEIGHT
    else:
        chosen = preset(args.preset)
        disk, name, height = chosen.disk, args.preset, chosen.throw.h
        if args.v0 is None:                       # the preset's typical throw
            args.v0, args.omega0 = chosen.throw.v0, chosen.throw.omega0
        warn("predict", [f"preset {name}: {w}" for w in chosen.validity()])
    out = prediction(disk, name, args.v0, args.omega0, lambdas, args.rho)
    if args.model == "full":
        return _predict_full(args, disk, name, height if args.height is None else args.height, out)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{name}: m = {disk.m:.4g} kg, r = {disk.r:.4g} m; lambda0 = {lambdas.lambda0:.3g} +- "
          f"{lambdas.lambda0_err:.2g}, lambda1 = {lambdas.lambda1:.3g} +- {lambdas.lambda1_err:.2g} 1/s "
          f"({lambdas.source})")
    print(f"longest stable flight tau_max = {out['tau_max']:.3f} s (1 sigma: {interval(out['tau_max_interval'])} s)")
    if args.v0 is not None:
        print(f"throw v0 = {args.v0:.3g} m/s, omega0 = {args.omega0:.3g} rad/s: lambda = {out['lambda']:.3g} +- "
              f"{out['lambda_err']:.2g} 1/s, tau = {out['tau']:.3f} s (1 sigma: {interval(out['tau_interval'])} s)")
    return 0


def _predict_full(args: argparse.Namespace, disk, name: str, height: float, effective: dict) -> int:
    """predict --model full: the throw (launched from height, m) flown by the calibrated full model, next to
    the effective theory."""
    from beermat_fmi.fits.full_predict import CalibratedCoefficients, predict_full
    coefficients = (CalibratedCoefficients.from_json(args.calibration) if args.calibration
                    else CalibratedCoefficients.shipped())
    full = predict_full(disk, args.v0, args.omega0, height, coefficients)
    out = {**full, "disk": name, "m": disk.m, "r": disk.r, "d": disk.d, "effective": effective}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{name}: m = {disk.m:.4g} kg, r = {disk.r:.4g} m, d = {disk.d:.4g} m; throw v0 = {args.v0:.3g} m/s, "
          f"omega0 = {args.omega0:.3g} rad/s from {height:.3g} m")
    print("full model (" + ", ".join(f"{n} = {v:.4g}" for n, v in coefficients.values.items())
          + f"; {coefficients.source}):")
    if full["tau"] is None:
        print(f"  {full['note']}")
    else:
        err = "" if full["tau_err"] is None else f" +- {full['tau_err']:.2g}"
        print(f"  tau = {full['tau']:.3f}{err} s (lambda = {full['lambda']:.3g} 1/s, t_i = {full['t_i']:.3f} s; the "
              "error from the coefficients' covariance)")
    print(f"effective theory (lambda0 = {effective['lambda0']:.3g} +- {effective['lambda0_err']:.2g}, lambda1 = "
          f"{effective['lambda1']:.3g} +- {effective['lambda1_err']:.2g} 1/s): tau = {effective['tau']:.3f} +- "
          f"{effective['tau_err']:.2g} s")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    import numpy as np
    from beermat_fmi.runtime.sweep import (check_table_path, grid_throws, orientation_throws, parse_vary, summary, sweep,
                                           table_throws, vary_throws, write_table)
    if sum(bool(x) for x in (args.grid, args.vary, args.table)) > 1:
        raise ValueError("give one of --grid, --vary and --table")
    if args.vary:
        throws = vary_throws(dict(parse_vary(v) for v in args.vary))
    elif args.table:
        throws = table_throws(args.table)
    elif args.grid:
        try:
            (v_lo, v_hi, nv), (w_lo, w_hi, nw) = ([float(x) for x in part.split(":")] for part in args.grid.split(","))
        except ValueError:
            raise ValueError(f"--grid takes V0MIN:V0MAX:N,W0MIN:W0MAX:N, got {args.grid!r}") from None
        throws = grid_throws(np.linspace(v_lo, v_hi, int(nv)), np.linspace(w_lo, w_hi, int(nw)))
    else:
        throws = orientation_throws(args.orientations, args.seed)
    common = parse_set(args.set)
    if args.no_floor:
        common["floor"] = "false"
    if args.out:
        check_table_path(args.out)                 # before the work: a table that cannot be written
    rows = sweep(throws, args.fmu, fmi_version=int(args.fmi_version), stop_time=args.stop_time,
                 output_interval=args.output_interval, common=common, scheduler=args.scheduler,
                 n_workers=args.workers, progress=not args.json, backend=args.backend)
    if args.out:
        write_table(rows, args.out)
    report = {**summary(rows), "out": args.out}
    if not args.out:                               # no table file: the rows themselves
        report["rows"] = rows
    if args.json:
        print(json.dumps(report))
    else:
        text = {k: v for k, v in report.items() if k != "rows" and not (k in ("errors", "out") and not v)}
        if isinstance(text.get("backspin_fraction"), float):
            text["backspin_fraction"] = f"{text['backspin_fraction']:.3g}"
        print_report(args, text)
        if not args.out:
            _print_rows(rows)
    if report["failed"]:
        print(f"beermat-fmi sweep: {report['failed']} of {report['throws']} throws failed: "
              f"{'; '.join(report['errors'])}", file=sys.stderr)
        return 1
    return 0



def _print_rows(rows: list[dict], limit: int = 20) -> None:
    """The first rows of a sweep as a table (numbers to 6 digits)."""
    names = list(dict.fromkeys(k for row in rows for k in row))
    cell = {n: max(len(n), 12) for n in names}
    print("  ".join(f"{n:>{cell[n]}}" for n in names))
    for row in rows[:limit]:
        print("  ".join(f"{row.get(n):>{cell[n]}.6g}" if isinstance(row.get(n), float) else f"{str(row.get(n)):>{cell[n]}}"
                        for n in names))
    if len(rows) > limit:
        print(f"... {len(rows) - limit} more rows (--out FILE writes them all)")


def add_simulate(sub) -> None:
    """The `simulate` command's parser."""
    sim = sub.add_parser("simulate", help="fly an FMU through FMPy (CS or ME)",
                         description="Simulate an FMU (a .fmu path, or 'full' / 'effective', built on demand) "
                                     "with a preset, start values and wind; print the landing and tau.")
    sim.add_argument("fmu", nargs="?", default="full", help="a .fmu file, or full / effective (default: full)")
    sim.add_argument("--interface", choices=("cs", "me"), default="cs",
                     help="cs: Co-Simulation, the FMU's embedded solvers (default); me: Model Exchange, FMPy's solver")
    sim.add_argument("--fmi-version", choices=("2", "3"), default="3", help="FMI version of the FMU (default 3)")
    sim.add_argument("--preset", help="a disk and its typical throw: m, r, d and the launch (v0 along x, the spin, "
                     "the height); beer_mat (the paper's set 1), beer_mat_calibrated (also the full model's calibrated "
                     "c_magnus, c_lever, c_dyn, c_drag0: see 'calibrate'), playing_card, cd, frisbee, discus; --rpm and "
                     "--set override")
    sim.add_argument("--set", action="append", metavar="NAME=VALUE", help="a parameter or start value (repeatable)")
    sim.add_argument("--stop-time", type=float, default=2.0, help="s (default 2)")
    sim.add_argument("--output-interval", type=float, default=0.002, help="s (default 0.002: 500 fps)")
    sim.add_argument("--tolerance", type=float, metavar="RTOL",
                     help="the importer's relative tolerance (default the FMU's 1e-4): FMPy's CVode in Model "
                          "Exchange; the embedded solver's rtol in Co-Simulation unless --set rtol=...")
    sim.add_argument("--fps", type=float, help="sample at a camera's frame rate, 1/s (sets --output-interval)")
    sim.add_argument("--wind", metavar="WX,WY,WZ", help="constant wind, m/s")
    sim.add_argument("--rpm", metavar="UL,UR", help="treadmill settings of the shooting apparatus, rpm")
    sim.add_argument("--csv", metavar="FILE", help="write a flight file: t, x, y, z and the launch (# omega0, "
                     "# v0, # h) up to the landing, the format `identify` reads")
    sim.add_argument("--noise", type=float, default=0.0, metavar="SIGMA",
                     help="Gaussian noise on each coordinate of the --csv flight file, m (a filmed track), or on "
                          "each Float64 column of --outputs-csv (in its own units)")
    sim.add_argument("--seed", type=int, default=0, help="seed of the --noise (default 0)")
    sim.add_argument("--after-landing", action="store_true",
                     help="keep flying and recording after the landing (the disk rests on the floor)")
    sim.add_argument("--outputs-csv", metavar="FILE", help="write every output at every sample (column time)")
    sim.add_argument("--outputs", metavar="NAME,...", help="the outputs to record and plot (default: every output)")
    sim.add_argument("--plot", metavar="FILE.png",
                     help="plot the --outputs against t (a disk FMU without --outputs: x, y, z and the backspin angle)")
    sim.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    sim.set_defaults(func=_simulate)


def add_predict(sub) -> None:
    """The `predict` command's parser."""
    pred = sub.add_parser("predict", help="maximal stable flight time of a disk (effective theory)",
                          description="tau_max = log 2 / lambda(v0/omega0 -> 0) from lambda0, and tau of a throw.")
    pred.add_argument("--preset", default="beer_mat",
                      help="a disk and its typical throw (used unless --v0, --omega0): beer_mat (default), "
                           "beer_mat_calibrated, playing_card, cd, frisbee, discus")
    pred.add_argument("--mass", type=float, help="kg (with --radius, instead of a preset)")
    pred.add_argument("--radius", type=float, help="m")
    pred.add_argument("--v0", type=float, help="m/s: also lambda and tau of this throw (with --omega0)")
    pred.add_argument("--omega0", type=float, help="rad/s")
    pred.add_argument("--lambda0", type=float, help=f"1/s (default: the paper's {paper.LAMBDA0:g})")
    pred.add_argument("--lambda1", type=float, help=f"1/s (default: the paper's {paper.LAMBDA1:g})")
    pred.add_argument("--rho", type=float, default=1.25, help="air density, kg/m3")
    pred.add_argument("--fit", metavar="FIT.json",
                      help="lambda0, lambda1 from the JSON of 'identify lambda|effective --json'")
    pred.add_argument("--all", action="store_true", help="table of every preset")
    pred.add_argument("--model", choices=("effective", "full"), default="effective",
                      help="effective: the effective theory's formula (default); full: also fly the throw with "
                           "the calibrated full model (the beer_mat_calibrated preset's coefficients, or "
                           "--calibration) and fit the closed form to its y(t)")
    pred.add_argument("--calibration", metavar="CAL.json", help="coefficients from 'beermat-fmi calibrate --json' "
                      "(--model full)")
    pred.add_argument("--thickness", type=float, help="m (with --mass, --radius; default the beer mat's)")
    pred.add_argument("--height", type=float, help="launch height, m (--model full; default the preset's)")
    json_option(pred)
    pred.set_defaults(func=_predict)


def add_sweep(sub) -> None:
    """The `sweep` command's parser."""
    sw = sub.add_parser("sweep", help="many throws in parallel (Dask), one row per throw",
                        description="Throws flown by a CS FMU on a local Dask cluster or --scheduler: any FMU "
                                    "over --vary (every combination) or a --table of start values, one row per "
                                    "throw with its final outputs; a disk FMU also over random orientations (D "
                                    "uniform on the sphere, the default) or a (v0, omega0) --grid, its rows the "
                                    "landing, tilt and spin.")
    sw.add_argument("--fmu", default="full", help="a .fmu file, or full / effective (default: full)")
    sw.add_argument("--fmi-version", choices=("2", "3"), default="3", help="FMI version of the FMU (default 3)")
    sw.add_argument("--orientations", type=int, default=1000, help="number of random orientations")
    sw.add_argument("--seed", type=int, default=0, help="seed of the random orientations (default 0)")
    sw.add_argument("--grid", metavar="V0MIN:V0MAX:N,W0MIN:W0MAX:N", help="a grid over (v0, omega0) instead")
    sw.add_argument("--vary", action="append", metavar="NAME=LOW:HIGH:N",
                    help="any FMU: N values of the parameter or start value NAME (repeatable: every combination)")
    sw.add_argument("--table", metavar="FILE.csv", help="any FMU: one throw per row, the header naming the values")
    sw.add_argument("--set", action="append", metavar="NAME=VALUE", help="common start value (repeatable)")
    sw.add_argument("--no-floor", action="store_true", help="fly through z = 0")
    sw.add_argument("--stop-time", type=float, default=2.0, help="s: each throw's end (default 2)")
    sw.add_argument("--output-interval", type=float, default=None, help="s: sample to find tau (slower)")
    sw.add_argument("--workers", type=int, default=None, help="local workers (default: all cores)")
    sw.add_argument("--scheduler", help="tcp://HOST:PORT of a running Dask scheduler, or serial")
    sw.add_argument("--backend", choices=("auto", "fmpy"), default="auto",
                    help="auto or fmpy (the same: FMPy, one instance per worker; the C batch path was removed)")
    sw.add_argument("--out", metavar="FILE", help="results table, .csv or .parquet")
    json_option(sw)
    sw.set_defaults(func=_sweep)

"""The ``beermat-fmi`` command line: a thin layer over the Python API."""

from __future__ import annotations

import argparse
import json
import math
import sys


_QUIET = [False]       # -q: no notes or warnings on stderr, errors only


def _note(text: str) -> None:
    """A line for the person at the terminal (stderr; silent with -q)."""
    if not _QUIET[0]:
        print(text, file=sys.stderr)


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
    from beermat_fmi.fmu_build.fmu import build_fmu, load_interface
    from beermat_fmi.fmu_build.platforms import resolve
    from beermat_fmi.progress import bar
    models = ("full", "effective") if args.model == "all" else (args.model,)
    versions = (2, 3) if args.fmi_version == "all" else (int(args.fmi_version),)
    names = None if args.platforms is None else [n.strip() for n in args.platforms.split(",") if n.strip()]
    targets, skipped = resolve(names)          # before any work: a missing compiler is an error here
    for p in skipped:
        _note(f"beermat-fmi build: skipped {p.name}: {p.missing()}")
    chosen = [p.name for p in targets]
    from beermat_fmi.fmu_files import model_reference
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


def _version() -> str:
    """The installed distribution's version."""
    from importlib.metadata import version
    return version("beermat-fmi")


def _model_choice(text: str) -> str:
    if text in ("full", "effective", "all") or ":" in text:
        return text
    raise argparse.ArgumentTypeError(f"{text!r}: give full, effective, all or path/to/file.py:function")


def _report(args: argparse.Namespace, data: dict) -> int:
    """One JSON object with --json, else one 'key: value' line each."""
    if args.json:
        print(json.dumps(data))
    else:
        width = max(map(len, data))
        for key, value in data.items():
            print(f"{key:>{width}}: {value}")
    return 0


def _parse_set(items: list[str]) -> dict:
    values = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--set takes NAME=VALUE, got {item!r}")
        values[name.strip()] = value.strip()
    return values


def _triple(text: str, what: str) -> tuple:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise ValueError(f"{what} takes three numbers X,Y,Z, got {text!r}")
    return values


def _simulate(args: argparse.Namespace) -> int:
    from beermat_fmi.simulate import check_noise, simulate
    from beermat_fmi.throws import parse_rpm
    interval = args.output_interval
    if args.fps is not None:
        if not (math.isfinite(args.fps) and args.fps > 0):
            raise ValueError(f"--fps must be a frame rate > 0 in 1/s, got {args.fps!r}")
        interval = 1.0 / args.fps
    check_noise(args.noise)                  # before the flight, as to_flight_csv would after it
    result = simulate(args.fmu, interface=args.interface, fmi_version=int(args.fmi_version), preset=args.preset,
                      values=_parse_set(args.set), stop_time=args.stop_time, output_interval=interval,
                      wind=_triple(args.wind, "--wind") if args.wind else None,
                      rpm=parse_rpm(args.rpm) if args.rpm else None, until_landing=not args.after_landing,
                      log_events=args.verbose, relative_tolerance=args.tolerance)
    for _status, category, message in result.log:
        _note(f"beermat-fmi simulate: FMU [{category}] {message}")
    if args.preset:
        from beermat_fmi.model import preset
        _warn("simulate", [f"preset {args.preset}: {w}" for w in preset(args.preset).validity()])
    if args.csv:
        result.to_flight_csv(args.csv, noise=args.noise, seed=args.seed, after_landing=args.after_landing)
    if args.outputs_csv:
        result.to_csv(args.outputs_csv)
    if args.plot:
        result.plot(args.plot)
    summary = result.summary()
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"FMU: {summary['fmu']} ({summary['interface']})")
    if summary["landing_time"] is None:
        print(f"did not land by t = {summary['stop_time']:.4g} s")
    else:
        print(f"landed at t = {summary['landing_time']:.4f} s at (x, y) = ({summary['landing_x']:.3f}, "
              f"{summary['landing_y']:.3f}) m")
    print("tau (the tilt from backspin halved): " + ("not reached in the samples" if summary["tau"] is None
                                                     else f"{summary['tau']:.3f} s"))
    print(f"final tilt from backspin: {math.degrees(summary['final_tilt']):.1f} deg")
    ended = "stopped at the landing" if summary["ended"] == "landing" else "the stop time"
    print(f"recorded {summary['samples']} samples up to t = {summary['stop_time']:.4g} s ({ended})")
    return 0


def _interval(values) -> str:
    lo, hi = values
    return f"{lo:.3g}-{'inf' if hi is None else f'{hi:.3g}'}"


def _predict(args: argparse.Namespace) -> int:
    from beermat_fmi.model import Disk, preset
    from beermat_fmi.throws import LAUNCH_HEIGHT
    from beermat_fmi.predict import PAPER_LAMBDA0, PAPER_LAMBDA1, Lambdas, fitted_lambdas, prediction, prediction_table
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
                      f"{_interval(row['tau_max_interval']):>14}")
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
        _warn("predict", [f"preset {name}: {w}" for w in chosen.validity()])
    out = prediction(disk, name, args.v0, args.omega0, lambdas, args.rho)
    if args.model == "full":
        return _predict_full(args, disk, name, height if args.height is None else args.height, out)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{name}: m = {disk.m:.4g} kg, r = {disk.r:.4g} m; lambda0 = {lambdas.lambda0:.3g} +- "
          f"{lambdas.lambda0_err:.2g}, lambda1 = {lambdas.lambda1:.3g} +- {lambdas.lambda1_err:.2g} 1/s "
          f"({lambdas.source})")
    print(f"longest stable flight tau_max = {out['tau_max']:.3f} s (1 sigma: {_interval(out['tau_max_interval'])} s)")
    if args.v0 is not None:
        print(f"throw v0 = {args.v0:.3g} m/s, omega0 = {args.omega0:.3g} rad/s: lambda = {out['lambda']:.3g} +- "
              f"{out['lambda_err']:.2g} 1/s, tau = {out['tau']:.3f} s (1 sigma: {_interval(out['tau_interval'])} s)")
    return 0


def _predict_full(args: argparse.Namespace, disk, name: str, height: float, effective: dict) -> int:
    """predict --model full: the throw (launched from height, m) flown by the calibrated full model, next to
    the effective theory."""
    from beermat_fmi.full_predict import CalibratedCoefficients, predict_full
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
    from beermat_fmi.sweep import check_table_path, grid_throws, orientation_throws, summary, sweep, write_table
    if args.grid:
        try:
            (v_lo, v_hi, nv), (w_lo, w_hi, nw) = ([float(x) for x in part.split(":")] for part in args.grid.split(","))
        except ValueError:
            raise ValueError(f"--grid takes V0MIN:V0MAX:N,W0MIN:W0MAX:N, got {args.grid!r}") from None
        throws = grid_throws(np.linspace(v_lo, v_hi, int(nv)), np.linspace(w_lo, w_hi, int(nw)))
    else:
        throws = orientation_throws(args.orientations, args.seed)
    common = _parse_set(args.set)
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
    _report(args, report)
    if report["failed"]:
        print(f"beermat-fmi sweep: {report['failed']} of {report['throws']} throws failed: "
              f"{'; '.join(report['errors'])}", file=sys.stderr)
        return 1
    return 0


def _identify_lambda(args: argparse.Namespace) -> int:
    from beermat_fmi.identify import fit_lambda, paper_flights
    ratio, lam, err = paper_flights(args.v0_source)
    fit = fit_lambda(ratio, lam, err, weighted=args.weighted)
    if args.json:
        print(json.dumps(fit.as_dict()))
    else:
        print(f"lambda0 = {fit.lambda0:.3f} +- {fit.lambda0_err:.3f} 1/s")
        spread = f"chi2/dof {fit.rms ** 2:.2f}" if fit.weighted else f"rms {fit.rms:.3f} 1/s"
        print(f"lambda1 = {fit.lambda1:.3f} +- {fit.lambda1_err:.3f} 1/s  ({fit.n} flights, {spread}, "
              f"correlation {fit.correlation:+.2f})")
    return 0


def _read_flights(command: str, files: list[str]) -> tuple[list, dict]:
    """The flight files, each without its frames after the landing (said on stderr): (flights, report)."""
    from beermat_fmi.flightdata import read_flight, until_landing
    flights, dropped = [], {}
    for name in files:
        flight, n, landing = until_landing(read_flight(name))
        if n:
            _note(f"beermat-fmi {command}: {name}: dropped {n} frame{'s' * (n != 1)} after the landing at "
                  f"t = {landing:.4g} s")
            dropped[name] = n
        flights.append(flight)
    return flights, dropped


def _warn(command: str, warnings: list[str]) -> None:
    for w in warnings:
        _note(f"beermat-fmi {command}: warning: {w}")


def _identify_flight(args: argparse.Namespace) -> int:
    from beermat_fmi.flightdata import track_noise
    from beermat_fmi.identify import fit_flight
    (flight,), dropped = _read_flights("identify flight", [args.file])
    fit = fit_flight(flight)
    noise = track_noise(flight, flight.y)
    warnings = fit.warnings(noise)
    _warn("identify flight", warnings)
    out = {**fit.as_dict(), "dropped_frames": dropped.get(args.file, 0), "noise": noise, "warnings": warnings}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"tau = {fit.tau:.4f} +- {fit.tau_err:.4f} s, lambda = {fit.lam:.3f} +- {fit.lam_err:.3f} /s")
        print(f"t_i = {fit.t_i:.4f} +- {fit.t_i_err:.4f} s, c2 eps = {fit.c2eps:.4f} +- {fit.c2eps_err:.4f}, "
              f"sqrt(RSS/dof) = {1e3 * fit.rms:.2f} mm (noise {1e3 * noise:.2f} mm)")
        if fit.z_fit is not None:
            lo, hi = fit.z_fit["eps_interval"]
            print(f"eps = {fit.z_fit['eps']:.3f} (68 % profile interval {'0' if lo is None else f'{lo:.3f}'} to "
                  f"{'1' if hi is None else f'{hi:.3f}'}), tau_z = {fit.z_fit['tau_z']:.3g} s, "
                  f"c_rel = {fit.z_fit['c_rel']:.3g}, h = {fit.z_fit['h']:.3f} m")
    return 0


def _disk(args: argparse.Namespace):
    """The disk of --mass and --radius (the beer mat's where not given; validated)."""
    from beermat_fmi.model import Disk
    return Disk(**{k: v for k, v in (("m", args.mass), ("r", args.radius)) if v is not None})


def _identify_effective(args: argparse.Namespace) -> int:
    from beermat_fmi.progress import ipopt_iterations
    from beermat_fmi.trajectory_fit import fit_effective
    fixed = tuple(n.strip() for n in (args.fix or "").split(",") if n.strip())
    disk = _disk(args)
    flights, dropped = _read_flights("identify effective", args.files)
    with ipopt_iterations("identify effective: IPOPT iterations"):
        fit = fit_effective(flights, m=disk.m, r=disk.r, fix_c_damp_theta=not args.free_c_damp, also_fixed=fixed)
    out = {**fit.as_dict(), "dropped_frames": dropped}
    _warn("identify effective", out["warnings"])
    if args.json:
        print(json.dumps(out))
    else:
        for name, value in fit.constants.items():
            print(f"{name:>13} = {value:.5g} "
                  + ("(held fixed)" if name in fit.fixed else f"+- {fit.errors[name]:.2g}"))
        print(f"      lambda0 = {fit.lambda0:.3f} +- {fit.lambda0_err:.3f} 1/s")
        print(f"      lambda1 = {fit.lambda1:.3f} +- {fit.lambda1_err:.3f} 1/s   (rms {1e3 * fit.rms:.2f} mm)")
        print(f"         note: {fit.note}")
    return 0


def _profiled(interval) -> str:
    """'  (profile interval lo .. hi)' for a text line, '' without one."""
    if not interval:
        return ""
    return "  (profile interval " + " .. ".join("open" if v is None else f"{v:.4g}" for v in interval) + ")"


def _identify_full(args: argparse.Namespace) -> int:
    from beermat_fmi.full_fit import WIND_NAMES, fit_full, fmu_forward_check, profile_interval
    from beermat_fmi.progress import ipopt_iterations
    from beermat_fmi.model import FullParameters
    flights, dropped = _read_flights("identify full", args.files)
    names = [n.strip() for n in args.coefficients.split(",") if n.strip()]
    disk = _disk(args)
    base = FullParameters().replace(m=disk.m, r=disk.r)
    fitted = names + (list(WIND_NAMES) if args.wind else [])
    chosen = [] if not args.profile else fitted if args.profile == "all" else \
        [n.strip() for n in args.profile.split(",") if n.strip()]
    unknown = [n for n in chosen if n not in fitted]
    if unknown:                                    # before the work
        raise ValueError(f"--profile: {', '.join(repr(n) for n in unknown)} was not fitted; "
                         f"fitted: {', '.join(fitted)}")
    with ipopt_iterations("identify full: IPOPT iterations"):
        fit = fit_full(flights, names, base=base, laminar=args.laminar, wind=args.wind, wobble=args.wobble)
    out = fit.as_dict()
    intervals = {}
    with ipopt_iterations("identify full: profiles, IPOPT iterations"):
        for name in chosen:
            intervals[name] = out[f"{name}_interval"] = profile_interval(fit, flights, name)
    if args.check_fmu:
        out["fmu_check"] = fmu_forward_check(fit, flights)
    if args.json:
        print(json.dumps(out))
        return 0
    for name, value in fit.coefficients.items():
        print(f"{name:>13} = {value:.5g} +- {fit.errors[name]:.2g}" + _profiled(intervals.get(name)))
    if fit.wind:
        print("         wind = (" + ", ".join(f"{fit.wind[n]:.3g} +- {fit.wind[n + '_err']:.2g}" for n in WIND_NAMES)
              + ", 0) m/s" + "".join(f"; {n}{_profiled(intervals[n])}" for n in WIND_NAMES if n in intervals))
    print(f"sqrt(RSS/dof) = {1e3 * fit.rms:.2f} mm ({fit.iterations} iterations in {fit.chart_rounds} fit(s); "
          f"starting charts {', '.join('xyz'[c] for c in fit.charts)} by heading; laminar {fit.laminar})")
    for i, changes in enumerate(fit.chart_changes()):
        if changes:
            print(f"flight {i + 1} changes chart: "
                  + ", ".join(f"to {chart} at t = {flights[i].t[k]:.3f} s" for k, chart in changes))
    for i, check in enumerate(out.get("fmu_check", [])):
        print(f"FMU flight {i + 1}: rms against the data {1e3 * check['rms_data']:.2f} mm, "
              f"largest distance from the fit {check['max_from_fit']:.2g} m")
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from beermat_fmi.calibrate import Launch, calibrate
    from beermat_fmi.flight_tables import read_table
    from beermat_fmi.progress import bar
    rows = read_table(args.table) if args.table else None
    names = [n.strip() for n in args.coefficients.split(",") if n.strip()]
    launch = Launch(height=args.height, theta0=math.radians(args.tilt), fps=args.fps, window=args.window)
    with bar(desc="calibrate: simulated tables", unit="table") as b:
        cal = calibrate(rows, names, launch=launch, grid_points=args.grid, workers=args.workers,
                        profile=args.profile, progress=b.update)
    out = cal.as_dict()
    if args.plot:
        from beermat_fmi.figures import write_calibration_figure
        write_calibration_figure(cal, args.plot)
    _warn("calibrate", out["verdict"])
    if args.json:
        print(json.dumps(out))
        return 0

    def num(v, fmt):
        return "failed" if v is None else format(v, fmt)

    def pm(err):
        return "(on its bound, held)" if err is None else f"+- {err:.2g}"
    print(f"{'fit':>4} {'v0/w0':>6}  {'lambda measured':>16} {'calibrated':>10} {'default':>8}   "
          f"{'t_i measured':>15} {'calibrated':>10} {'default':>8}")
    print(f"{'':>4} {'m':>6}  {'1/s':>16} {'':>10} {'':>8}   {'s':>15}")
    for r in out["sets"]:
        print(f"{r['fit']:>4} {r['v0_over_omega0']:6.3f}  {r['lambda']:8.3f} +- {r['lambda_err']:5.3f} "
              f"{num(r['lambda_calibrated'], '10.3f')} {num(r['lambda_default'], '8.3f')}   "
              f"{r['t_i']:7.4f} +- {r['t_i_err']:.4f} {num(r['t_i_calibrated'], '10.4f')} "
              f"{num(r['t_i_default'], '8.4f')}")
    print("calibrated (weighted by the table's errors; errors scaled by chi2/dof):")
    for n, v in out["coefficients"].items():
        print(f"  {n:>12} = {v:.4g} {pm(out['coefficients_err'][n])}   (default "
              f"{out['default_coefficients'][n]:.4g})" + _profiled(out["coefficients_interval"].get(n)))
    print(f"  chi2/dof = {out['chi2_dof']:.3g} ({out['dof']} dof)")
    u = out["unweighted"]                                 # calibrate() above runs the unweighted fit too
    print("calibrated (unweighted lambda, as the paper fitted lambda0, lambda1): "
          + ", ".join(f"{n} = {v:.4g} {pm(u['coefficients_err'][n])}" for n, v in u["coefficients"].items())
          + f"; rms {math.sqrt(u['rss_dof']):.3g} 1/s")
    for label, fit in (("measured (the table)", out["lambda_fit_measured"]),
                       ("calibrated full model", out),
                       ("calibrated, unweighted", u["lambda_fit"]), ("default full model", out["lambda_fit_default"])):
        if fit and fit.get("lambda0") is not None:
            print(f"lambda fit, {label + ':':<24} lambda0 = {fit['lambda0']:6.2f} +- {fit['lambda0_err']:.2f}, "
                  f"lambda1 = {fit['lambda1']:6.2f} +- {fit['lambda1_err']:.2f} 1/s")
        else:
            print(f"lambda fit, {label + ':':<24} fewer than 3 flights with the closed form's shape")
    return 0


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


def _json_option(parser: argparse.ArgumentParser) -> None:
    """--json: the result as one JSON object, the last line of stdout."""
    parser.add_argument("--json", action="store_true",
                        help="print the result as one JSON object (the last line of stdout)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="beermat-fmi",
        description="Flying spinning thin disks: CasADi models, their checks and FMI units.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error")
    talk = parser.add_mutually_exclusive_group()
    talk.add_argument("-q", "--quiet", action="store_true",
                      help="no notes, warnings or progress on stderr (errors only); stdout is unchanged")
    talk.add_argument("-v", "--verbose", action="store_true",
                      help="more on stderr: the FMU's own log (initialisation, chart changes, events) in simulate")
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

    sim = sub.add_parser("simulate", help="fly an FMU through FMPy (CS or ME)",
                         description="Simulate an FMU (a .fmu path, or 'full' / 'effective', built on demand) "
                                     "with a preset, start values and wind; print the landing and tau.")
    sim.add_argument("fmu", nargs="?", default="full", help="a .fmu file, or full / effective (default: full)")
    sim.add_argument("--interface", choices=("cs", "me"), default="cs",
                     help="cs: Co-Simulation, the FMU's embedded solvers (default); me: Model Exchange, FMPy's solver")
    sim.add_argument("--fmi-version", choices=("2", "3"), default="3", help="FMI version of the FMU (default 3)")
    sim.add_argument("--preset", help="a disk and its typical throw: m, r, d and the launch (v0 along x, the spin, "
                     "the height); beer_mat (the paper's set 1), beer_mat_calibrated (also the full model's calibrated "
                     "c_magnus, c_lever, c_dyn: see 'calibrate'), playing_card, cd, frisbee, discus; --rpm and "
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
    sim.add_argument("--noise", type=float, default=0.0, metavar="METRES",
                     help="Gaussian noise on each coordinate of the --csv flight file, m (a filmed track)")
    sim.add_argument("--seed", type=int, default=0, help="seed of the --noise (default 0)")
    sim.add_argument("--after-landing", action="store_true",
                     help="keep flying and recording after the landing (the disk rests on the floor)")
    sim.add_argument("--outputs-csv", metavar="FILE", help="write every output at every sample (column time)")
    sim.add_argument("--plot", metavar="FILE.png", help="plot x, y, z and the backspin angle")
    sim.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    sim.set_defaults(func=_simulate)

    pred = sub.add_parser("predict", help="maximal stable flight time of a disk (effective theory)",
                          description="tau_max = log 2 / lambda(v0/omega0 -> 0) from lambda0, and tau of a throw.")
    pred.add_argument("--preset", default="beer_mat",
                      help="a disk and its typical throw (used unless --v0, --omega0): beer_mat (default), "
                           "beer_mat_calibrated, playing_card, cd, frisbee, discus")
    pred.add_argument("--mass", type=float, help="kg (with --radius, instead of a preset)")
    pred.add_argument("--radius", type=float, help="m")
    pred.add_argument("--v0", type=float, help="m/s: also lambda and tau of this throw (with --omega0)")
    pred.add_argument("--omega0", type=float, help="rad/s")
    pred.add_argument("--lambda0", type=float, help="1/s (default: the paper's 12.4)")
    pred.add_argument("--lambda1", type=float, help="1/s (default: the paper's 10.7)")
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
    _json_option(pred)
    pred.set_defaults(func=_predict)

    sw = sub.add_parser("sweep", help="many throws in parallel (Dask), one row per throw",
                        description="Random orientations (D uniform on the sphere) or a (v0, omega0) grid, "
                                    "flown by the CS FMU on a local Dask cluster or --scheduler.")
    sw.add_argument("--fmu", default="full", help="a .fmu file, or full / effective (default: full)")
    sw.add_argument("--fmi-version", choices=("2", "3"), default="3", help="FMI version of the FMU (default 3)")
    sw.add_argument("--orientations", type=int, default=1000, help="number of random orientations")
    sw.add_argument("--seed", type=int, default=0, help="seed of the random orientations (default 0)")
    sw.add_argument("--grid", metavar="V0MIN:V0MAX:N,W0MIN:W0MAX:N", help="a grid over (v0, omega0) instead")
    sw.add_argument("--set", action="append", metavar="NAME=VALUE", help="common start value (repeatable)")
    sw.add_argument("--no-floor", action="store_true", help="fly through z = 0")
    sw.add_argument("--stop-time", type=float, default=2.0, help="s: each throw's end (default 2)")
    sw.add_argument("--output-interval", type=float, default=None, help="s: sample to find tau (slower)")
    sw.add_argument("--workers", type=int, default=None, help="local workers (default: all cores)")
    sw.add_argument("--scheduler", help="tcp://HOST:PORT of a running Dask scheduler, or serial")
    sw.add_argument("--backend", choices=("auto", "batch", "fmpy"), default="auto",
                    help="batch: the FMU's own core, one C call per task (FMUs made by beermat-fmi); "
                         "fmpy: through FMPy (any FMU); auto: batch where possible")
    sw.add_argument("--out", metavar="FILE", help="results table, .csv or .parquet")
    _json_option(sw)
    sw.set_defaults(func=_sweep)

    ident = sub.add_parser("identify", help="identify constants from flight data",
                           description="identify lambda: lambda0, lambda1 from the paper's tables; identify flight: "
                                       "tau, t_i, c2 eps of one filmed flight (closed form); identify effective: the "
                                       "effective ODE's constants from several flights; identify full: chosen "
                                       "coefficients of the full model from several flights. Frames after the "
                                       "landing are dropped (and counted); warnings go to stderr.")
    isub = ident.add_subparsers(dest="what", required=True, metavar="WHAT")
    lam = isub.add_parser("lambda", help="lambda0, lambda1 from the per-flight lambda of the paper's tables")
    lam.add_argument("--v0-source", choices=("rpm", "table"), default="rpm",
                     help="v0, omega0 from the treadmill rpm (default; reproduces the paper) or the rounded table")
    lam.add_argument("--weighted", action="store_true", help="weight by the per-flight errors")
    _json_option(lam)
    lam.set_defaults(func=_identify_lambda)
    flight = isub.add_parser("flight", help="tau, t_i, c2 eps of one filmed flight (closed-form y(t))",
                             description="Fit y(t) = -c2 g eps tau t_i log(1 + exp((t - tau)/t_i)) to a flight "
                                         "file (CSV t,x,y[,z] with '# key: value' metadata, or Tracker's text "
                                         "export) by least squares (CasADi/IPOPT); errors scaled by RSS/dof.")
    flight.add_argument("file", help="the flight file")
    _json_option(flight)
    flight.set_defaults(func=_identify_flight)
    effective = isub.add_parser("effective", help="the effective ODE's constants from several flights",
                                description="Fit c_pot, c_rot, c_damp_theta, eps, c_damp_x of the effective ODE "
                                            "to the t,x,y,z samples of several flights at once (multiple shooting, "
                                            "IPOPT); each file needs '# omega0: ...' (rad/s).")
    effective.add_argument("files", nargs="+", help="flight files (each with # omega0)")
    effective.add_argument("--mass", type=float, help="kg (default: the beer mat)")
    effective.add_argument("--radius", type=float, help="m (default: the beer mat)")
    effective.add_argument("--free-c-damp", action="store_true",
                           help="estimate c_damp_theta too (poorly determined by positions; its error then "
                                "comes from the profile likelihood)")
    effective.add_argument("--fix", metavar="NAME,...",
                           help="also hold these constants at their defaults (e.g. c_pot for a single flight)")
    _json_option(effective)
    effective.set_defaults(func=_identify_effective)
    full = isub.add_parser("full", help="chosen coefficients of the full model from several flights",
                           description="Fit aerodynamic coefficients of the full 12-state model (default "
                                       "c_magnus, c_drag0, c_dyn) to the t,x,y,z samples of several flights "
                                       "(multiple shooting, IPOPT); each file needs '# omega0: ...' (rad/s).")
    full.add_argument("files", nargs="+", help="flight files (each with # omega0)")
    full.add_argument("--coefficients", default="c_magnus,c_drag0,c_dyn", metavar="NAME,...",
                      help="the coefficients to fit (any of the aerodynamic parameters)")
    full.add_argument("--mass", type=float, help="kg (default: the beer mat)")
    full.add_argument("--radius", type=float, help="m (default: the beer mat)")
    full.add_argument("--laminar", choices=("invariant", "paper"), default="invariant",
                      help="the laminar damping form: invariant (default) or paper (chart-dependent: see README)")
    full.add_argument("--wind", action="store_true",
                      help="also fit a constant horizontal wind (wind_x, wind_y, m/s) common to all flights")
    full.add_argument("--wobble", action="store_true",
                      help="also fit each flight's initial tilt rates (a wobbling throw), the spin held at "
                           "'# omega0' (then the spin omega.D itself)")
    full.add_argument("--profile", metavar="NAME,...|all",
                      help="profile-likelihood intervals of these fitted values (coefficients, wind_x, wind_y), "
                           "each refitting everything else (about a minute each)")
    full.add_argument("--check-fmu", action="store_true",
                      help="fly the result through the full-model FMU as an independent check")
    _json_option(full)
    full.set_defaults(func=_identify_full)

    cal = sub.add_parser("calibrate", help="calibrate full-model coefficients to a per-flight table (lambda, t_i)",
                         description="Throw the full model as each set of the table was thrown (the treadmills' "
                                     "v0, omega0, flat from --height), fit the closed form y(t) to its flight as "
                                     "'identify flight' does, and adjust --coefficients until the simulated lambda "
                                     "and t_i match the table's: weighted by the table's errors and, separately, "
                                     "unweighted in lambda as the paper fitted lambda0, lambda1. Prints the per-set "
                                     "comparison, the coefficients with errors, chi2/dof and the lambda0, lambda1 "
                                     "of the calibrated model. A few minutes.")
    cal.add_argument("--table", metavar="FILE",
                     help="CSV with columns fit, set, lambda_per_s, lambda_err_per_s, t_i_s, t_i_err_s, u_l_rpm, "
                          "u_r_rpm (default: the paper's tables)")
    cal.add_argument("--coefficients", default="c_magnus,c_lever,c_dyn", metavar="NAME,...",
                     help="aerodynamic coefficients to calibrate (default c_magnus,c_lever,c_dyn)")
    cal.add_argument("--height", type=float, default=0.98, help="launch height, m (default 0.98: the paper's table)")
    cal.add_argument("--tilt", type=float, default=0.0,
                     help="initial tilt of the spin axis about the flight direction, degrees (default 0: the "
                          "apparatus's horizontal guides)")
    cal.add_argument("--fps", type=float, default=500.0, help="frame rate of the simulated film, 1/s (default 500)")
    cal.add_argument("--window", type=float, help="filmed time from the launch, s (default: until the landing)")
    cal.add_argument("--grid", type=int, default=3,
                     help="start values per coefficient on the start grid (default 3; 1: start at the defaults)")
    cal.add_argument("--workers", type=int, help="processes flying the sets (default: one per core)")
    cal.add_argument("--profile", choices=("auto", "all", "none"), default="auto",
                     help="profile-likelihood intervals: auto (default) for coefficients on a bound or not "
                          "determined, all, or none")
    cal.add_argument("--plot", metavar="FILE.png", help="lambda against (v0/omega0)^2: table, default, calibrated")
    _json_option(cal)
    cal.set_defaults(func=_calibrate)

    demo = sub.add_parser("demo", help="the main job: build, fly the paper's beer mat (ME and CS), fit, plot",
                          description="Build the FMUs if needed, fly set 1 through FMPy in ME and CS, identify "
                                      "lambda0 and lambda1 from the paper's tables, write plots into --out.")
    demo.add_argument("--out", default="out", help="folder for the plots (default: out)")
    demo.add_argument("--build", default="build", help="folder of the FMUs (default: build)")
    _json_option(demo)
    demo.set_defaults(func=_demo)

    figs = sub.add_parser("figures", help="write the paper's figures (orientation experiments, lambda fit, y(t))",
                          description="The three orientation experiments of the appendix, the lambda fit to the "
                                      "paper's table and a flight's y(t) with the closed form, as PNG files.")
    figs.add_argument("--out", default="figures", help="folder for the figures (default: figures)")
    figs.add_argument("--json", action="store_true", help="print the paths as one JSON object")
    figs.set_defaults(func=_figures)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _QUIET[0] = args.quiet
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

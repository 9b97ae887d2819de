"""The commands that fit: identify (lambda, flight, effective, full) and calibrate."""

from __future__ import annotations

import argparse
import json
import math

from beermat_fmi.fits.defaults import CALIBRATION_COEFFICIENTS, FULL_FIT_COEFFICIENTS
from beermat_fmi.model import paper
from beermat_fmi.model.parameters import LAMINAR_FORMS

from .common import disk_of, json_option, profiled, read_flights, warn
from .model_fits import add_identify_model


def _identify_lambda(args: argparse.Namespace) -> int:
    from beermat_fmi.fits.identify import fit_lambda, paper_flights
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


def _identify_flight(args: argparse.Namespace) -> int:
    from beermat_fmi.fits.flightdata import track_noise
    from beermat_fmi.fits.identify import fit_flight
    (flight,), dropped = read_flights("identify flight", [args.file])
    fit = fit_flight(flight)
    noise = track_noise(flight, flight.y)
    warnings = fit.warnings(noise)
    warn("identify flight", warnings)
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


def _identify_effective(args: argparse.Namespace) -> int:
    from beermat_fmi.progress import ipopt_iterations
    from beermat_fmi.fits.trajectory_fit import fit_effective
    fixed = tuple(n.strip() for n in (args.fix or "").split(",") if n.strip())
    disk = disk_of(args)
    flights, dropped = read_flights("identify effective", args.files)
    with ipopt_iterations("identify effective: IPOPT iterations"):
        fit = fit_effective(flights, m=disk.m, r=disk.r, fix_c_damp_theta=not args.free_c_damp, also_fixed=fixed)
    out = {**fit.as_dict(), "dropped_frames": dropped}
    warn("identify effective", out["warnings"])
    if args.json:
        print(json.dumps(out))
    else:
        for name, value in fit.constants.items():
            print(f"{name:>13} = {value:.5g} " + ("(held fixed)" if name in fit.fixed else "(at a bound of its range)"
                                                   if name in fit.at_bounds else f"+- {fit.errors[name]:.2g}"))
        print(f"      lambda0 = {fit.lambda0:.3f} +- {fit.lambda0_err:.3f} 1/s")
        print(f"      lambda1 = {fit.lambda1:.3f} +- {fit.lambda1_err:.3f} 1/s   (rms {1e3 * fit.rms:.2f} mm)")
        print(f"         note: {fit.note}")
    return 0


def _identify_full(args: argparse.Namespace) -> int:
    from beermat_fmi.fits.full_fit import WIND_NAMES, fit_full, fmu_forward_check, profile_interval
    from beermat_fmi.progress import ipopt_iterations
    from beermat_fmi.model import FullParameters
    flights, dropped = read_flights("identify full", args.files)
    names = [n.strip() for n in args.coefficients.split(",") if n.strip()]
    disk = disk_of(args)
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
        print(f"{name:>13} = {value:.5g} +- {fit.errors[name]:.2g}" + profiled(intervals.get(name)))
    if fit.wind:
        print("         wind = (" + ", ".join(f"{fit.wind[n]:.3g} +- {fit.wind[n + '_err']:.2g}" for n in WIND_NAMES)
              + ", 0) m/s" + "".join(f"; {n}{profiled(intervals[n])}" for n in WIND_NAMES if n in intervals))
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
    from beermat_fmi.fits.calibrate import Launch, calibrate
    from beermat_fmi.fits.flight_tables import read_table
    from beermat_fmi.progress import bar
    rows = read_table(args.table) if args.table else None
    names = [n.strip() for n in args.coefficients.split(",") if n.strip()]
    if args.extension and args.coefficients == ",".join(CALIBRATION_COEFFICIENTS):
        from beermat_fmi.model.full import extension_parameters
        names += [n for n in extension_parameters(args.extension) if n not in names]
    launch = Launch(height=args.height, theta0=math.radians(args.tilt), fps=args.fps, window=args.window)
    with bar(desc="calibrate: simulated tables", unit="table") as b:
        cal = calibrate(rows, names, launch=launch, grid_points=args.grid, workers=args.workers,
                        profile=args.profile, validate=args.validate, extension=args.extension, progress=b.update)
    out = cal.as_dict()
    if args.plot:
        from beermat_fmi.figures import write_calibration_figure
        write_calibration_figure(cal, args.plot)
    warn("calibrate", out["verdict"])
    if args.json:
        print(json.dumps(out))
        return 0

    def num(v, fmt):
        return format("failed", f">{fmt.split('.')[0]}") if v is None else format(v, fmt)

    def pm(err):
        return "(on its bound, held)" if err is None else f"+- {err:.2g}"
    print(f"{'fit':>4} {'v0/w0':>6}  {'lambda measured':>16} {'calibrated':>10} {'default':>8}   "
          f"{'t_i measured':>15} {'calibrated':>10} {'default':>8}")
    print(f"{'':>4} {'m':>6}  {'1/s':>16} {'':>10} {'':>8}   {'s':>15}")
    for r in out["sets"]:
        print(f"{r['fit']:>4} {r['v0_over_omega0']:6.3f}  {r['lambda']:8.3f} +- {r['lambda_err']:5.3f} "
              f"{num(r['lambda_calibrated'], '10.3f')} {num(r['lambda_default'], '8.3f')}   "
              f"{r['t_i']:7.4f} +- {r['t_i_err']:.4f} {num(r['t_i_calibrated'], '10.4f')} "
              f"{num(r['t_i_default'], '8.4f')}" + ("" if r["fitted"] else "   (left out of the fit)"))
    print("calibrated (weighted by the table's errors; errors scaled by chi2/dof of the rows fitted):")
    for n, v in out["coefficients"].items():
        print(f"  {n:>12} = {v:.4g} {pm(out['coefficients_err'][n])}   (default "
              f"{out['default_coefficients'][n]:.4g})" + profiled(out["coefficients_interval"].get(n)))
    print(f"  chi2/dof = {out['chi2_dof']:.3g} ({out['dof']} dof, {len(out['rows_fitted'])} of {len(out['sets'])} rows)"
          + ("" if not out["rows_left_out"] else f"; {out['chi2_dof_all_rows']:.3g} with the rows left out counted"))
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
    if out["validation"]:
        _print_validation(out["validation"])
    return 0


def _print_validation(v: dict) -> None:
    """The leave-one-set-out table: each row predicted by the fit without its set, pulls beside the in-sample ones."""
    def pull(x):
        return f"{'-':>7}" if x is None else f"{x:+7.1f}"
    print("leave-one-set-out (each set predicted by the calibration on the other sets; pulls in the table's errors):")
    print(f"{'fit':>4} {'lambda pred':>11} {'pull':>7} {'in-sample':>9}   {'t_i pred':>8} {'pull':>7} {'in-sample':>9}")
    for e in v["rows"]:
        lam, t_i = e["lambda_predicted"], e["t_i_predicted"]
        print(f"{e['fit']:>4} {'-' if lam is None else format(lam, '.3f'):>11} {pull(e['pull_lambda'])} "
              f"{pull(e['pull_lambda_in_sample']):>9}   {'-' if t_i is None else format(t_i, '.4f'):>8} "
              f"{pull(e['pull_t_i'])} {pull(e['pull_t_i_in_sample']):>9}" + (f"   ({e['shape']})" if e["shape"] else ""))
    print(f"chi2 of the {v['residuals']} predicted values: {v['chi2_predictive']:.4g} held out, "
          f"{v['chi2_in_sample']:.4g} in sample")



def add_identify(sub) -> None:
    """The `identify` command's parser."""
    ident = sub.add_parser("identify", help="identify constants from flight data",
                           description="identify lambda: lambda0, lambda1 from the paper's tables; identify flight: "
                                       "tau, t_i, c2 eps of one filmed flight (closed form); identify effective: the "
                                       "effective ODE's constants from several flights; identify full: chosen "
                                       "coefficients of the full model from several flights. Frames after the "
                                       "landing are dropped (and counted); warnings go to stderr.")
    isub = ident.add_subparsers(dest="what", required=True, metavar="WHAT")
    add_identify_model(isub)
    lam = isub.add_parser("lambda", help="lambda0, lambda1 from the per-flight lambda of the paper's tables")
    lam.add_argument("--v0-source", choices=("rpm", "table"), default="rpm",
                     help="v0, omega0 from the treadmill rpm (default; reproduces the paper) or the rounded table")
    lam.add_argument("--weighted", action="store_true", help="weight by the per-flight errors")
    json_option(lam)
    lam.set_defaults(func=_identify_lambda)
    flight = isub.add_parser("flight", help="tau, t_i, c2 eps of one filmed flight (closed-form y(t))",
                             description="Fit y(t) = -c2 g eps tau t_i log(1 + exp((t - tau)/t_i)) to a flight "
                                         "file (CSV t,x,y[,z] with '# key: value' metadata, or Tracker's text "
                                         "export) by least squares (CasADi/IPOPT); errors scaled by RSS/dof.")
    flight.add_argument("file", help="the flight file")
    json_option(flight)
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
    json_option(effective)
    effective.set_defaults(func=_identify_effective)
    full = isub.add_parser("full", help="chosen coefficients of the full model from several flights",
                           description="Fit aerodynamic coefficients of the full 12-state model (default "
                                       "c_magnus, c_drag0, c_dyn) to the t,x,y,z samples of several flights "
                                       "(multiple shooting, IPOPT); each file needs '# omega0: ...' (rad/s).")
    full.add_argument("files", nargs="+", help="flight files (each with # omega0)")
    full.add_argument("--coefficients", default=",".join(FULL_FIT_COEFFICIENTS), metavar="NAME,...",
                      help="the coefficients to fit (any of the aerodynamic parameters)")
    full.add_argument("--mass", type=float, help="kg (default: the beer mat)")
    full.add_argument("--radius", type=float, help="m (default: the beer mat)")
    full.add_argument("--laminar", choices=LAMINAR_FORMS, default=LAMINAR_FORMS[0],
                      help="the laminar damping form: invariant (default) or paper (chart-dependent: see docs/physics.md)")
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
    json_option(full)
    full.set_defaults(func=_identify_full)


def add_calibrate(sub) -> None:
    """The `calibrate` command's parser."""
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
    cal.add_argument("--coefficients", default=",".join(CALIBRATION_COEFFICIENTS), metavar="NAME,...",
                     help=f"aerodynamic coefficients to calibrate (default {','.join(CALIBRATION_COEFFICIENTS)})")
    cal.add_argument("--height", type=float, default=paper.LAUNCH_HEIGHT,
                     help=f"launch height, m (default {paper.LAUNCH_HEIGHT:g}: the paper's table)")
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
    cal.add_argument("--extension", choices=("spin_torque",),
                     help="fly an extension of the full model (off by default; its coefficients are calibrated "
                          "too): spin_torque, the effective theory's c_rot term made a torque (c_rot)")
    cal.add_argument("--validate", action="store_true",
                     help="also predict each set by the calibration on the other sets (leave-one-set-out): "
                          "predictive pulls beside the in-sample ones (one more fit per set)")
    cal.add_argument("--plot", metavar="FILE.png", help="lambda against (v0/omega0)^2: table, default, calibrated")
    json_option(cal)
    cal.set_defaults(func=_calibrate)

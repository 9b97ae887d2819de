"""Integrator benchmark: the embedded solvers against SciPy and CasADi's CVODES, at equal accuracy.

Run: python3 benchmarks/bench_integrators.py   (a few minutes)

For each problem and accuracy level (1e-6 m, and 1e-9 m for the stiff
variant) every method runs at the loosest tolerance (rtol from 1e-3 down to
1e-13, atol = rtol/1000) whose final state is within that level of a
DOP853 rtol 1e-13 reference; it prints wall time per flight, the ratio to the
compiled default (auto), f/J evaluations, LU factorisations and, for the
compiled solvers, the share of time spent outside the f and J evaluations (times: medians of rounds).
What each row times: "compiled" the embedded solver in a C loop (no Python, no FMI); "toolkit
(ctypes)" the same solver called from Python once per flight (NativeModel.integrate); "CasADi
cvodes adams/bdf" CVODES with its right-hand side and Jacobian JIT-compiled by CasADi, called from
Python once per flight, one call per chart (the times where the chart changes found beforehand, with
the chart rule checked every 0.1 s, and given to it: it has no chart rule of its own);
"scipy" solve_ivp on the same compiled right-hand side through ctypes (Radau and BDF with CasADi's
Jacobian), its tolerance scan down to 1e-13 unless one attempt takes 20 s. The like-for-like
comparisons (the targets) are toolkit against CVODES: both called from Python once per flight.
All times are measured in the same run: compare the ratios, not the seconds.
"""

from __future__ import annotations

import argparse
import atexit
import ctypes
import os
import shutil
import tempfile
import time

import casadi as ca
import numpy as np

from beermat_fmi.model import FullParameters, InitialConditions, full_model, initial_state
from beermat_fmi.model.charts import axis_of, change_chart, select_chart
from beermat_fmi.model.scipy_flight import fly_scipy
from beermat_fmi.runtime.native import full_native

TARGET = 1e-6        # m: position error at the end, against the reference (set per problem in main)
RTOLS = [10.0 ** (-k / 2) for k in range(6, 27)]      # 1e-3 ... 1e-13, half decades
ROUNDS = 5           # a compiled flight's time: the median of this many rounds (a noisy machine's bursts left out)


def timed(fn, min_time=0.3, max_repeats=200):
    """(seconds per call, result): the median of repeated calls."""
    times, result = [], None
    start = time.perf_counter()
    while len(times) < max_repeats and (time.perf_counter() - start < min_time or len(times) < 3):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), result


class Problem:
    def __init__(self, name, params, t_end):
        self.name, self.params, self.t_end = name, params, t_end
        self.chart, self.x0 = initial_state(InitialConditions())
        self.p = params.vector()
        ref = fly_scipy(params, t_end, t_eval=np.array([0.0, t_end]), rtol=1e-13, atol=1e-15)
        self.ref = ref.position[-1]
        self.target = TARGET

    def error(self, position) -> float:
        return float(np.max(np.abs(np.asarray(position) - self.ref)))

    def reached(self, position) -> bool:
        return self.error(position) <= self.target


def compiled(problem, method):
    lib = full_native()
    for rtol in RTOLS:
        sec, x_end, stats = lib.time_flight(problem.x0, problem.p, problem.t_end, chart=problem.chart,
                                            method=method, rtol=rtol, atol=rtol * 1e-3, repeats=1)
        if problem.reached(x_end[0:3]):
            reps = max(1, int(0.3 / ROUNDS / max(sec, 1e-6)))    # the median of ROUNDS rounds of 0.06 s each
            rounds = [lib.time_flight(problem.x0, problem.p, problem.t_end, chart=problem.chart, method=method,
                                      rtol=rtol, atol=rtol * 1e-3, repeats=reps) for _ in range(ROUNDS)]
            _, x_end, stats = rounds[0]
            sec = float(np.median([r[0] for r in rounds]))
            t_f, t_j = lib.time_functions(problem.x0, problem.p, chart=problem.chart)
            inside = stats["nfev"] * t_f + stats["njev"] * t_j
            return dict(rtol=rtol, sec=sec, err=problem.error(x_end[0:3]), nfev=stats["nfev"],
                        njev=stats["njev"], nlu=stats["nlu"], outside=max(0.0, 1 - inside / sec),
                        note=f"{stats['nswitch']} switches" if method == "auto" else "")
    return None


def toolkit(problem, method):
    """The embedded solver called from Python once per flight (NativeModel.integrate through ctypes),
    given x0 and p as CVODES's integrator is: the like-with-like peer of the CVODES rows."""
    lib, t_out = full_native(), np.array([problem.t_end])
    for rtol in RTOLS:
        def flight():
            return lib.integrate(problem.x0, problem.p, t_out, chart=problem.chart, method=method, rtol=rtol,
                                atol=rtol * 1e-3)
        res = flight()
        if problem.reached(res.x[-1][0:3]):
            sec, res = timed(flight)
            s = res.stats
            return dict(rtol=rtol, sec=sec, err=problem.error(res.x[-1][0:3]), nfev=s["nfev"], njev=s["njev"],
                        nlu=s["nlu"], outside=None, note="")
    return None


def compiled_rhs():
    """(chart, x, wind, p) -> xdot: the embedded solvers' compiled right-hand side through ctypes, its
    argument arrays prepared once (SciPy's peer of the compiled solvers: the same rhs, not CasADi's VM)."""
    lib = full_native()
    fn, out = lib._lib.bm_rhs, np.empty(lib.n_x)
    dp = ctypes.POINTER(ctypes.c_double)

    def rhs(chart, x, wind, p):
        x, wind, p = (np.ascontiguousarray(a, dtype=float) for a in (x, wind, p))
        fn(chart, 0.0, x.ctypes.data_as(dp), wind.ctypes.data_as(dp), p.ctypes.data_as(dp), out.ctypes.data_as(dp))
        return out.copy()
    return rhs


SCIPY_BUDGET = 20.0      # s: the tolerance scan of one SciPy method stops after an attempt this long


def scipy_method(problem, method):
    rhs = compiled_rhs()

    def flight(rtol):
        return fly_scipy(problem.params, problem.t_end, t_eval=np.array([0.0, problem.t_end]), method=method,
                         rtol=rtol, atol=rtol * 1e-3, compiled_rhs=rhs)
    for rtol in RTOLS:
        t0 = time.perf_counter()
        f = flight(rtol)
        sec = time.perf_counter() - t0
        if problem.reached(f.position[-1]):
            if sec < 2.0:
                sec, f = timed(lambda: flight(rtol), min_time=1.0, max_repeats=5)
            return dict(rtol=rtol, sec=sec, err=problem.error(f.position[-1]), nfev=f.nfev, njev=None, nlu=None,
                        outside=None, note="compiled rhs (ctypes)")
        if sec > SCIPY_BUDGET:
            break
    return None


_JIT = []


def _jit_folder() -> str:
    """One scratch folder for CasADi's JIT files (removed at exit: CasADi deletes its files after compiling)."""
    if not _JIT:
        _JIT.append(tempfile.mkdtemp(prefix="beermat-bench-jit-"))
        atexit.register(shutil.rmtree, _JIT[0], True)
    return _JIT[0]


def _cvodes_integrators(rtol, segments, multistep="bdf"):
    """CVODES for each (chart, length) of the segments, its right-hand side and Jacobian JIT-compiled by
    CasADi (its best settings; the compiler's files in a temporary folder of their own)."""
    out, here = {}, os.getcwd()
    os.chdir(_jit_folder())
    try:
        for k, length in sorted(set(segments)):
            m = full_model(k)
            x, p = ca.SX.sym("x", 12), ca.SX.sym("p", len(FullParameters.names()))
            ode = m.rhs(x, ca.DM.zeros(3), p)
            out[k, length] = ca.integrator(
                f"cv{k}", "cvodes", {"x": x, "p": p, "ode": ode}, 0.0, length,
                {"abstol": rtol * 1e-3, "reltol": rtol, "max_num_steps": 10 ** 6,
                 "linear_multistep_method": multistep, "jit": True, "compiler": "shell",
                 "jit_options": {"flags": ["-O2"], "verbose": False}})
    finally:
        os.chdir(here)
    return out


def cvodes_flight(problem, integrators, segments):
    """CVODES once per (chart, length) segment, changing to each segment's chart at its start."""
    chart, x, stats = problem.chart, problem.x0.copy(), {"nfev": 0, "njev": 0, "nlu": 0}
    for planned, length in segments:
        if planned != chart:
            x, chart = change_chart(x, chart, planned), planned
        I = integrators[chart, length]
        x = np.array(I(x0=x, p=problem.p)["xf"]).ravel()
        st = I.stats()
        stats["nfev"] += st.get("nfevals", 0)
        stats["njev"] += st.get("njevals", 0) or st.get("nsetups", 0)
        stats["nlu"] += st.get("nlinsetups", 0)
    return x, stats


CHART_CHECK = 0.1     # s: how often the chart is checked when the segments are found


def chart_segments(problem, multistep):
    """The flight cut where its chart changes: a CVODES flight (rtol 1e-10) in chunks of CHART_CHECK
    with the chart rule checked between them, found once before any timing; the timed flights then run
    one CVODES call per chart (CVODES has no chart rule of its own, so it is given the times for free).
    [(chart, seconds)], in the order flown."""
    n = max(1, round(problem.t_end / CHART_CHECK))
    chunk = problem.t_end / n
    integrators = _cvodes_integrators(1e-10, [(k, chunk) for k in range(3)], multistep)
    chart, x, cuts, charts = problem.chart, problem.x0.copy(), [0.0], [problem.chart]
    for i in range(n):
        new = select_chart(axis_of(x, chart), chart)
        if new != chart:
            x, chart = change_chart(x, chart, new), new
            cuts.append(i * chunk)
            charts.append(chart)
        x = np.array(integrators[chart, chunk](x0=x, p=problem.p)["xf"]).ravel()
    cuts.append(problem.t_end)
    return [(k, b - a) for k, a, b in zip(charts, cuts, cuts[1:])]


def cvodes(problem, multistep="bdf"):
    segments = chart_segments(problem, multistep)
    integrators = _cvodes_integrators(RTOLS[0], segments, multistep)
    cvodes_flight(problem, integrators, segments)          # the JIT's compiler runs once, outside the timing
    note = f"{multistep}, JIT rhs, " + (f"{len(segments)} calls (chart changes given)" if len(segments) > 1
                                        else "one call")
    for rtol in RTOLS:
        integrators = _cvodes_integrators(rtol, segments, multistep)
        x, stats = cvodes_flight(problem, integrators, segments)
        if problem.reached(x[0:3]):
            sec, (x, stats) = timed(lambda: cvodes_flight(problem, integrators, segments))
            return dict(rtol=rtol, sec=sec, err=problem.error(x[0:3]), nfev=stats["nfev"], njev=stats["njev"],
                        nlu=stats["nlu"], outside=None, note=note)
    return None


def report(problem, rows):
    base = rows["compiled auto"]["sec"]
    print(f"\n== {problem.name}: end-state position error <= {problem.target:g} m against DOP853 rtol 1e-13")
    print(f"{'method':<22}{'rtol':>8}{'time/flight':>14}{'x auto':>10}{'error m':>10}{'f evals':>9}"
          f"{'J evals':>9}{'LU':>8}{'outside f,J':>13}  note")
    for name, r in rows.items():
        if r is None:
            print(f"{name:<22}  (no tolerance reached the target)")
            continue
        out = "" if r["outside"] is None else f"{100 * r['outside']:.0f} %"
        fmt = lambda v: "" if v is None else str(v)
        print(f"{name:<22}{r['rtol']:>8.0e}{r['sec'] * 1e3:>11.3f} ms{r['sec'] / base:>10.1f}{r['err']:>10.1e}"
              f"{fmt(r['nfev']):>9}{fmt(r['njev']):>9}{fmt(r['nlu']):>8}{out:>13}  {r['note']}")
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="compiled solvers and CVODES only")
    args = parser.parse_args()
    stiff_params = FullParameters().replace(c_dyn=2e4)
    problems = [Problem("paper's throw, 1.0 s", FullParameters(), 1.0),
                Problem("paper's throw, 6 s, floor ignored", FullParameters(), 6.0),
                Problem("stiff: c_dyn = 2e4 (laminar rate ~4e5 /s), 0.5 s", stiff_params, 0.5),
                Problem("stiff: c_dyn = 2e4, 0.5 s, at 1e-9 m", stiff_params, 0.5)]
    problems[3].target = 1e-9
    summary = {}
    for prob in problems:
        stiff_problem = prob.params is stiff_params
        rows = {f"compiled {m}": compiled(prob, m) for m in ("auto", "ROW23", "RODAS4", "DOPRI54")}
        rows["toolkit (ctypes) auto"] = toolkit(prob, "auto")
        rows["CasADi cvodes adams"] = cvodes(prob, "adams")
        rows["CasADi cvodes bdf"] = cvodes(prob, "bdf")
        if not args.quick:
            for m in (("Radau", "BDF") if stiff_problem else ("DOP853", "RK45")):
                rows[f"scipy {m}"] = scipy_method(prob, m)
        summary[prob.name] = report(prob, rows)
    print("\n== targets (ratios measured in this run)")
    throw = summary[problems[0].name]
    stiff = summary[problems[2].name]
    stiff9 = summary[problems[3].name]

    def ratio(rows, a, b):
        return rows[a]["sec"] / rows[b]["sec"] if rows.get(a) and rows.get(b) else float("nan")

    def best_cvodes(rows):
        return min(("CasADi cvodes adams", "CasADi cvodes bdf"), key=lambda k: rows[k]["sec"] if rows.get(k) else 1e9)
    # like with like: CVODES (JIT rhs, its faster method) and the toolkit both called from Python once per flight
    lines = [(f"{name}: best cvodes / toolkit auto (both Python)", ratio(rows, best_cvodes(rows), "toolkit (ctypes) auto"), 1)
             for name, rows in (("throw 1e-6 m", throw), ("stiff 1e-6 m", stiff), ("stiff 1e-9 m", stiff9))]
    lines += [("stiff: compiled DOPRI54 / compiled RODAS4", ratio(stiff, "compiled DOPRI54", "compiled RODAS4"), 10),
              ("stiff 1e-6 m: compiled RODAS4 / compiled auto", ratio(stiff, "compiled RODAS4", "compiled auto"), 0.9)]
    for text, value, target in lines:
        print(f"{text:<56}{value:>9.1f}x   target >= {target}x   {'met' if value >= target else 'NOT met'}")
    share = throw["compiled auto"]["outside"]
    print(f"{'paper throw: time outside f and J (compiled auto)':<56}{100 * share:>8.0f} %   target <= 50 %   "
          f"{'met' if share <= 0.5 else 'NOT met'}")


if __name__ == "__main__":
    main()

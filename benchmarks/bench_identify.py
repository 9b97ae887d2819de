"""Identification benchmark: the CasADi fits against SciPy on the same problems and data.

1. One flight, closed-form y(t): beermat_fmi.fits.identify.fit_flight (CasADi/IPOPT from two starts)
   against scipy.optimize.least_squares (one start, LM).
2. Trajectory-level fit of the effective ODE, one flight and five flights (c_pot, c_rot, eps,
   c_damp_x and each flight's initial state; c_damp_theta fixed): beermat_fmi.fits.trajectory_fit
   (multiple shooting, Gauss-Newton, IPOPT) against single shooting with scipy least_squares over
   solve_ivp (DOP853, rtol 1e-9, finite-difference Jacobian), from the same start (one flight:
   c_pot fixed too, a single decay rate cannot separate it from c_rot). Both sides are timed warm
   (median of 5) and cold: SciPy's first call in this process; CasADi's first call in a fresh
   process with an empty cache (building the NLP and compiling its segment Function with the C
   compiler). What differs besides the tool: multiple shooting (nodes every 5 samples, RK4 at
   1 ms, exact derivatives by AD, Gauss-Newton Hessian, IPOPT) against single shooting
   (adaptive DOP853, finite-difference Jacobian, trust-region least squares).
   Target: the five-flight CasADi fit >= 10x faster warm at the same optimum (lambda0 within
   0.1 sigma); the one-flight ratio is printed as well.
3. identify effective on seven flights of seven different lengths, warm (median of 5; the
   closed-form solvers, the shooting NLP and its compiled segments built by a first call): target
   under 2 s on this machine; the number of closed-form solvers built is printed (one per
   sample-count bucket, not per flight).

Run: python3 benchmarks/bench_identify.py   (a few minutes). Compare the ratios, not the seconds.
"""

import math
import time

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from beermat_fmi.fits.flightdata import FlightData
from beermat_fmi.fits.identify import fit_flight, y_start_values
from beermat_fmi.model import Disk, EffectiveConstants, EffectiveParameters, Environment
from beermat_fmi.model.parameters import in_plane_inertia
from beermat_fmi.model import effective as eff
from beermat_fmi.model.effective import y_closed_form
from beermat_fmi.fits.synthetic import effective_flights
from beermat_fmi.model.throws import rpm_to_throw
from beermat_fmi.fits import trajectory_fit as tf

THROWS = ((5000, 0), (10000, 5000), (15000, 0), (13000, 5000), (8000, 2000))
M, R, RHO, G = Disk().m, Disk().r, Environment().rho, Environment().g     # the beer mat in air
FREE = {1: ("c_rot", "eps", "c_damp_x"), 5: ("c_pot", "c_rot", "eps", "c_damp_x")}   # one throw: one decay rate


def flights(n: int, seed: int = 0, t_end: float = 0.5, throws=THROWS) -> list:
    """n synthetic flights of the effective ODE (2.5 mm noise, 500 fps); t_end one value or one per flight."""
    return effective_flights([rpm_to_throw(ul, ur) for ul, ur in throws[:n]], t_end=t_end, seed=seed)


def rhs_numpy(y, c, omega0):
    """The effective ODE in NumPy (checked against the CasADi model below)."""
    c_pot, c_rot, c_damp, eps, c_damp_x = c
    A = math.pi * R ** 2
    K = RHO * R * A / in_plane_inertia(M, R)
    vel, vt, dvt = y[3:6], y[6], y[7]
    v2 = vel @ vel
    acc = -G * np.array([0.0, -eps * math.sin(vt) * math.cos(vt), 1 - eps * math.cos(vt) ** 2]) \
        - c_damp_x * RHO * A / M * vel
    ddvt = -K * (c_pot * v2 + c_rot * A * omega0 ** 2) * math.cos(vt) - 2 * c_damp * omega0 ** 2 * dvt
    return np.concatenate([vel, acc, [dvt, ddvt]])


def scipy_single_shooting(data, start: EffectiveConstants, free: tuple):
    """least_squares over (free constants, each flight's x0 but its tilt rate) with solve_ivp."""
    c_fixed = np.array([getattr(start, n) for n in tf.CONSTANTS])
    idx = [tf.CONSTANTS.index(n) for n in free]
    problems = tf.shooting_flights(data, tf.rk4_step(M, R, RHO, G), start.c_damp_theta)
    q0 = np.concatenate([c_fixed[idx]] + [p.x0[:7] for p in problems])
    scale = np.abs(q0) + 0.1

    def residuals(qs):
        q = qs * scale
        c = c_fixed.copy()
        c[idx] = q[:len(idx)]
        out = []
        for i, p in enumerate(problems):
            x0 = np.append(q[len(idx) + 7 * i: len(idx) + 7 * i + 7], 0.0)
            sol = solve_ivp(lambda t, x: rhs_numpy(x, c, p.args[0]), (p.t[0], p.t[-1]), x0, t_eval=p.t,
                            method="DOP853", rtol=1e-9, atol=1e-11)
            if not sol.success or sol.y.shape[1] != p.t.size:
                return np.full(sum(pp.t.size * 3 for pp in problems), 1e3)
            out.append((sol.y[:3].T - p.positions).ravel())
        return np.concatenate(out)
    res = least_squares(residuals, q0 / scale, x_scale="jac", xtol=1e-10, ftol=1e-10)
    q = res.x * scale
    J = res.jac / scale
    cov = np.linalg.inv(J.T @ J) * (res.fun @ res.fun) / (res.fun.size - q.size)
    c = c_fixed.copy()
    c[idx] = q[:len(idx)]
    scale_l = 2 * math.pi / start.c_damp_theta
    ir, ip = tf.CONSTANTS.index("c_rot"), tf.CONSTANTS.index("c_pot")
    return (scale_l * c[ir], scale_l * math.sqrt(cov[free.index("c_rot"), free.index("c_rot")]),
            scale_l * c[ip], res.nfev)


def timed(f, repeats=1):
    """(median seconds over the repeats, the last result)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


_COLD = """
import sys, time
sys.path.insert(0, {bench!r})
from bench_identify import flights, FREE
from beermat_fmi.fits import trajectory_fit as tf
from beermat_fmi.model import EffectiveConstants
start = EffectiveConstants(c_pot=0.9 * EffectiveConstants().c_pot, c_rot=1.1 * EffectiveConstants().c_rot,
                           eps=0.45, c_damp_x=0.55)
data = flights({n}, seed={n})
fixed = tuple(k for k in ("c_pot", "c_rot", "eps", "c_damp_x") if k not in FREE[{n}])
t0 = time.perf_counter()
tf.fit_effective(data, start=start, also_fixed=fixed)
print(time.perf_counter() - t0)
"""


def casadi_cold(n: int) -> float:
    """Seconds of the first trajectory fit in a fresh process with an empty cache folder."""
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "BEERMAT_FMI_CACHE": cache}
        out = subprocess.run([sys.executable, "-c", _COLD.format(bench=str(Path(__file__).parent), n=n)],
                             capture_output=True, text=True, env=env, cwd=cache, check=True)
    return float(out.stdout.split()[-1])


def main():
    one = flights(1)[0]
    y = one.y
    state, c = np.array([0, 0, 1, 3, 0.2, 0.1, -0.3, 2.0]), [0.03, 0.04, 0.02, 0.5, 0.5]
    p = EffectiveParameters(omega0=60.0, constants=EffectiveConstants(*c)).vector()
    assert np.allclose(rhs_numpy(state, c, 60.0), np.array(eff.effective_model()[0](state, p)).ravel(), rtol=1e-13)

    t_cas, fit = timed(lambda: fit_flight(FlightData(one.t, None, y, None)), 5)
    q0 = y_start_values(one.t, y)
    t_sci, ref = timed(lambda: least_squares(lambda q: y_closed_form(one.t, *q) - y, q0, method="lm",
                                             xtol=1e-12, ftol=1e-12), 5)
    print(f"one flight, closed form: CasADi {t_cas * 1e3:7.1f} ms (a (tau, t_i) grid, then IPOPT from 2 starts), scipy least_squares "
          f"{t_sci * 1e3:7.1f} ms (1 start): ratio scipy/CasADi {t_sci / t_cas:.2f}; "
          f"same tau to {abs(fit.tau - ref.x[0]) / fit.tau_err:.1e} sigma")

    start = EffectiveConstants(c_pot=0.9 * EffectiveConstants().c_pot, c_rot=1.1 * EffectiveConstants().c_rot,
                               eps=0.45, c_damp_x=0.55)
    verdicts = []
    for n_flights in (1, 5):
        n = n_flights
        data = flights(n, seed=n)
        fixed = tuple(n for n in ("c_pot", "c_rot", "eps", "c_damp_x") if n not in FREE[n_flights])
        cold_ms = casadi_cold(n)
        tf.fit_effective(data, start=start, also_fixed=fixed)        # compiles the segment (cached)
        t_ms, ms = timed(lambda: tf.fit_effective(data, start=start, also_fixed=fixed), 5)
        cold_ss, _ = timed(lambda: scipy_single_shooting(data, start, FREE[n_flights]))
        t_ss, (l0, l0_err, l1, nfev) = timed(lambda: scipy_single_shooting(data, start, FREE[n_flights]), 5)
        same = abs(ms.lambda0 - l0) / ms.lambda0_err
        ratio = t_ss / t_ms
        verdicts.append((n, ratio >= 10 and same < 0.1))
        print(f"{n} flight(s), effective ODE: CasADi multiple shooting {t_ms:6.2f} s warm, {cold_ms:5.2f} s cold "
              f"({ms.iterations} iterations); scipy single shooting {t_ss:6.2f} s warm, {cold_ss:5.2f} s cold "
              f"({nfev} residual evaluations): warm ratio {ratio:5.1f}x, cold {cold_ss / cold_ms:5.1f}x "
              f"(target >= 10); lambda0 {ms.lambda0:.3f} vs {l0:.3f} ({same:.2g} sigma), "
              f"lambda1 {ms.lambda1:.3f} vs {l1:.3f}; error of lambda0 {ms.lambda0_err:.3f} vs {l0_err:.3f}")
    from beermat_fmi.fits import identify
    seven = flights(7, seed=7, t_end=[0.30, 0.34, 0.38, 0.42, 0.46, 0.50, 0.54],
                    throws=THROWS + ((6000, 1000), (9000, 3000)))
    identify._fit_functions.cache_clear()
    t_cold = time.perf_counter()
    tf.fit_effective(seven)
    t_cold = time.perf_counter() - t_cold
    t_warm, fit7 = timed(lambda: tf.fit_effective(seven), 5)
    built = identify._fit_functions.cache_info().currsize
    print(f"identify effective, seven flights of seven lengths: warm {t_warm:.2f} s (target < 2 s: "
          f"{'met' if t_warm < 2 else 'NOT met'}), first call {t_cold:.2f} s; closed-form solvers built: {built}; "
          f"lambda0 {fit7.lambda0:.2f}, lambda1 {fit7.lambda1:.2f} /s")
    five = dict(verdicts)[5]
    print(f"target (five-flight trajectory fit, CasADi >= 10x faster at the same optimum): "
          f"{'met' if five else 'NOT met'}; one flight: {'met' if dict(verdicts)[1] else 'not met'} "
          f"(a small problem: single shooting converges in a few evaluations there)")


if __name__ == "__main__":
    main()

"""Symbolic derivation checks of the models, each returning a measured error and its tolerance.

``run_all()`` runs them all (``beermat-fmi check`` prints the table); every
check is also a test. Errors are relative (max-norm) unless the name says
otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from . import effective, paper
from .charts import (chart_change, change_chart, paper_chart_change, select_chart,
                     state_from_axis)
from .rigid_body import full_model
from .lagrangian import euler_lagrange
from .paper_reference import paper_eom, paper_rhs
from .parameters import (EffectiveInitialConditions, EffectiveParameters, FullParameters,
                         InitialConditions)
from .scipy_flight import fly_scipy


@dataclass(frozen=True)
class CheckResult:
    name: str
    error: float
    tolerance: float
    at_least: bool = False   # True: the measured value must reach the tolerance (a "fact" shown)
    unit: str = ""
    detail: str = ""

    @property
    def passed(self) -> bool:
        if not math.isfinite(self.error):
            return False
        return bool(self.error >= self.tolerance if self.at_least else self.error <= self.tolerance)


def check_parameters(seed: int = 0) -> FullParameters:
    """Defaults with every optional term switched on (skin friction, a torque T)."""
    rng = np.random.default_rng(seed)
    T = rng.normal(size=3) * 1e-4
    return FullParameters().replace(c_skin=0.7, T_x=T[0], T_y=T[1], T_z=T[2])


def random_states(n: int, seed: int = 1, theta_margin: float = 0.15) -> np.ndarray:
    """n generic full-model states (12 x n), theta kept theta_margin away from 0 and pi."""
    rng = np.random.default_rng(seed)
    X = np.empty((12, n))
    X[0:3] = rng.normal(size=(3, n))
    X[3] = rng.uniform(theta_margin, math.pi - theta_margin, n)
    X[4] = rng.uniform(-math.pi, math.pi, n)
    X[5] = rng.uniform(0, 2 * math.pi, n)
    X[6:9] = rng.normal(scale=4.0, size=(3, n))
    X[9:11] = rng.normal(scale=5.0, size=(2, n))
    X[11] = rng.normal(scale=60.0, size=n)
    return X


def _rel(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


# ---- equations of motion ---------------------------------------------------

def check_lagrangian(n: int = 100) -> CheckResult:
    """EOM from the Lagrangian by AD (Euler-Lagrange) = the paper's closed-form EOM."""
    params = check_parameters()
    P = params.flat()
    par = [P["m"], P["r"], P["g"], P["T_x"], P["T_y"], P["T_z"]]
    rng = np.random.default_rng(2)
    worst = 0.0
    for k in range(3):
        el = euler_lagrange(k)
        X = random_states(n, seed=10 + k)
        for j in range(n):
            x = X[:, j]
            F = rng.normal(size=6) * np.array([0.05, 0.05, 0.05, 1e-4, 1e-4, 1e-4])
            ddq = np.array(el(x[0:6], x[6:12], F, par)).ravel()
            ref = paper_eom(x, F[0:3], F[3], F[4], F[5], P, k)[6:12]
            worst = max(worst, _rel(ddq, ref))
    return CheckResult("EOM: Euler-Lagrange by AD = paper's EOM", worst, 1e-12,
                       detail=f"{n} random states x 3 charts")


def check_model_vs_paper(n: int = 100) -> CheckResult:
    """The singularity-free CasADi rhs = the appendix's forces and EOM typed in literally."""
    params = check_parameters()
    P, p = params.flat(), params.vector()
    rng = np.random.default_rng(3)
    worst = 0.0
    for laminar in ("invariant", "paper"):
        for k in range(3):
            rhs = full_model(k, laminar).rhs
            X = random_states(n, seed=20 + k)
            for j in range(n):
                wind = rng.normal(scale=1.5, size=3)
                f = np.array(rhs(X[:, j], wind, p)).ravel()
                worst = max(worst, _rel(f, paper_rhs(X[:, j], wind, P, k, laminar)))
    return CheckResult("forces: CasADi model = appendix formulas", worst, 1e-12,
                       detail=f"{n} states x 3 charts x 2 laminar forms")


def check_jacobian(n: int = 30) -> CheckResult:
    """d f/d x by CasADi AD = central finite differences."""
    params = check_parameters()
    p = params.vector()
    wind = [0.3, -0.2, 0.1]
    worst = 0.0
    for k in range(3):
        model = full_model(k)
        X = random_states(n, seed=30 + k)
        for j in range(n):
            x = X[:, j]
            J = np.array(model.jac_x(x, wind, p))
            Jfd = np.empty_like(J)
            for i in range(12):
                h = 1e-6 * max(1.0, abs(x[i]))
                e = np.zeros(12)
                e[i] = h
                Jfd[:, i] = (np.array(model.rhs(x + e, wind, p)).ravel()
                             - np.array(model.rhs(x - e, wind, p)).ravel()) / (2 * h)
            worst = max(worst, _rel(J, Jfd))
    return CheckResult("Jacobian: AD = central differences", worst, 1e-6,
                       detail=f"{n} states x 3 charts")


def check_euler_equation(n: int = 50) -> CheckResult:
    """dL/dt along the model's rhs = the total torque (air off: the potential's T x D)."""
    params = check_parameters().without_air().replace(g=0.0)
    p = params.vector()
    P = params.flat()
    T = np.array([P["T_x"], P["T_y"], P["T_z"]])
    worst = 0.0
    for k in range(3):
        model = full_model(k)
        x = ca.SX.sym("x", 12)
        L = model.invariants(x, p)[1]
        dL = ca.Function("dL", [x], [ca.jtimes(L, x, model.rhs(x, [0, 0, 0], p))])
        X = random_states(n, seed=40 + k)
        for j in range(n):
            D = np.array(model.invariants(X[:, j], p)[3]).ravel()
            worst = max(worst, _rel(np.array(dL(X[:, j])).ravel(), np.cross(T, D)))
    return CheckResult("Euler: dL/dt = torque T x D", worst, 1e-12, detail=f"{n} states x 3 charts")


# ---- conservation laws ---------------------------------------------------

def _tumbling_start() -> tuple[int, np.ndarray]:
    D = np.array([0.3, -0.5, 0.812403840463596])
    D /= np.linalg.norm(D)
    side = np.cross(D, [0.0, 0.0, 1.0])
    omega = 5.0 * D + 20.0 * side / np.linalg.norm(side)   # wide precession cone: many charts
    return 0, state_from_axis([0, 0, 1.0], [2.0, 0.5, 1.0], D, omega, 0)


def check_conservation() -> list[CheckResult]:
    """Air off, g = 0: energy, spin and angular momentum conserved, through chart switches."""
    params = FullParameters().without_air().replace(g=0.0)
    flight = fly_scipy(params, 3.0, _tumbling_start(), rtol=1e-12, atol=1e-13)
    n_switch = len(flight.switches)
    detail = f"3 s tumbling, DOP853 rtol 1e-12, {n_switch} chart switches"
    E, spin, L = flight.energy, flight["spin"], flight.angular_momentum
    out = [
        CheckResult("vacuum, g=0: energy conserved", _rel(E, np.full_like(E, E[0])), 1e-8, detail=detail),
        CheckResult("vacuum, g=0: spin about D conserved", _rel(spin, np.full_like(spin, spin[0])), 1e-8, detail=detail),
        CheckResult("vacuum, g=0: angular momentum conserved",
                    float(np.max(np.linalg.norm(L - L[0], axis=1)) / np.linalg.norm(L[0])), 1e-8, detail=detail),
        CheckResult("vacuum, g=0: chart switches exercised", float(n_switch), 1.0, at_least=True,
                    detail="number of switches in the run above"),
    ]
    # a potential torque T: energy (with T.D) and L.T conserved
    T = np.array([0.0, 2e-4, 1e-4])
    params_T = params.replace(T_x=T[0], T_y=T[1], T_z=T[2])
    fT = fly_scipy(params_T, 3.0, _tumbling_start(), rtol=1e-12, atol=1e-13)
    LT = fT.angular_momentum @ T
    out.append(CheckResult("vacuum with torque T: energy and L.T conserved",
                           max(_rel(fT.energy, np.full_like(fT.energy, fT.energy[0])),
                               float(np.max(np.abs(LT - LT[0])) / (np.linalg.norm(fT.angular_momentum[0]) * np.linalg.norm(T)))),
                           1e-8, detail=f"{len(fT.switches)} chart switches"))
    return out


def check_parabola() -> CheckResult:
    """Air off, g on: the centre of mass flies the exact parabola."""
    params = FullParameters().without_air()
    ic = InitialConditions(theta0=1.0, phi0=0.4, dtheta0=3.0, dphi0=-2.0)
    flight = fly_scipy(params, 1.0, ic, rtol=1e-12, atol=1e-13)
    t = flight.t[:, None]
    v0 = np.array([ic.vx0, ic.vy0, ic.vz0])
    exact = np.array([ic.x0, ic.y0, ic.z0]) + v0 * t - 0.5 * params.environment.g * t ** 2 * np.array([0, 0, 1.0])
    return CheckResult("vacuum, g on: exact parabola", _rel(flight.position, exact), 1e-8)


# ---- charts ---------------------------------------------------------------

def check_chart_change(n: int = 100) -> list[CheckResult]:
    """A chart change keeps D and omega; i -> f -> i returns the state."""
    p = FullParameters().vector()
    keep, round_trip = 0.0, 0.0
    for i in range(3):
        inv_i = full_model(i).invariants
        X = random_states(n, seed=50 + i, theta_margin=0.3)
        for f in range(3):
            if f == i:
                continue
            inv_f = full_model(f).invariants
            for j in range(n):
                x = X[:, j]
                D = np.array(inv_i(x, p)[3]).ravel()
                if abs(D[f]) > 0.95:   # the target chart would be near its pole
                    continue
                y = change_chart(x, i, f)
                a, b = inv_i(x, p), inv_f(y, p)
                keep = max(keep, _rel(np.array(b[3]), np.array(a[3])), _rel(np.array(b[2]), np.array(a[2])))
                back = change_chart(y, f, i)
                dx = back - x
                dx[4] = (dx[4] + math.pi) % (2 * math.pi) - math.pi   # phi modulo 2 pi
                round_trip = max(round_trip, float(np.max(np.abs(dx)) / np.max(np.abs(x))))
    return [CheckResult("chart change keeps D and omega", keep, 1e-12, detail="all 6 chart pairs"),
            CheckResult("chart change round trip i -> f -> i", round_trip, 1e-12, detail="all 6 chart pairs")]


def check_paper_chart_algorithm(n: int = 100) -> CheckResult:
    """The paper's algorithm (angles and rates) = the geometric chart change."""
    worst = 0.0
    for i in range(3):
        X = random_states(n, seed=60 + i, theta_margin=0.3)
        for f in range(3):
            if f == i:
                continue
            for j in range(n):
                x = X[:, j]
                y = np.array(chart_change(i, f)(x)).ravel()
                if abs(math.cos(y[3])) > 0.95:
                    continue
                ref = paper_chart_change(i, f, x[3], x[4], x[9], x[10], x[11])
                ours = (y[3], y[4], y[9], y[10], y[11])
                worst = max(worst, _rel(ours, ref))
    return CheckResult("paper's chart algorithm = geometric change", worst, 1e-12,
                       detail="all 6 pairs; the paper's formulas hold as printed")


def check_chart_selection() -> CheckResult:
    """Hysteresis: a state with two equal |D_i| does not switch back and forth."""
    D = np.array([1.0, 1.0, 0.2])
    D /= np.linalg.norm(D)
    k = select_chart(D, 0)
    switches = sum(select_chart(D, k) != k for _ in range(10))
    D2 = np.array([0.9, 0.1, 0.1]) / np.linalg.norm([0.9, 0.1, 0.1])
    moved = select_chart(D2, 0)   # |D_x| > threshold: must leave chart x for y
    return CheckResult("chart selection: no chattering at equal |D_i|",
                       float(switches + (moved != 1)), 0.0)


def _axis_deviation(a, b) -> float:
    return float(np.max(np.linalg.norm(a.axis - b.axis, axis=1)))


def check_chart_invariance(t_end: float = 6.0) -> list[CheckResult]:
    """The trajectory does not depend on where charts switch (invariant form); the paper's does."""
    params = FullParameters()
    t_eval = np.linspace(0, t_end, 601)
    out = []
    for laminar in ("invariant", "paper"):
        runs = [fly_scipy(params, t_end, laminar=laminar, t_eval=t_eval, switch_threshold=th,
                    rtol=1e-11, atol=1e-13) for th in (0.6, 0.95)]
        axis = _axis_deviation(*runs)
        pos = float(np.max(np.linalg.norm(runs[0].position - runs[1].position, axis=1)))
        when = ", ".join(f"{r.switches[0][0]:.2f} s" for r in runs if r.switches)
        if laminar == "invariant":
            out.append(CheckResult("chart invariance (invariant damping): axis", axis, 1e-7,
                                   detail=f"switch at {when}; position differs {pos:.1e} m"))
            out.append(CheckResult("chart invariance (invariant damping): position", pos, 1e-7, unit="m"))
        else:
            out.append(CheckResult("chart dependence (paper's damping): axis deg",
                                   math.degrees(2 * math.asin(min(1.0, axis / 2))), 0.1,
                                   at_least=True, unit="deg", detail=f"switch at {when}"))
            out.append(CheckResult("chart dependence (paper's damping): position", pos, 0.01,
                                   at_least=True, unit="m", detail=f"over {t_end:g} s"))
    return out


# ---- lift-induced torque ---------------------------------------------------

def _flight_state(D, spin: float, chart: int = 0) -> np.ndarray:
    """A disk flying along +x, sinking slowly (air from below), axis D, spin about D."""
    D = np.asarray(D, dtype=float) / np.linalg.norm(D)
    return state_from_axis([0, 0, 1.0], [5.0, 0.0, -0.5], D, spin * D, chart)


def check_lift_torque() -> list[CheckResult]:
    """The lift torque vanishes at back/topspin and turns sidespin towards backspin (both spins)."""
    p = FullParameters().vector()
    model = full_model(0)
    scale, zero = 0.0, 0.0
    for D in ([0, -1, 0], [0, 1, 0]):    # backspin / topspin axes (either spin sign)
        for spin in (50.0, -50.0):
            M = np.array(model.aero(_flight_state(D, spin), [0, 0, 0], p)[0]).ravel()
            zero = max(zero, float(np.linalg.norm(M)))
    worst_margin = math.inf
    back_axis = np.array([0.0, -1.0, 0.0])   # -e_z x e_x
    for D in ([0, 0, 1], [0, 0, -1], [0, 0.3, 1], [0.2, -0.4, -1]):
        for spin in (50.0, -50.0):
            x = _flight_state(D, spin)
            M = np.array(model.aero(x, [0, 0, 0], p)[0]).ravel()
            scale = max(scale, float(np.linalg.norm(M)))
            # L-dot = M moves the spin axis (sign(spin) D, along L) towards backspin
            worst_margin = min(worst_margin, float(M @ back_axis) / float(np.linalg.norm(M)))
    return [CheckResult("lift torque vanishes at back- and topspin", zero / scale, 1e-14,
                        detail="|M| relative to sidespin's"),
            CheckResult("lift torque turns sidespin towards backspin", worst_margin, 0.1, at_least=True,
                        detail="min over both spins of M.b/|M| (b: backspin axis)")]


# ---- effective theory --------------------------------------------------

def check_effective_lambda() -> list[CheckResult]:
    """Closed-form lambda = slow decay rate of the tilt equation linearised about backspin."""
    _, jac, _ = effective.effective_model()
    worst, approx = 0.0, 0.0
    for v0, omega0 in ((paper.SET1_V0, paper.SET1_OMEGA0), (7.9, 148.2), (10.5, 98.8), (6.3, 177.8)):
        prm = EffectiveParameters(omega0=omega0)
        x = np.array([0, 0, 1, v0, 0, 0, -math.pi / 2, 0])
        J = np.array(jac(x, prm.vector()))[6:8, 6:8]   # tilt subsystem at frozen speed
        slow = -max(np.linalg.eigvals(J).real)
        worst = max(worst, abs(slow - effective.decay_rate(prm, v0)) / slow)
        c = prm.constants
        lam_a = effective.decay_rate_approx(c.lambda0, c.lambda1, prm.disk.m, prm.disk.r,
                                            prm.environment.rho, v0, omega0)
        approx = max(approx, abs(lam_a / slow - 1))
    return [CheckResult("effective: lambda = slow eigenvalue at backspin", worst, 1e-12),
            CheckResult("effective: overdamped approximation of lambda", approx, 0.1,
                        detail="relative deviation at the paper's sets 1, 9, 11, 8")]


def effective_y_comparison(v0: float = paper.SET1_V0, omega0: float = paper.SET1_OMEGA0,
                           h: float = paper.LAUNCH_HEIGHT) -> dict:
    """Fit the closed-form y(t) to the numerically solved effective ODE; report the difference."""
    from scipy.optimize import least_squares
    rhs, _, _ = effective.effective_model()
    prm = EffectiveParameters(omega0=omega0)
    p = prm.vector()
    ic = EffectiveInitialConditions(z0=h, vx0=v0)
    x0 = [v for _, v in ic.items()]
    t = np.linspace(0, 1.0, 501)
    sol = solve_ivp(lambda _t, y: np.array(rhs(y, p)).ravel(), (0, t[-1]), x0, t_eval=t,
                    method="DOP853", rtol=1e-10, atol=1e-12)
    y = sol.y[1]
    lam = effective.decay_rate(prm, v0)
    tau0 = effective.stable_time(lam)
    eps = prm.constants.eps

    def resid(q):
        return effective.y_closed_form(t, q[0], q[1], q[2]) - y
    fit = least_squares(resid, [tau0, 0.2 * tau0, effective.C2_HARMONIC * eps],
                        bounds=([1e-3, 1e-4, 0], [10, 10, 10]))
    rms = float(np.sqrt(np.mean(fit.fun ** 2)))
    return dict(rms=rms, y_range=float(np.ptp(y)), tau_fit=float(fit.x[0]), tau_ode=tau0,
                t_i=float(fit.x[1]), c2=float(fit.x[2] / eps))


def check_effective_y() -> CheckResult:
    r = effective_y_comparison()
    return CheckResult("effective: closed-form y(t) vs ODE (rms/range)", r["rms"] / r["y_range"], 0.05,
                       detail=f"rms {r['rms'] * 1e3:.2f} mm; fitted tau / (log 2/lambda) {r['tau_fit'] / r['tau_ode']:.3f}, "
                              f"c2 {r['c2']:.3f} (harmonic {effective.C2_HARMONIC:.3f})")


CHECKS: tuple[Callable, ...] = (
    check_lagrangian, check_model_vs_paper, check_jacobian, check_euler_equation,
    check_conservation, check_parabola, check_chart_change, check_paper_chart_algorithm,
    check_chart_selection, check_chart_invariance, check_lift_torque, check_effective_lambda,
    check_effective_y)


def run_all() -> list[CheckResult]:
    """Every check, in order."""
    results: list[CheckResult] = []
    for check in CHECKS:
        r = check()
        results.extend(r if isinstance(r, list) else [r])
    return results


def format_table(results: list[CheckResult]) -> str:
    rows = [("check", "measured", "tolerance", "result", "detail")]
    for r in results:
        tol = ("≥ " if r.at_least else "≤ ") + f"{r.tolerance:.1e}" + (f" {r.unit}" if r.unit else "")
        measured = f"{r.error:.0f}" if r.at_least and float(r.error).is_integer() else f"{r.error:.2e}"   # a count
        rows.append((r.name, measured, tol, "pass" if r.passed else "FAIL", r.detail))
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row[:4], widths)) + "  " + row[4] for row in rows]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)


__all__ = ["CheckResult", "run_all", "format_table", "CHECKS"] + [c.__name__ for c in CHECKS]

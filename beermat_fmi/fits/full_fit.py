"""Chosen coefficients of the full 12-state model fitted to trajectories (multiple shooting, IPOPT).

The paper guessed the full model's coefficients (c_magnus, c_drag0, c_dyn,
...); here any of the aerodynamic coefficients can be fitted to the (t, x, y,
z) samples of several flights, each flight with its own initial state
(position, velocity, axis; see FREE_STATE) as nuisance parameters,
started as a horizontal throw with spin omega0 (from the
metadata) about the vertical axis; optionally with a constant horizontal wind
common to all flights. The same engine as the effective theory's fit
(:mod:`beermat_fmi.fits.shooting`): RK4 steps of the CasADi model, Gauss-Newton covariance
scaled by RSS/dof.

Charts: each flight starts in the chart of its heading (x chart for a flight
along +-x: D stays far from e_x while it tilts to backspin; y chart along +-y)
and changes chart inside the fit as the FMU does, by the one chart rule
(``model.charts.select_chart``, hysteresis at SWITCH_THRESHOLD) applied at the
shooting nodes: every node carries its own chart, the continuity into a node of
another chart goes through the chart-change Function. The charts come from the
start guess flown forward, and after each fit from the fitted flight; the fit is
repeated from its result until they agree (at most CHART_ROUNDS fits). A
tumbling disk (the axis swinging through its heading) is thus fitted in
regular coordinates all the way.

:func:`fmu_forward_check` flies the fitted coefficients and initial states
through the full-model FMU (FMPy, its own embedded solver) as an independent
check: its positions must match the data to the noise and the fit's own
prediction to far below it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from beermat_fmi.fits import profiles, shooting
from beermat_fmi.fits.defaults import FULL_FIT_COEFFICIENTS
from beermat_fmi.model.charts import (axis_of, change_chart, chart_change, select_chart, state_from_axis,
                                      z_chart_initial_conditions)
from beermat_fmi.model.full import INPUT_NAMES, PARAMETER_NAMES, STATE_NAMES, full_model, laminar_form
from beermat_fmi.model.parameters import Aerodynamics, FullParameters

FITTABLE = Aerodynamics.field_names()
DEFAULT_COEFFICIENTS = FULL_FIT_COEFFICIENTS
#: fitted initial-state components: position, velocity and axis. Held: psi (no force depends on
#: it); the tilt rates p_theta, p_phi at 0 (a throw without wobble) and the spin p_psi at omega0
#: from the metadata (as in the effective fit): positions do not determine them (Gauss-Newton
#: singular values 1e-4 ... 1e-6 of the largest on 0.5 s flights) and the spin trades off
#: against c_magnus
FREE_STATE = np.array([name not in ("psi", "p_theta", "p_phi", "p_psi") for name in STATE_NAMES])
#: wobble=True: all three angle rates fitted (a throw that starts wobbling), the spin omega.D held at
#: omega0 by an equality constraint on the initial state ('# omega0' is then the spin omega.D itself)
FREE_STATE_WOBBLE = np.array([name != "psi" for name in STATE_NAMES])
WOBBLE_MAX_ITER = 600      # the free rates make the problem harder (the fast nutation): more iterations
#: a constant horizontal wind (m/s), fitted with wind=True, within +- WIND_BOUND
WIND_NAMES = ("wind_x", "wind_y")
WIND_BOUND = 30.0
#: fits at most, each from the last one's result, until the charts along the fitted flights are the rule's
CHART_ROUNDS = 4
#: the nodes keep D away from their chart's pole: |D_chart| = |cos theta| <= POLE_BOUND (the rule leaves a
#: chart at SWITCH_THRESHOLD, so only a node the rule would move reaches it)
POLE_BOUND = 0.95


@dataclass
class FullFit:
    coefficients: dict
    errors: dict
    correlation: np.ndarray
    rms: float                  # m, sqrt(RSS/dof)
    dof: int
    chart: int
    initial_states: list        # per flight, in ``chart``
    iterations: int             # IPOPT's, summed over the fits (chart_rounds)
    parameters: FullParameters  # the base parameters with the fitted coefficients
    residuals: list = None      # per flight (n, 3): fitted minus observed positions, m
    laminar: str = "invariant"  # the laminar damping form fitted
    wind: dict = None           # fitted constant wind (m/s) and its errors, if asked for
    wobble: bool = False        # the initial tilt rates were fitted
    node_charts: list = None    # per flight: the chart of each shooting node (shooting.node_samples)
    chart_rounds: int = 1       # fits run until the charts along the fitted flights were the rule's

    def as_dict(self) -> dict:
        out = dict(self.coefficients)
        out.update({f"{k}_err": v for k, v in self.errors.items()})
        out.update(rms=self.rms, dof=self.dof, iterations=self.iterations, chart="xyz"[self.chart],
                   charts=["xyz"[c] for c in (self.charts or [self.chart])], laminar=self.laminar,
                   wobble=self.wobble, chart_changes=self.chart_changes(), chart_rounds=self.chart_rounds,
                   correlation=self.correlation.tolist())
        if self.wind:
            out.update(self.wind)
        return out

    @property
    def charts(self) -> list | None:
        """Per flight, the chart of its initial state (the heading's: see fit_full)."""
        return [nodes[0] for nodes in self.node_charts] if self.node_charts else None

    def chart_of(self, i: int) -> int:
        """The chart of flight i's initial state."""
        return self.node_charts[i][0] if self.node_charts else self.chart

    def chart_changes(self) -> list:
        """Per flight, its chart changes inside the fit: [[sample index, new chart], ...]."""
        return [[[m * shooting.NODE_EVERY, "xyz"[b]] for m, (a, b) in enumerate(zip(nodes, nodes[1:]), 1) if a != b]
                for nodes in self.node_charts or []]


@functools.lru_cache(maxsize=None)
def rk4_step(names: tuple, chart: int, laminar: str = "invariant") -> ca.Function:
    """Function (x, c, a, h) -> x after one RK4 step of the full model; ``c`` the coefficients ``names``
    (and wind_x, wind_y if named: a constant wind, else none), ``a`` the full parameter vector (its
    entries for ``names`` unused)."""
    rhs = full_model(chart, laminar).rhs
    x, c, a, h = (ca.SX.sym("x", 12), ca.SX.sym("c", len(names)), ca.SX.sym("a", len(PARAMETER_NAMES)),
                  ca.SX.sym("h"))
    p = ca.vertcat(*[c[names.index(n)] if n in names else a[i] for i, n in enumerate(PARAMETER_NAMES)])
    wind = ca.vertcat(*[c[names.index(n)] if n in names else 0.0 for n in INPUT_NAMES])
    return ca.Function(f"rk4_full_{'xyz'[chart]}", [x, c, a, h], [shooting.rk4(lambda y: rhs(y, wind, p), x, h)])


@functools.lru_cache(maxsize=None)
def spin_function(chart: int) -> ca.Function:
    """Function (x, a) -> the spin omega.D (rad/s) of a full-model state in chart (a: the parameters)."""
    x, a = ca.SX.sym("x", 12), ca.SX.sym("a", len(PARAMETER_NAMES))
    _, _, omega, D, _ = full_model(chart).invariants(x, a)
    return ca.Function(f"spin_{'xyz'[chart]}", [x, a], [ca.dot(omega, D)])


def heading_chart(velocity) -> int:
    """The chart for a flight heading along velocity: x for headings nearer +-x, y nearer +-y. A flying
    disk turns its axis towards the horizontal normal of its heading (backspin), where that chart is
    regular (the x chart is singular for an axis along e_x, i.e. backspin while flying along y)."""
    return 0 if abs(velocity[0]) >= abs(velocity[1]) else 1


def _check_names(names) -> tuple:
    names = tuple(names)
    unknown = [n for n in names if n not in FITTABLE]
    if not names or unknown or len(set(names)) != len(names):
        raise ValueError(f"coefficients to fit: distinct names out of {', '.join(FITTABLE)}; got {', '.join(names)}")
    return names


def initial_state_guess(t, positions, omega0: float, chart: int) -> np.ndarray:
    """A horizontal disk at the first sample, velocity from the first six samples, spin omega0 about e_z."""
    p0, v0 = shooting.start_of(t, positions)
    D = np.array([0.0, 0.0, 1.0])
    return state_from_axis(p0, v0, D, omega0 * D, chart)


def _flight_problem(fl, positions: np.ndarray, omega0: float, all_names: tuple, base: FullParameters, laminar: str,
                    wobble: bool, x0: np.ndarray, node_charts: tuple) -> shooting.ShootingFlight:
    """The shooting problem of one flight (its positions and omega0 from shooting.trajectory_data) with the
    given chart per node, x0 in the first node's chart."""
    ith = STATE_NAMES.index("theta")
    lower, upper = np.full(12, -np.inf), np.full(12, np.inf)
    lower[ith], upper[ith] = math.acos(POLE_BOUND), math.acos(-POLE_BOUND)
    held_spin = dict(initial_constraint=spin_function(node_charts[0]), initial_target=(omega0,)) if wobble else {}
    steps = tuple(rk4_step(all_names, k, laminar) for k in node_charts)
    changes = (None,) + tuple(None if a == b else chart_change(a, b) for a, b in zip(node_charts, node_charts[1:]))
    return shooting.ShootingFlight(fl.t, positions, steps[0], np.asarray(x0, float), list(base.vector()),
                                   FREE_STATE_WOBBLE if wobble else FREE_STATE, lower, upper,
                                   node_steps=steps, node_changes=changes, **held_spin)


def rule_charts(t, args, all_names: tuple, laminar: str, x0, chart: int, c) -> tuple[tuple, np.ndarray]:
    """The charts the chart rule picks at the shooting nodes of a flight sampled at t (s), flown from x0
    (in ``chart``) with the coefficients c (values of all_names) and the parameters args, node to node as
    the fit flies it (RK4, shooting.SUBSTEPS per sample), and x0 in the first of them."""
    a, n_nodes, dt = ca.DM(list(args)), len(shooting.node_samples(len(t))), float(np.mean(np.diff(t)))
    charts, x, k, start = [], np.asarray(x0, float), chart, None
    for m in range(n_nodes):
        if m:
            x = shooting.rk4_trajectory(rk4_step(all_names, k, laminar), x, c, a, dt, shooting.NODE_EVERY + 1)[-1]
        if not np.all(np.isfinite(x)):
            break                               # a diverging flight: the last chart for the rest
        new = select_chart(axis_of(x, k), k)
        if new != k:
            x, k = change_chart(x, k, new), new
        start = x if start is None else start
        charts.append(k)
    return tuple(charts + [k] * (n_nodes - len(charts))), start


def _problems(flights, all_names: tuple, c, base: FullParameters, laminar: str, wobble: bool = False,
              starts=None, node_charts=None) -> tuple[list, list]:
    """The shooting problems of the flights and their node charts: each from starts[i] = (x0, its chart)
    or else the heading's guess, with the charts node_charts[i] or else those of the chart rule along
    that start flown with the coefficients c (values of all_names)."""
    problems, used = [], []
    for i, fl in enumerate(flights):
        positions, omega0 = shooting.trajectory_data(fl, "full-model fit")
        if starts is None:
            chart = heading_chart(shooting.start_of(np.asarray(fl.t, float), positions)[1])
            x0 = initial_state_guess(fl.t, positions, omega0, chart)
        else:
            x0, chart = starts[i]
        if node_charts is None:
            charts, x0 = rule_charts(fl.t, base.vector(), all_names, laminar, x0, chart, c)
        else:
            charts, x0 = node_charts[i], change_chart(x0, chart, node_charts[i][0])
        problems.append(_flight_problem(fl, positions, omega0, all_names, base, laminar, wobble, x0, charts))
        used.append(charts)
    return problems, used


def _bounds(all_names: tuple, c0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Search ranges: 1e-6 .. 1e3 times a coefficient's start (or 1), +-WIND_BOUND for the wind."""
    typical = np.where(c0 > 0, c0, 1.0)
    is_wind = np.array([n in WIND_NAMES for n in all_names])
    return np.where(is_wind, -WIND_BOUND, 1e-6 * typical), np.where(is_wind, WIND_BOUND, 1e3 * typical)


def fit_full(flights, names=DEFAULT_COEFFICIENTS, *, base: FullParameters | None = None,
             start: dict | None = None, laminar: str = "invariant", wind: bool = False,
             wobble: bool = False) -> FullFit:
    """Fit the full model's coefficients ``names`` to flights (FlightData with x, y, z and meta omega0).

    ``base`` gives every other parameter (the paper's beer mat by default) and, unless ``start``
    overrides them, the starting values of the fitted ones. Each flight starts in the chart of its
    heading (heading_chart) and changes chart at the shooting nodes by the chart rule (see the module).
    wind: a constant horizontal wind common to all flights is fitted too (FullFit.wind, m/s). wobble:
    each flight's initial tilt rates are fitted too (FREE_STATE_WOBBLE).
    """
    names = _check_names(names)
    laminar_form(laminar)                      # an unknown form: ValueError naming the valid ones
    base = base or FullParameters()
    flat = base.flat()
    c0 = np.array([float((start or {}).get(n, flat[n])) for n in names])
    if not np.all(np.isfinite(c0)) or np.any(c0 < 0):
        raise ValueError(f"start values must be finite and >= 0, got {dict(zip(names, c0))}")
    if not flights:
        raise ValueError("no flights to fit")
    all_names = names + (WIND_NAMES if wind else ())
    c0 = np.concatenate([c0, np.zeros(len(all_names) - len(names))])
    c_lower, c_upper = _bounds(all_names, c0)
    c, starts, node_charts, iterations = c0, None, None, 0
    for rounds in range(1, CHART_ROUNDS + 1):
        problems, used = _problems(flights, all_names, c, base, laminar, wobble, starts, node_charts)
        res = shooting.fit(problems, c, c_lower, c_upper, np.ones(len(all_names), bool),
                           max_iter=WOBBLE_MAX_ITER if wobble else 200, warm=rounds > 1)
        iterations += res.iterations
        c, starts = res.c, [(x, charts[0]) for x, charts in zip(res.x0, used)]
        node_charts = [rule_charts(p.t, p.args, all_names, laminar, x, charts[0], c)[0]
                       for p, x, charts in zip(problems, res.x0, used)]
        if node_charts == used:
            break
    else:
        raise RuntimeError(f"the charts along the fitted flights still moved after {CHART_ROUNDS} fits "
                           f"(the chart rule and the fit disagree); rms {1e3 * math.sqrt(res.rss / res.dof):.3g} mm")
    k = len(names)
    coefficients = dict(zip(names, map(float, res.c[:k])))
    fitted_wind = None
    if wind:
        fitted_wind = {**dict(zip(WIND_NAMES, map(float, res.c[k:]))),
                       **{f"{n}_err": float(e) for n, e in zip(WIND_NAMES, res.errors[k:])}}
    return FullFit(coefficients, dict(zip(names, map(float, res.errors[:k]))), res.correlation(), res.rms,
                   res.dof, used[0][0], res.x0, iterations, base.replace(**coefficients), res.residuals, laminar,
                   fitted_wind, wobble, used, rounds)


def profile_interval(fit: FullFit, flights, name: str, steps: int = 8, bisections: int = 4) -> list:
    """Profile-likelihood interval [lo, hi] of a fitted coefficient (or wind_x, wind_y): where the RSS, with
    it held and everything else (the other coefficients, every flight's initial state) refitted, rises by
    RSS/dof of the fit (Delta chi2 = 1 in the units the errors are scaled to). None: open within the
    searched range (steps doublings of its Gauss-Newton error)."""
    names = tuple(fit.coefficients)
    all_names = names + (WIND_NAMES if fit.wind else ())
    if name not in all_names:
        raise ValueError(f"{name!r} was not fitted; fitted: {', '.join(all_names)}")
    k = all_names.index(name)
    c_hat = np.array([*fit.coefficients.values(), *[fit.wind[n] for n in WIND_NAMES if fit.wind]])
    err = fit.errors[name] if name in fit.errors else fit.wind[name + "_err"]
    starts = [(x, fit.chart_of(i)) for i, x in enumerate(fit.initial_states)]
    problems, _ = _problems(flights, all_names, c_hat, fit.parameters, fit.laminar, fit.wobble, starts,
                            fit.node_charts)
    lower, upper = _bounds(all_names, c_hat)
    free = np.ones(len(all_names), bool)
    free[k] = False
    rss_hat = fit.rms ** 2 * fit.dof

    def rss_at(v, start):
        c = np.array(start, float)
        c[k] = v
        try:
            res = shooting.fit(problems, c, lower, upper, free, warm=True)
        except RuntimeError:                  # no fit with it held there: outside
            return math.inf, start
        return res.rss, res.c
    return profiles.interval(rss_at, float(c_hat[k]), err, float(lower[k]), float(upper[k]),
                             rss_hat + fit.rms ** 2, c_hat, steps, bisections)


def fmu_start_values(fit: FullFit, i: int) -> dict:
    """Start values of the full-model FMU for flight i: fitted coefficients and initial state
    (the FMU takes the axis and rates in the z chart)."""
    x = fit.initial_states[i]
    _, _, omega, D, _ = (np.array(v).ravel()
                         for v in full_model(fit.chart_of(i)).invariants(x, fit.parameters.vector()))
    values = dict(zip(("x0", "y0", "z0", "vx0", "vy0", "vz0"), map(float, x[[0, 1, 2, 6, 7, 8]])))
    values.update(z_chart_initial_conditions(D, omega))     # regular also for a flat disk (theta = 0)
    values.update(fit.parameters.flat())
    values["laminar"] = fit.laminar
    return values


def fmu_forward_check(fit: FullFit, flights, fmu="full", fmi_version: int = 3) -> list[dict]:
    """Each flight flown through the FMU (Co-Simulation, FMPy) with the fit's coefficients and
    initial state: rms against the data and the largest distance from the fit's own prediction (m)."""
    from beermat_fmi.runtime.simulate import simulate
    out = []
    for i, fl in enumerate(flights):
        t = fl.t - fl.t[0]
        dt = float(np.mean(np.diff(t)))
        values = fmu_start_values(fit, i)
        values.update(rtol=1e-10, floor=False)
        wind = None if not fit.wind else (fit.wind["wind_x"], fit.wind["wind_y"], 0.0)
        result = simulate(fmu, interface="cs", fmi_version=fmi_version, values=values, wind=wind,
                          stop_time=float(t[-1]) + 1e-9, output_interval=dt, outputs=["x", "y", "z"])
        n = t.size
        fmu_xyz = np.stack([result["x"][:n], result["y"][:n], result["z"][:n]], 1)
        data = np.stack([fl.x, fl.y, fl.z], 1)
        pred = data + fit.residuals[i]
        out.append({"rms_data": float(np.sqrt(np.mean(np.sum((fmu_xyz - data) ** 2, 1)) / 3)),
                    "max_from_fit": float(np.max(np.abs(fmu_xyz - pred)))})
    return out

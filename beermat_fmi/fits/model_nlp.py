"""The multiple-shooting NLP of one round of a model fit (fits/model_fit): its unknowns are the fitted
parameters (shared), each run's fitted start values, shooting-node states and event times; its
constraints the continuity at the nodes (through the transition map where a node changes chart) and
each event's indicator = 0 at its time; its objective half the sum of squared noise-normalised
residuals, with the Gauss-Newton Hessian. The samples of each phase are those of the round's start
flight; an event time may move past some of them, which its phase then flies on (backwards or
forwards past the event), so the fit is smooth in the event times."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu

from beermat_fmi.fits.model_flight import NODE_EVERY

#: added to the Gauss-Newton Hessian's diagonal (in scaled units): damps nearly unobservable directions
LEVENBERG = 1e-9
#: IPOPT's ends that count as converged besides success: a step too small to change the unknowns (the
#: optimum of a fit to data without noise), the acceptable level
CONVERGED = ("Search_Direction_Becomes_Too_Small", "Solved_To_Acceptable_Level")


def _scale(value: float) -> float:
    return abs(value) if value != 0 and math.isfinite(value) else 1.0


class Round:
    """The NLP of one structure of the runs (their events' brackets and node charts)."""

    def __init__(self, problem, flights, noises, max_iter: int):
        self.problem, self.max_iter = problem, max_iter
        c0 = {n: float(problem.runs[0]["p"][problem.param_names.index(n)]) for n in problem.fit_params}
        self.c_scale = {n: _scale(v) for n, v in c0.items()}
        self.w, self.lbw, self.ubw, self.w0, self.names = [], [], [], [], []
        self.res, self.eq, self.tau_slots = [], [], []
        cs = ca.MX.sym("c", len(problem.fit_params))
        self._add(cs, [0.0] * cs.numel(), [problem.bounds[n] for n in problem.fit_params],
                  [self.c_scale[n] for n in problem.fit_params], problem.fit_params)
        self.c = {n: cs[i] * self.c_scale[n] for i, n in enumerate(problem.fit_params)}
        self.s_slices = []
        for r, (run, flight, noise) in enumerate(zip(problem.runs, flights, noises)):
            self._run(r, run, flight, noise)

    def _add(self, sym, guess, bounds, scales, names):
        """Unknowns sym (scaled by scales) with their guesses and (low, high, low_open) bounds."""
        start = sum(v.numel() for v in self.w)
        self.w.append(sym)
        for g, (lo, hi, _), s, n in zip(guess, bounds, scales, names):
            self.w0.append(g / s)
            self.lbw.append(lo / s if math.isfinite(lo) else -math.inf)
            self.ubw.append(hi / s if math.isfinite(hi) else math.inf)
            self.names.append(n)
        return start

    def _run(self, r: int, run: dict, flight, noise: dict) -> None:
        problem, low = self.problem, self.problem.low
        spec, itf = low.spec, low.itf
        s_names = problem.fit_starts
        s0 = [float(run["ic"][problem.ic_names.index(n)]) for n in s_names]
        s_scale = [_scale(v) for v in s0]
        ss = ca.MX.sym(f"s{r}", len(s_names))
        first = self._add(ss, s0, [problem.bounds[n] for n in s_names], s_scale, [f"{n}[{r}]" for n in s_names])
        self.s_slices.append((first, len(s_names), s_scale))
        p = ca.vertcat(*[self.c.get(n, float(run["p"][i])) for i, n in enumerate(problem.param_names)],
                       *[float(v) for v in run["p"][len(problem.param_names):]])
        ic = ca.vertcat(*[ss[s_names.index(n)] * s_scale[s_names.index(n)] if n in s_names else float(run["ic"][i])
                          for i, n in enumerate(problem.ic_names)])
        u, t = ca.DM(run["u"]), run["t"]
        chart = int(flight.chart[0])
        state = itf.init[chart](ic, p)
        nominal = np.array([v.nominal or 1.0 for v in itf.by_kind("state")])
        brackets = flight.brackets()
        frozen_y, t_cur = None, float(t[0])
        columns = {n: v for n, v in run["columns"].items()}
        needs_y = any(n not in spec.state_names for n in columns)     # else the states alone are measured
        for k in range(t.size):
            if k and k % NODE_EVERY == 0 and frozen_y is None:
                node_chart = int(flight.chart[k])
                if node_chart != chart:
                    state = spec.chart_change[(chart, node_chart)](state)
                    chart = node_chart
                node = ca.MX.sym(f"x{r}_{k}", spec.n_x)
                self._add(node, list(flight.x[k]), [(-math.inf, math.inf, False)] * spec.n_x, list(nominal),
                          [f"node{r}_{k}"] * spec.n_x)
                self.eq.append(state - node * nominal)
                state = node * nominal
            y = frozen_y if frozen_y is not None or not needs_y else spec.outputs[chart](t[k], state, u, p)
            for name, values in columns.items():
                if np.isfinite(values[k]):
                    model_value = (state[spec.state_names.index(name)] if name in spec.state_names
                                   else y[spec.output_names.index(name)])
                    self.res.append((model_value - values[k]) / noise[name])
            if k == t.size - 1:
                break
            for (tau0, index, kind), bracket in zip(flight.events, brackets):
                if bracket != k + 1 or frozen_y is not None:
                    continue
                tau = ca.MX.sym(f"tau{r}_{len(self.tau_slots)}")
                # anywhere in the run: a sample the event passes is still flown by its phase's equations
                # (continued past the event, smooth in tau) until the next round reassigns it
                slot = self._add(tau, [tau0], [(float(t[0]), float(t[-1]), False)], [1.0], [f"tau{r}"])
                self.tau_slots.append(slot)
                state = self._interval(low, low.mode(chart, run['p']), p, u, t_cur, tau, state)
                self.eq.append(spec.events[chart](tau, state, u, p)[index])
                if kind == "stop":
                    frozen_y = spec.outputs[chart](tau, state, u, p)
                else:
                    state, _ = spec.resets[index](tau, state, u, p)
                    if kind == "reset_stop":
                        frozen_y = spec.outputs[chart](tau, state, u, p)
                t_cur = tau
            if frozen_y is None:
                state = self._interval(low, low.mode(chart, run['p']), p, u, t_cur, float(t[k + 1]), state)
                t_cur = float(t[k + 1])

    @staticmethod
    def _interval(low, mode, p, u, t0, t1, state):
        """The state at t1 from t0 by SUBSTEPS RK4 steps of the equations' mode (t0, t1 numbers or unknowns)."""
        return low.intervals[mode](t0, state, u, p, t1 - t0)

    def solve(self, c: dict, starts: list, flights) -> dict:
        problem = self.problem
        w, res = ca.vertcat(*self.w), ca.vertcat(*self.res)
        g = ca.vertcat(*self.eq) if self.eq else ca.MX(0, 1)
        w0 = np.array(self.w0)
        for i, n in enumerate(problem.fit_params):
            w0[i] = c[n] / self.c_scale[n]
        for (first, count, scale), s in zip(self.s_slices, starts):
            for j, n in enumerate(problem.fit_starts):
                w0[first + j] = s[n] / scale[j]
        lam_f = ca.MX.sym("lam_f")
        Jr = ca.jacobian(res, w)
        H = lam_f * (ca.mtimes(Jr.T, Jr) + LEVENBERG * ca.DM.eye(w.numel()))
        hess = ca.Function("gauss_newton", [w, ca.MX.sym("p", 0), lam_f, ca.MX.sym("lam_g", g.numel())], [ca.triu(H)],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        options = {"hess_lag": hess, "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                   "ipopt.max_iter": self.max_iter, "ipopt.tol": 1e-10}
        solver = ca.nlpsol("model_fit", "ipopt", {"x": w, "f": 0.5 * ca.sumsqr(res), "g": g}, options)
        sol = solver(x0=w0, lbx=self.lbw, ubx=self.ubw, lbg=0, ubg=0)
        stats = solver.stats()
        if not stats["success"] and stats["return_status"] not in CONVERGED:
            raise RuntimeError(f"the fit did not converge (IPOPT: {stats['return_status']} after "
                               f"{stats['iter_count']} iterations); start closer to the data or fit fewer values")
        what = np.array(sol["x"]).ravel()
        r = np.array(ca.Function("r", [w], [res])(what)).ravel()
        J, G = ca.Function("kkt", [w], [Jr, ca.jacobian(g, w)])(what)
        lbw, ubw = np.array(self.lbw), np.array(self.ubw)
        free = lbw < ubw
        c_hat = {n: float(what[i] * self.c_scale[n]) for i, n in enumerate(problem.fit_params)}
        s_hat = [{n: float(what[first + j] * scale[j]) for j, n in enumerate(problem.fit_starts)}
                 for first, _, scale in self.s_slices]
        report = list(range(len(problem.fit_params))) + [first + j for first, count, _ in self.s_slices
                                                           for j in range(count)]
        scales = [self.c_scale[n] for n in problem.fit_params] + [sc for _, _, scale in self.s_slices for sc in scale]
        cov, dof = covariance(r, J.sparse(), G.sparse(), free, report)
        cov = cov * np.outer(scales, scales)
        event_bound = any(min(what[s] - lbw[s], ubw[s] - what[s]) < 1e-12 * max(1.0, abs(what[s]))
                          for s in self.tau_slots)
        return dict(c=c_hat, starts=s_hat, cov=cov, cov_names=[self.names[i] for i in report], rss=float(r @ r),
                    dof=dof, iterations=int(stats["iter_count"]), event_bound=event_bound)


def covariance(r, J, G, free, report) -> tuple[np.ndarray, int]:
    """The Gauss-Newton covariance (scaled by RSS/dof) of the unknowns `report` (indices, all free unless held
    at a bound): the block of [[J^T J, G^T], [G, 0]]^-1 over the free unknowns, which equals the covariance of
    the problem with the constrained unknowns eliminated."""
    free = np.asarray(free, bool)
    idx = np.flatnonzero(free)
    position = {int(v): k for k, v in enumerate(idx)}
    Jf, Gf = J[:, idx], G[:, idx]
    dof = r.size - (idx.size - Gf.shape[0])
    if dof <= 0:
        raise ValueError(f"{r.size} residuals for {idx.size - Gf.shape[0]} unknowns: more samples are needed")
    K = sparse.bmat([[Jf.T @ Jf, Gf.T], [Gf, None]], format="csc") if Gf.shape[0] else sparse.csc_matrix(Jf.T @ Jf)
    rows = [position[i] for i in report if i in position]
    rhs = np.zeros((K.shape[0], len(rows)))
    rhs[rows, np.arange(len(rows))] = 1.0
    try:
        X = splu(K, permc_spec="MMD_AT_PLUS_A").solve(rhs)[rows]
    except RuntimeError:                                   # singular: some unknown is not determined at all
        X = np.full((len(rows), len(rows)), np.inf)
    cov = np.zeros((len(report), len(report)))
    kept = [k for k, i in enumerate(report) if i in position]
    cov[np.ix_(kept, kept)] = 0.5 * (X + X.T) * float(r @ r) / dof
    return cov, dof

"""Multiple-shooting least squares of ODE constants against sampled positions (CasADi, IPOPT).

The engine behind the trajectory-level fits of the effective theory and of
the full model. Each flight has its own initial state (nuisance parameters,
some components may be held fixed) and a step Function
``step(x, c, a, h) -> x(t + h)`` (one RK4 step, ``c`` the fitted constants,
``a`` the flight's own known constants). Shooting nodes every NODE_EVERY
samples (:func:`node_samples`), continuity as equality constraints; each node may
carry its own coordinates (a chart of the full model: ``node_steps`` and, where
they change, ``node_changes`` mapping the previous segment's end into the
node's coordinates), the Gauss-Newton Hessian
J^T J of the residuals (constraint curvature dropped; a small Levenberg term
on the diagonal), so no second derivatives of the model are ever built.

Uncertainties: the Gauss-Newton covariance scaled by RSS/dof as GSL does, from
the sparse KKT matrix of the multiple-shooting problem; it equals the
covariance of the equivalent single-shooting problem (nodes eliminated),
which :func:`_single_shooting_statistics` computes directly (the fallback
where the KKT matrix is singular, and the test's reference).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu

from beermat_fmi.fits.compiled import compiled

NODE_EVERY = 5
SUBSTEPS = 2            # RK4 steps per sample interval (2 ms samples -> 1 ms steps)
#: added to the diagonal of the Gauss-Newton Hessian (m^2 per unit of a scaled variable): damps the
#: steps along the nearly unobservable directions; changes the path, not the optimum
LEVENBERG = 1e-6
#: IPOPT's initial barrier parameter for a start at (or next to) a converged fit (fit(warm=True)): the
#: default 0.1 is large against an RSS of ~1e-2 m^2, so its barrier first pushes such a start far off
#: (the fit then may not come back: measured on full-model profiles); cold starts keep the default
WARM_MU_INIT = 1e-5


@dataclass
class ShootingFlight:
    """One flight: equally spaced times (s), observed positions (n, 3) in m, its step and start."""
    t: np.ndarray
    positions: np.ndarray
    step: ca.Function
    x0: np.ndarray                      # initial state guess
    args: list = field(default_factory=list)   # the flight's known constants (the step's ``a``)
    free_state: np.ndarray | None = None       # which initial-state components are fitted
    lower: np.ndarray | None = None            # bounds of the state at the shooting nodes
    upper: np.ndarray | None = None
    substeps: int = SUBSTEPS                   # RK4 steps per sample interval
    #: an equality on the initial state: initial_constraint(x0, a) == initial_target (e.g. its spin)
    initial_constraint: ca.Function | None = None
    initial_target: tuple = ()
    #: per shooting node (node_samples): the step flying its segment (empty: ``step`` for all) and the
    #: Function mapping the previous segment's end into the node's coordinates (None: the same ones)
    node_steps: tuple = ()
    node_changes: tuple = ()

    @property
    def dt(self) -> float:
        return float(np.mean(np.diff(self.t)))

    def steps(self) -> tuple:
        """The step of each shooting node's segment."""
        n_nodes = len(node_samples(self.t.size))
        if not self.node_steps:
            return (self.step,) * n_nodes
        if len(self.node_steps) != n_nodes or (self.node_changes and len(self.node_changes) != n_nodes):
            raise ValueError(f"{len(self.node_steps)} node steps and {len(self.node_changes)} node changes for "
                             f"{n_nodes} shooting nodes")
        return tuple(self.node_steps)

    def changes(self) -> tuple:
        """Per shooting node, the Function into its coordinates from the previous node's, or None."""
        return tuple(self.node_changes) or (None,) * len(node_samples(self.t.size))


@dataclass
class ShootingResult:
    c: np.ndarray                      # fitted constants
    x0: list                           # fitted initial state per flight
    rss: float                         # m^2
    iterations: int
    residuals: list                    # per flight (n, 3) fitted minus observed, m
    statistics: Callable = field(repr=False, default=None)   # () -> (cov, dof), computed once on demand
    _stats: tuple | None = field(repr=False, default=None)

    def _computed(self) -> tuple:
        if self._stats is None:
            self._stats = self.statistics()
        return self._stats

    @property
    def cov(self) -> np.ndarray:
        """Covariance of the constants (zero rows/columns where fixed), scaled by RSS/dof."""
        return self._computed()[0]

    @property
    def dof(self) -> int:
        return self._computed()[1]

    @property
    def rms(self) -> float:
        """sqrt(RSS/dof) (m)."""
        return float(np.sqrt(self.rss / self.dof))

    @property
    def errors(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0))

    def correlation(self) -> np.ndarray:
        err = self.errors
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = self.cov / np.outer(err, err)
        corr[~np.isfinite(corr)] = 0.0
        return corr


def node_samples(n: int) -> range:
    """The sample indices of the shooting nodes of a flight of n samples: 0, NODE_EVERY, ... (all but
    the last sample)."""
    return range(0, n - 1, NODE_EVERY)


def node_states(fl: ShootingFlight, x0, c) -> list:
    """The states at the shooting nodes of fl flown from x0 with constants c, each in its node's
    coordinates (NumPy; the multiple-shooting start and a fitted flight's nodes)."""
    samples, steps, changes = node_samples(fl.t.size), fl.steps(), fl.changes()
    a = ca.DM(list(fl.args))
    x, out = np.asarray(x0, float), []
    for m, k in enumerate(samples):
        if m:
            x = rk4_trajectory(steps[m - 1], x, c, a, fl.dt, NODE_EVERY + 1, fl.substeps)[-1]
            if changes[m] is not None:
                x = np.array(changes[m](x)).ravel()
        out.append(x)
    return out


def rk4(f, x, h):
    """One classical Runge-Kutta step of dx/dt = f(x) (symbolic or numeric)."""
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@functools.lru_cache(maxsize=64)
def _interval_function(step: ca.Function, substeps: int) -> ca.Function:
    """Function (x, c, a, dt) -> the state one sample interval dt later (``substeps`` steps)."""
    x, c, a, dt = ca.MX.sym("x", step.size1_in(0)), ca.MX.sym("c", step.size1_in(1)), \
        ca.MX.sym("a", step.size1_in(2)), ca.MX.sym("dt")
    y = x
    for _ in range(substeps):
        y = step(y, c, a, dt / substeps)
    return ca.Function(f"interval_{substeps}", [x, c, a, dt], [y])


@functools.lru_cache(maxsize=64)
def _segment_function(step: ca.Function, substeps: int) -> ca.Function:
    """Function (x, c, a, dt) -> (positions at the NODE_EVERY samples from x on, state after them)."""
    interval = _interval_function(step, substeps)
    x, c, a, dt = ca.MX.sym("x", step.size1_in(0)), ca.MX.sym("c", step.size1_in(1)), \
        ca.MX.sym("a", step.size1_in(2)), ca.MX.sym("dt")
    y, positions = x, []
    for _ in range(NODE_EVERY):
        positions.append(y[0:3])
        y = interval(y, c, a, dt)
    return ca.Function("segment", [x, c, a, dt], [ca.vertcat(*positions), y])


def propagate(step: ca.Function, x, c, a, dt: float, substeps: int = SUBSTEPS):
    """The state one sample interval dt later (``substeps`` steps)."""
    return _interval_function(step, substeps)(x, c, a, dt)


@functools.lru_cache(maxsize=64)
def _trajectory_function(step: ca.Function, n: int, substeps: int) -> ca.Function:
    return _interval_function(step, substeps).mapaccum("trajectory", n - 1, [0], [0])


def rk4_trajectory(step: ca.Function, x0, c, a, dt: float, n: int, substeps: int = SUBSTEPS) -> np.ndarray:
    """(n, nx) states at the n sample times, from x0 (NumPy)."""
    x0 = np.asarray(x0, float)
    if n < 2:
        return x0[None, :]
    rest = np.array(_trajectory_function(step, n, substeps)(x0, c, a, dt))
    return np.vstack([x0, rest.T])


def positions_for_constants(fl: ShootingFlight, candidates) -> np.ndarray:
    """(m, n, 3) positions of flight fl flown from fl.x0 with each of m constant vectors (rows of
    candidates): all m at once, segment by segment, through the compiled segment Function."""
    C = np.asarray(candidates, float)
    m, n = C.shape[0], fl.t.size
    X, Cm = np.tile(np.asarray(fl.x0, float)[:, None], (1, m)), C.T
    a = np.tile(np.asarray(fl.args, float)[:, None], (1, m))
    steps, changes = fl.steps(), fl.changes()
    out = []
    for node in range(-(-n // NODE_EVERY)):
        k = min(node, len(steps) - 1)           # the last node's segment runs on to the end
        if node and k == node and changes[k] is not None:
            X = np.array(changes[k].map(m)(X))
        positions, X = compiled(_segment_function(steps[k], fl.substeps)).map(m)(X, Cm, a, fl.dt)
        out.append(np.array(positions).reshape(NODE_EVERY, 3, m))
        X = np.array(X)
    return np.concatenate(out)[:n].transpose(2, 0, 1)


def trajectory_data(fl, fit: str) -> tuple[np.ndarray, float]:
    """(positions (n, 3) in m, omega0 in rad/s) of a FlightData for a trajectory-level fit."""
    name = fl.source or "a flight"
    if fl.x is None or fl.z is None:
        raise ValueError(f"{name}: the {fit} needs x, y and z")
    if "omega0" not in fl.meta:
        raise ValueError(f"{name}: metadata '# omega0: ...' (rad/s) is needed")
    positions = np.stack([np.asarray(c, float) for c in (fl.x, fl.y, fl.z)], 1)
    t = np.asarray(fl.t, float)
    if t.shape != positions[:, 0].shape:
        raise ValueError(f"{name}: t has {t.size} samples, x, y, z {positions.shape[0]}")
    bad = ~np.isfinite(positions).all(1) | ~np.isfinite(t)
    if bad.any():
        raise ValueError(f"{name}: sample {int(np.argmax(bad)) + 1} is not finite")
    try:
        omega0 = float(fl.meta["omega0"])
    except (TypeError, ValueError):
        raise ValueError(f"{name}: omega0 must be a number (rad/s), got {fl.meta['omega0']!r}") from None
    if not math.isfinite(omega0) or omega0 == 0:
        raise ValueError(f"{name}: omega0 must be finite and non-zero (rad/s), got {omega0!r}")
    return positions, omega0


def start_of(t: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position of the first sample and velocity of a line through the first six (m, m/s)."""
    k = min(5, t.size - 1)
    return positions[0], np.polyfit(t[:k + 1], positions[:k + 1], 1)[0]


def check_flights(flights) -> None:
    for i, fl in enumerate(flights):
        dt = np.diff(fl.t)
        if fl.t.size < 3 or np.any(dt <= 0):
            raise ValueError(f"flight {i + 1}: needs at least 3 samples at increasing times")
        if np.ptp(dt) > 1e-6 * dt.mean():
            raise ValueError(f"flight {i + 1}: samples must be equally spaced in time")


@dataclass
class _Problem:
    """The multiple-shooting NLP of one structure of flights, parametric in the data (built once)."""
    solver: ca.Function
    residuals: ca.Function            # (w, p) -> residuals
    kkt_parts: ca.Function            # (w, p) -> (d residuals / dw, d continuity / dw)
    starts: list                      # index in w of each flight's initial state
    n_residuals: int
    ticker: ca.Callback               # IPOPT's iteration callback: lives as long as the solver


def _structure(fl: ShootingFlight) -> tuple:
    return (fl.steps(), fl.changes(), fl.substeps, fl.t.size, fl.x0.size, len(fl.args), fl.initial_constraint)


#: called with 1 after every IPOPT iteration of a trajectory fit, if set (beermat_fmi.progress)
ON_ITERATION: list = [None]


class _IterationTicker(ca.Callback):
    """IPOPT's iteration callback: reports each iteration to ON_ITERATION[0]; never stops the solver."""

    def __init__(self, nx: int, ng: int, np_: int):
        ca.Callback.__init__(self)
        self._sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "f": 1, "lam_p": np_}
        self.construct("ipopt_iterations", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self._sizes.get(ca.nlpsol_out(i), 0), 1)

    def eval(self, arg):
        if ON_ITERATION[0] is not None:
            ON_ITERATION[0](1)
        return [0]


def _runs(items) -> list[tuple[int, int]]:
    """[first, last) index ranges of the runs of equal consecutive items."""
    runs, first = [], 0
    for k in range(1, len(items) + 1):
        if k == len(items) or items[k] is not items[first]:
            runs.append((first, k))
            first = k
    return runs


@functools.lru_cache(maxsize=16)
def _problem(structure: tuple, nc: int, max_iter: int, tol: float, mu_init: float | None = None) -> _Problem:
    """The NLP for flights of the given structures: p = (Levenberg term, scale of the constants, then per
    flight its observed positions, known constants, sample interval and, with an initial constraint, its
    target)."""
    cs, mu, scale = ca.MX.sym("cs", nc), ca.MX.sym("levenberg"), ca.MX.sym("scale", nc)
    c = cs * scale                                # constants relative to their scale
    w_vars, params, cons, residuals, starts = [cs], [mu, scale], [], [], []
    for steps, changes, substeps, n, nx, na, initial_constraint in structure:
        observed, a, dt = ca.MX.sym("observed", 3 * n), ca.MX.sym("a", na), ca.MX.sym("dt")
        params += [observed, a, dt]
        # the segments between nodes go through one mapped Function per run of nodes with the same
        # step; the last node's segment is integrated sample by sample to the last sample
        node_at = node_samples(n)
        nodes = [ca.MX.sym(f"x{len(starts)}_{m}", nx) for m in range(len(node_at))]
        starts.append(sum(v.numel() for v in w_vars))
        w_vars += nodes
        if initial_constraint is not None:
            target = ca.MX.sym("target", initial_constraint.size1_out(0))
            params.append(target)
            cons.append(initial_constraint(nodes[0], a) - target)
        for first, last in _runs(steps[:-1]):
            seg = compiled(_segment_function(steps[first], substeps)).map(last - first)
            positions, ends = seg(ca.horzcat(*nodes[first:last]), c, a, dt)
            residuals.append(ca.vec(positions) - observed[3 * NODE_EVERY * first:3 * NODE_EVERY * last])
            ends = [ends[:, j] if changes[first + 1 + j] is None else changes[first + 1 + j](ends[:, j])
                    for j in range(last - first)]
            cons.append(ca.vec(ca.horzcat(*ends) - ca.horzcat(*nodes[first + 1:last + 1])))
        state = nodes[-1]
        for k in range(node_at[-1], n):
            residuals.append(state[0:3] - observed[3 * k:3 * k + 3])
            if k < n - 1:
                state = propagate(steps[-1], state, c, a, dt, substeps)
    w, res, p = ca.vertcat(*w_vars), ca.vertcat(*residuals), ca.vertcat(*params)
    g = ca.vertcat(*cons) if cons else ca.MX(0, 1)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    Jr = ca.jacobian(res, w)
    H = lam_f * (ca.mtimes(Jr.T, Jr) + mu * ca.DM.eye(w.numel()))
    hess = ca.Function("gauss_newton", [w, p, lam_f, lam_g], [ca.triu(H)],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    ticker = _IterationTicker(w.numel(), g.numel(), p.numel())
    options = {"hess_lag": hess, "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
               "ipopt.max_iter": max_iter, "ipopt.tol": tol, "iteration_callback": ticker}
    if mu_init is not None:
        options["ipopt.mu_init"] = mu_init
    solver = ca.nlpsol("shooting_fit", "ipopt", {"x": w, "p": p, "f": 0.5 * ca.sumsqr(res), "g": g}, options)
    return _Problem(solver, ca.Function("residuals", [w, p], [res]),
                    ca.Function("kkt_parts", [w, p], [Jr, ca.jacobian(g, w)]), starts, res.numel(), ticker)


def fit(flights: list[ShootingFlight], c_start, c_lower, c_upper, c_free, *, max_iter: int = 200,
        tol: float = 1e-10, warm: bool = False) -> ShootingResult:
    """Least-squares constants c (and each flight's free initial state) by multiple shooting. warm: the
    start (c_start, the flights' x0) is a converged fit or next to one (a refit, a profile point): IPOPT
    starts with the barrier parameter WARM_MU_INIT."""
    check_flights(flights)
    c_start = np.asarray(c_start, float)
    nc = c_start.size
    scale = np.where(np.abs(c_start) > 0, np.abs(c_start), 1.0)
    c_free = np.asarray(c_free, bool)
    problem = _problem(tuple(_structure(fl) for fl in flights), nc, max_iter, tol, WARM_MU_INIT if warm else None)
    lbw = list(np.where(c_free, np.asarray(c_lower, float) / scale, c_start / scale))
    ubw = list(np.where(c_free, np.asarray(c_upper, float) / scale, c_start / scale))
    w0, p = list(c_start / scale), [LEVENBERG, *scale]
    for fl in flights:
        nx = fl.x0.size
        guess = node_states(fl, fl.x0, c_start)
        free = np.ones(nx, bool) if fl.free_state is None else np.asarray(fl.free_state, bool)
        low = np.full(nx, -np.inf) if fl.lower is None else np.asarray(fl.lower, float)
        high = np.full(nx, np.inf) if fl.upper is None else np.asarray(fl.upper, float)
        w0 += list(fl.x0)
        lbw += list(np.where(free, low, fl.x0)); ubw += list(np.where(free, high, fl.x0))
        for x in guess[1:]:
            w0 += list(np.clip(x, low, high)); lbw += list(low); ubw += list(high)
        p += [*np.asarray(fl.positions, float).ravel(), *fl.args, fl.dt]
        if fl.initial_constraint is not None:
            p += list(fl.initial_target)
    solver = problem.solver
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=0, ubg=0, p=p)
    stats = solver.stats()
    iterations = int(stats["iter_count"])
    if not stats["success"]:
        rms = math.sqrt(2 * float(sol["f"]) / max(problem.n_residuals, 1))
        raise RuntimeError(f"trajectory fit did not converge (IPOPT: {stats['return_status']} after {iterations} "
                           f"iterations, rms {1e3 * rms:.3g} mm at the last iterate)")
    what = np.array(sol["x"]).ravel()
    c_hat = what[:nc] * scale
    x0_hat = [what[s:s + fl.x0.size] for s, fl in zip(problem.starts, flights)]
    r = np.array(problem.residuals(what, p)).ravel()
    free_w = np.array(lbw) < np.array(ubw)
    offsets = np.cumsum([0] + [3 * fl.t.size for fl in flights])
    residuals = [r[a:b].reshape(-1, 3) for a, b in zip(offsets[:-1], offsets[1:])]

    def statistics():                  # the covariance: only for the fits whose errors are reported
        J, G = problem.kkt_parts(what, p)
        try:
            cov_scaled, dof = _kkt_covariance(r, J.sparse(), G.sparse(), free_w, nc)
        except (RuntimeError, ValueError, np.linalg.LinAlgError):  # singular: not all free parameters identifiable
            single = _single_shooting_statistics(flights, c_hat, x0_hat, c_free)
            return single.cov, single.dof
        return cov_scaled * np.outer(scale, scale), dof
    return ShootingResult(c_hat, x0_hat, float(r @ r), iterations, residuals, statistics)


def _kkt_covariance(r, J, G, free, nc) -> tuple[np.ndarray, int]:
    """Gauss-Newton covariance (scaled by RSS/dof) of the first nc variables of the multiple-shooting
    problem: the (1,1) block of [[J^T J, G^T], [G, 0]]^-1 over the free variables, which equals the
    single-shooting covariance with the nodes eliminated by the continuity constraints G."""
    J, G = J[:, free], G[:, free]
    n_free = int(free.sum())
    dof = r.size - (n_free - G.shape[0])
    if dof <= 0:
        raise ValueError(f"{r.size} residuals for {n_free - G.shape[0]} parameters: more samples are needed")
    K = sparse.bmat([[J.T @ J, G.T], [G, None]], format="csc")
    c_rows = np.flatnonzero(free[:nc])                    # the free constants are the first free variables
    rhs = np.zeros((K.shape[0], c_rows.size))
    rhs[np.arange(c_rows.size), np.arange(c_rows.size)] = 1.0
    X = splu(K, permc_spec="MMD_AT_PLUS_A").solve(rhs)[:c_rows.size]
    if not np.all(np.isfinite(X)) or np.any(np.diag(X) <= 0):
        raise np.linalg.LinAlgError("KKT matrix singular")
    cov = np.zeros((nc, nc))
    cov[np.ix_(c_rows, c_rows)] = 0.5 * (X + X.T) * float(r @ r) / dof
    return cov, dof


def _single_shooting_statistics(flights, c_hat, x0_hat, c_free, iterations: int = 0) -> ShootingResult:
    """Residuals and the Gauss-Newton covariance with every flight integrated from its fitted start."""
    nc = c_hat.size
    cc = ca.MX.sym("c", nc)
    blocks, residuals = [], []
    for fl, x0 in zip(flights, x0_hat):
        xs = ca.MX.sym("x0", x0.size)
        a = ca.DM(list(fl.args))
        state, preds = xs, []
        steps, changes, node_at = fl.steps(), fl.changes(), node_samples(fl.t.size)
        for k in range(fl.t.size):
            m = min(k // NODE_EVERY, len(node_at) - 1)
            if k and k == node_at[m] and changes[m] is not None:
                state = changes[m](state)
            preds.append(state[0:3])
            if k < fl.t.size - 1:
                state = propagate(steps[m], state, cc, a, fl.dt, fl.substeps)
        pred = ca.vertcat(*preds)
        F = ca.Function("single_shooting", [cc, xs], [pred, ca.jacobian(pred, cc), ca.jacobian(pred, xs)])
        p, Jc, Jx = (np.array(v) for v in F(c_hat, x0))
        residuals.append(p.reshape(-1, 3) - fl.positions)
        free = np.ones(x0.size, bool) if fl.free_state is None else np.asarray(fl.free_state, bool)
        blocks.append((Jc, Jx[:, free]))
    n_state = sum(Jx.shape[1] for _, Jx in blocks)
    J = np.zeros((sum(Jc.shape[0] for Jc, _ in blocks), nc + n_state))
    row, col = 0, nc
    for Jc, Jx in blocks:
        J[row:row + Jc.shape[0], :nc] = Jc
        J[row:row + Jc.shape[0], col:col + Jx.shape[1]] = Jx
        row, col = row + Jc.shape[0], col + Jx.shape[1]
    free = np.concatenate([np.asarray(c_free, bool), np.ones(n_state, bool)])
    r = np.concatenate([x.ravel() for x in residuals])
    rss = float(r @ r)
    dof = r.size - int(free.sum())
    if dof <= 0:
        raise ValueError(f"{r.size} residuals for {int(free.sum())} parameters: more samples are needed")
    Jf = J[:, free]
    cov_free = np.linalg.pinv(Jf.T @ Jf) * rss / dof
    cov = np.zeros((nc, nc))
    idx = np.flatnonzero(free[:nc])
    cov[np.ix_(idx, idx)] = cov_free[:idx.size, :idx.size]
    return ShootingResult(c_hat, x0_hat, rss, iterations, residuals, lambda: (cov, dof))


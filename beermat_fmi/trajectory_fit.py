"""Trajectory-level identification of the effective theory by multiple shooting (CasADi, IPOPT).

The constants (c_pot, c_rot, c_damp_theta, eps, c_damp_x) of the effective
ODE are fitted to the (t, x, y, z) samples of several flights at once; each
flight has its own omega0 (from its metadata) and its own initial state as
nuisance parameters. Shooting nodes every few samples, RK4 with 1 ms steps
between samples (one CasADi Function called in an MX graph, not inlined),
continuity as equality constraints. Errors: Gauss-Newton
covariance of the single-shooting residuals at the optimum, scaled by
RSS/dof; with it the correlation of the constants.

Identifiability: positions determine the tilt dynamics through its two
rates; when the damping is strong only lambda1 = 2 pi c_pot/c_damp_theta and
lambda0 = 2 pi c_rot/c_damp_theta are well determined.
Measured on synthetic flights (4 throws, 2.5 mm noise): with c_damp_theta free
the fit reaches the noise level with all three c's about 3 times too large
and overconfident errors, while lambda0, lambda1 stay within 1 sigma. So by
default c_damp_theta is fixed (to its starting value) and the output says so;
``fix_c_damp_theta=False`` estimates it anyway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from beermat_fmi.model import effective as eff
from beermat_fmi.model.parameters import EffectiveConstants

CONSTANTS = EffectiveConstants.field_names()          # c_pot, c_rot, c_damp_theta, eps, c_damp_x
NODE_EVERY = 5
SUBSTEPS = 2


@dataclass
class EffectiveFit:
    constants: dict
    errors: dict
    correlation: np.ndarray
    lambda0: float
    lambda0_err: float
    lambda1: float
    lambda1_err: float
    rms: float
    fixed: list
    note: str

    def as_dict(self) -> dict:
        out = dict(self.constants)
        out.update({f"{k}_err": v for k, v in self.errors.items()})
        out.update(lambda0=self.lambda0, lambda0_err=self.lambda0_err, lambda1=self.lambda1,
                   lambda1_err=self.lambda1_err, rms=self.rms, fixed=self.fixed, note=self.note,
                   correlation=self.correlation.tolist())
        return out


def _rk4_step(m: float, r: float, rho: float, g: float):
    """Function (x, c, omega0, h) -> x after one RK4 step of the effective ODE."""
    rhs, _, _ = eff.effective_model()
    x, c, w, h = ca.SX.sym("x", 8), ca.SX.sym("c", 5), ca.SX.sym("w"), ca.SX.sym("h")
    p = ca.vertcat(m, r, rho, g, w, c)
    f = lambda y: rhs(y, p)
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return ca.Function("rk4", [x, c, w, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])


def _propagate(step, x, c, w, dt):
    for _ in range(SUBSTEPS):
        x = step(x, c, w, dt / SUBSTEPS)
    return x


def _initial_state(data) -> np.ndarray:
    t, x, y, z = data.t, data.x, data.y, data.z
    k = min(5, t.size - 1)
    v = [np.polyfit(t[:k + 1], c[:k + 1], 1)[0] for c in (x, y, z)]
    return np.array([x[0], y[0], z[0], *v, 0.0, 0.0])


def fit_effective(flights, *, m: float = 0.0059, r: float = 0.053, rho: float = 1.25, g: float = 9.81,
                  start: EffectiveConstants | None = None, fix_c_damp_theta: bool = True) -> EffectiveFit:
    """Fit the effective ODE's constants to flights (FlightData with x, y, z and meta omega0)."""
    if not flights:
        raise ValueError("no flights to fit")
    for fl in flights:
        if fl.x is None or fl.z is None:
            raise ValueError(f"{fl.source or 'a flight'}: the trajectory fit needs x, y and z")
        if "omega0" not in fl.meta:
            raise ValueError(f"{fl.source or 'a flight'}: metadata '# omega0: ...' (rad/s) is needed")
        dt = np.diff(fl.t)
        if np.ptp(dt) > 1e-9 * dt.mean():
            raise ValueError(f"{fl.source or 'a flight'}: samples must be equally spaced in time")
    start = start or EffectiveConstants()
    c0 = np.array([getattr(start, n) for n in CONSTANTS])
    step = _rk4_step(m, r, rho, g)
    scale = np.where(c0 > 0, c0, 1.0)
    cs = ca.MX.sym("cs", 5)                              # constants relative to their start values
    c = cs * ca.DM(scale)
    w_vars, g_cons, residuals, w0, lbw, ubw = [cs], [], [], list(np.ones(5)), [1e-6] * 5, [1e3] * 5
    lbw[CONSTANTS.index("eps")], ubw[CONSTANTS.index("eps")] = 0.0, 1.0 / scale[CONSTANTS.index("eps")]
    fix = fix_c_damp_theta
    if fix:
        i = CONSTANTS.index("c_damp_theta")
        lbw[i] = ubw[i] = 1.0
    for fl in flights:
        omega0, dt = float(fl.meta["omega0"]), float(np.mean(np.diff(fl.t)))
        n = fl.t.size
        # initial guess: forward simulation from the data's start with the starting constants
        xs = [_initial_state(fl)]
        for _ in range(n - 1):
            xs.append(np.array(_propagate(step, xs[-1], c0, omega0, dt)).ravel())
        data = np.stack([fl.x, fl.y, fl.z], 1)
        node = ca.MX.sym(f"s{len(w_vars)}", 8)
        w_vars.append(node); w0 += list(xs[0]); lbw += [-1e3] * 8; ubw += [1e3] * 8
        state = node
        for k in range(n):
            residuals.append(state[0:3] - ca.DM(data[k]))
            if k == n - 1:
                break
            state = _propagate(step, state, c, omega0, dt)
            if (k + 1) % NODE_EVERY == 0 and k + 1 < n - 1:
                nxt = ca.MX.sym(f"s{len(w_vars)}", 8)
                w_vars.append(nxt); w0 += list(xs[k + 1]); lbw += [-1e3] * 8; ubw += [1e3] * 8
                g_cons.append(state - nxt)
                state = nxt
    w = ca.vertcat(*w_vars)
    res = ca.vertcat(*residuals)
    nlp = {"x": w, "f": 0.5 * ca.sumsqr(res), "g": ca.vertcat(*g_cons) if g_cons else ca.MX(0, 1)}
    solver = ca.nlpsol("effective_fit", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": False,
                                                       "ipopt.sb": "yes", "ipopt.tol": 1e-10,
                                                       "ipopt.max_iter": 500})
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=0, ubg=0)
    if not solver.stats()["success"]:
        raise RuntimeError(f"trajectory fit did not converge: {solver.stats()['return_status']}")
    what = np.array(sol["x"]).ravel()
    c_hat = what[:5] * scale
    # single-shooting sensitivities at the optimum: constants and each flight's initial state
    J_blocks, r_all, offset = [], [], 5
    cc = ca.MX.sym("cc", 5)
    for fl in flights:
        omega0, dt = float(fl.meta["omega0"]), float(np.mean(np.diff(fl.t)))
        x0 = ca.MX.sym("x0", 8)
        state, preds = x0, []
        for k in range(fl.t.size):
            preds.append(state[0:3])
            if k < fl.t.size - 1:
                state = _propagate(step, state, cc, omega0, dt)
        pred = ca.vertcat(*preds)
        F = ca.Function("F", [cc, x0], [pred, ca.jacobian(pred, cc), ca.jacobian(pred, x0)])
        s0 = what[offset:offset + 8]
        p_, Jc, Jx = (np.array(v) for v in F(c_hat, s0))
        r_all.append(p_.ravel() - np.stack([fl.x, fl.y, fl.z], 1).ravel())
        J_blocks.append((Jc, Jx))
        offset += 8 * (1 + max(0, (fl.t.size - 2) // NODE_EVERY))
    n_f = len(flights)
    rows = sum(Jc.shape[0] for Jc, _ in J_blocks)
    J = np.zeros((rows, 5 + 8 * n_f))
    row = 0
    for i, (Jc, Jx) in enumerate(J_blocks):
        J[row:row + Jc.shape[0], :5] = Jc
        J[row:row + Jc.shape[0], 5 + 8 * i:13 + 8 * i] = Jx
        row += Jc.shape[0]
    r_vec = np.concatenate(r_all)
    free = [i for i in range(J.shape[1]) if not (fix and i == CONSTANTS.index("c_damp_theta"))]
    H = J[:, free].T @ J[:, free]
    dof = r_vec.size - len(free)
    sigma2 = float(r_vec @ r_vec) / dof
    cov_free = np.linalg.pinv(H) * sigma2
    cov = np.zeros((5 + 8 * n_f, 5 + 8 * n_f))
    cov[np.ix_(free, free)] = cov_free
    cov_c = cov[:5, :5]
    err = np.sqrt(np.maximum(np.diag(cov_c), 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_c / np.outer(err, err)
    corr[~np.isfinite(corr)] = 0.0
    # lambda_i = 2 pi c_i / c_damp_theta, errors by the delta method
    ip, ir, idp = CONSTANTS.index("c_pot"), CONSTANTS.index("c_rot"), CONSTANTS.index("c_damp_theta")

    def ratio(i):
        value = 2 * math.pi * c_hat[i] / c_hat[idp]
        grad = np.zeros(5)
        grad[i] = 2 * math.pi / c_hat[idp]
        grad[idp] = -value / c_hat[idp]
        return value, float(math.sqrt(max(grad @ cov_c @ grad, 0)))
    l0, l0e = ratio(ir)
    l1, l1e = ratio(ip)
    note = ("c_damp_theta fixed: positions determine only the ratios lambda0 = 2 pi c_rot/c_damp_theta and "
            "lambda1 = 2 pi c_pot/c_damp_theta here" if fix else "all constants estimated")
    return EffectiveFit(dict(zip(CONSTANTS, map(float, c_hat))), dict(zip(CONSTANTS, map(float, err))), corr,
                        l0, l0e, l1, l1e, math.sqrt(sigma2), ["c_damp_theta"] if fix else [], note)

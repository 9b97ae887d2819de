"""Reference integration of the full model with SciPy's ``solve_ivp`` and chart switching.

This is the independent second solver of the project: the CasADi right-hand
side and Jacobian integrated by SciPy (DOP853, Radau, ...), the chart changed
by a terminal event when |D_k| = |cos theta| reaches the switching threshold,
and the floor z = 0 as an optional terminal event.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from .charts import SWITCH_THRESHOLD, axis_of, best_chart, change_chart, chart_boundary, initial_state
from .rigid_body import OUTPUT_NAMES, full_model
from .parameters import FullParameters, InitialConditions


class FlightError(RuntimeError):
    """The integration failed; the message names the time."""


@dataclass
class Flight:
    """Samples of a full-model flight; every quantity is chart-free except ``chart``."""
    t: np.ndarray
    outputs: np.ndarray            # columns OUTPUT_NAMES
    omega: np.ndarray              # angular velocity vector (rad/s)
    energy: np.ndarray             # J
    angular_momentum: np.ndarray   # kg m^2/s
    chart: np.ndarray
    switches: list = field(default_factory=list)   # (t, from, to)
    landing_time: float | None = None
    final_state: tuple | None = None              # (chart, x)
    nfev: int = 0

    def __getitem__(self, name: str) -> np.ndarray:
        return self.outputs[:, OUTPUT_NAMES.index(name)]

    @property
    def position(self) -> np.ndarray:
        return self.outputs[:, 0:3]

    @property
    def axis(self) -> np.ndarray:
        return self.outputs[:, 6:9]


def flight_from_states(t, states, charts, params: FullParameters, wind=(0.0, 0.0, 0.0), *,
                       laminar: str = "invariant", **extra) -> Flight:
    """A :class:`Flight` from states (rows) each given in its chart."""
    t, states, charts = np.asarray(t, float), np.asarray(states, float), np.asarray(charts, int)
    p, wind = params.vector(), np.asarray(wind, dtype=float)
    n = t.size
    outputs, omega = np.empty((n, len(OUTPUT_NAMES))), np.empty((n, 3))
    energy, L = np.empty(n), np.empty((n, 3))
    for k in np.unique(charts):
        idx = np.nonzero(charts == k)[0]
        model, xs = full_model(int(k), laminar), states[idx].T
        outputs[idx] = np.array(model.outputs.map(idx.size)(xs, wind, p)).T
        e, ang, om = (np.array(v) for v in model.invariants.map(idx.size)(xs, p)[:3])
        energy[idx], L[idx], omega[idx] = e.ravel(), ang.T, om.T
    return Flight(t, outputs, omega, energy, L, charts, **extra)


def fly_scipy(params: FullParameters, t_end: float, initial: InitialConditions | tuple | None = None,
        *, laminar: str = "invariant", wind=(0.0, 0.0, 0.0), t_eval=None,
        method: str = "DOP853", rtol: float = 1e-10, atol: float = 1e-12,
        switch_threshold: float = SWITCH_THRESHOLD, floor: bool = False,
        max_segments: int = 100_000, compiled_rhs=None) -> Flight:
    """Integrate the full model from ``initial`` (InitialConditions or (chart, x)) to t_end (s).

    Samples are taken at ``t_eval`` (default: 501 points) up to landing. compiled_rhs: None (CasADi's
    Functions), or a callable (chart, x, wind, p) -> xdot evaluating the same right-hand side compiled
    (benchmarks: SciPy with the rhs the embedded solvers use).
    """
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be a positive finite time in s, got {t_end!r}")
    if initial is None:
        initial = InitialConditions()
    chart, x = initial_state(initial) if isinstance(initial, InitialConditions) else initial
    x = np.asarray(x, dtype=float)
    t_eval = np.linspace(0.0, t_end, 501) if t_eval is None else np.asarray(t_eval, dtype=float)
    p = params.vector()
    wind = np.asarray(wind, dtype=float)
    t, segments, switches, nfev, landing = 0.0, [], [], 0, None
    for _ in range(max_segments):
        model = full_model(chart, laminar)

        def rhs(_t, y, model=model, chart=chart):
            if compiled_rhs is not None:
                return compiled_rhs(chart, y, wind, p)
            return np.asarray(model.rhs(y, wind, p)).ravel()

        def jac(_t, y, model=model):
            return np.asarray(model.jac_x(y, wind, p))

        def chart_event(_t, y):
            return chart_boundary(y[3], switch_threshold)
        chart_event.terminal, chart_event.direction = True, -1

        def floor_event(_t, y):
            return y[2]
        floor_event.terminal, floor_event.direction = True, -1

        events = [chart_event] + ([floor_event] if floor else [])
        kwargs = {"jac": jac} if method in ("Radau", "BDF", "LSODA") else {}
        sol = solve_ivp(rhs, (t, t_end), x, method=method, rtol=rtol, atol=atol,
                        events=events, dense_output=True, **kwargs)
        nfev += sol.nfev
        if sol.status < 0:
            raise FlightError(f"integration failed at t = {sol.t[-1]:.9g} s: {sol.message}")
        t_stop = sol.t[-1]
        mask = (t_eval >= t) & (t_eval <= t_stop)
        if mask.any():
            xs = sol.sol(t_eval[mask])
            segments.append((t_eval[mask], xs, chart, model))
        x, t = sol.y[:, -1], t_stop
        if not np.isfinite(x).all():
            raise FlightError(f"non-finite state at t = {t:.9g} s")
        if sol.status == 1 and floor and sol.t_events[1].size:
            landing = float(sol.t_events[1][0])
            break
        if sol.status == 1:   # chart switch
            new = best_chart(axis_of(x, chart))
            switches.append((t, chart, new))
            x, chart = change_chart(x, chart, new), new
            continue
        break
    else:
        raise FlightError(f"more than {max_segments} chart switches before t = {t:.9g} s")
    ts, xs, charts, seen = [], [], [], set()
    for ts_seg, xs_seg, k, _ in segments:
        keep = np.array([tt not in seen for tt in ts_seg])   # a sample at a switch time once
        seen.update(ts_seg.tolist())
        ts.append(ts_seg[keep]); xs.append(xs_seg[:, keep].T); charts.append(np.full(keep.sum(), k))
    return flight_from_states(np.concatenate(ts), np.vstack(xs), np.concatenate(charts), params, wind,
                              laminar=laminar, switches=switches, landing_time=landing,
                              final_state=(chart, x), nfev=nfev)

"""A flight of any OdeModel by fixed-step RK4 as the fits integrate it, with its events and charts handled
as the FMU handles them: the start values and the initial chart from the parameters, a state event
located in the step where its indicator falls through 0 (a reset replaces the state, a stop freezes
it), the chart rule applied after every step through the transition maps. The fits take its phases,
node charts and states as their start (fits/model_nlp)."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from beermat_fmi.fmu_build import OdeModel, load_model

SUBSTEPS = 2           # RK4 steps per sample interval
NODE_EVERY = 5         # samples between shooting nodes
BISECTIONS = 60        # halvings of a step that locate an event in it


@dataclass
class Lowered:
    """A model as the fits use it: its ModelSpec, FmuInterface and an RK4 step per mode."""
    spec: object
    itf: object
    steps: list             # per mode: (t, x, u, p, h) -> x(t + h), one RK4 step (SX Function)
    intervals: list         # per mode: (t, x, u, p, d) -> x(t + d), SUBSTEPS RK4 steps (SX Function)

    def mode(self, chart: int, p) -> int:
        """chart * n_variant + the variant of the option codes in p (as model_mode in C)."""
        v = 0
        for i, n in self.spec.variant_params:
            v = v * n + int(round(float(p[i])))
        return chart * self.spec.n_variant + v

    def event_kind(self, index: int) -> str | None:
        """'stop', 'reset', or None (the chart rule's indicator, which is no event of the motion)."""
        if index == self.spec.stop_event:
            return "stop"
        if index in self.spec.resets:
            return "reset"
        return None


def _lowered(model: OdeModel) -> Lowered:
    cached = model.__dict__.get("_fit_lowered")
    if cached is not None:
        return cached
    spec, itf = model.spec(), model.interface()
    steps = []
    for k, f in enumerate(spec.rhs):
        t, x, u, p, h = (ca.SX.sym(n, f.size1_in(i) if i < 4 else 1) for i, n in enumerate(("t", "x", "u", "p", "h")))
        k1 = f(t, x, u, p)
        k2 = f(t + h / 2, x + h / 2 * k1, u, p)
        k3 = f(t + h / 2, x + h / 2 * k2, u, p)
        k4 = f(t + h, x + h * k3, u, p)
        steps.append(ca.Function(f"rk4_{k}", [t, x, u, p, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)]))
    intervals = []
    for k, step in enumerate(steps):
        t, x, u, p, d = (ca.SX.sym(n, step.size1_in(i)) for i, n in enumerate(("t", "x", "u", "p", "d")))
        y = x
        for i in range(SUBSTEPS):
            y = step(t + i * d / SUBSTEPS, y, u, p, d / SUBSTEPS)
        intervals.append(ca.Function(f"interval_{k}", [t, x, u, p, d], [y]))
    model.__dict__["_fit_lowered"] = low = Lowered(spec, itf, steps, intervals)
    return low


def lower(model) -> Lowered:
    """The Lowered model of an OdeModel or of 'file.py:function' / 'package.module:function'."""
    if isinstance(model, str):
        model = load_model(model)
    if not isinstance(model, OdeModel):
        raise ValueError(f"fitting needs an OdeModel description, got {type(model).__name__}")
    return _lowered(model)


@dataclass
class Flight:
    """States, charts and outputs at the sample times, and the events: (time, indicator index, kind) with
    kind 'stop', 'reset' or 'reset_stop' (a reset whose stop_when stopped the motion)."""
    low: Lowered
    t: np.ndarray
    x: np.ndarray
    chart: np.ndarray
    y: np.ndarray
    events: list
    stopped_at: float | None

    def column(self, name: str) -> np.ndarray:
        """A state's or an output's values at the samples."""
        spec = self.low.spec
        if name in spec.state_names:
            return self.x[:, spec.state_names.index(name)]
        return self.y[:, spec.output_names.index(name)]

    def brackets(self) -> list:
        """Per event, the index of the first sample after it."""
        return [int(np.searchsorted(self.t, tau, side="right")) for tau, _, _ in self.events]

    def node_charts(self) -> tuple:
        return tuple(int(self.chart[k]) for k in range(0, self.t.size, NODE_EVERY))

    def structure(self) -> tuple:
        """What the fit's NLP is built from: the events' indicators, kinds and sample brackets, and the
        node charts."""
        return tuple((i, kind, b) for (_, i, kind), b in zip(self.events, self.brackets())), self.node_charts()


def _g(low: Lowered, chart: int, t, x, u, p) -> np.ndarray:
    if not low.spec.events:
        return np.zeros(0)
    return np.array(low.spec.events[chart](t, x, u, p)).ravel()


def fly(low: Lowered, t, p, ic, u, stop_on: bool = True) -> Flight:
    """The flight through the sample times t (s) from t[0] with parameters p (option codes included),
    initial conditions ic and constant inputs u, by RK4 (SUBSTEPS steps per sample interval)."""
    itf, spec = low.itf, low.spec
    t = np.asarray(t, float)
    chart = int(round(float(itf.initial_chart(ic, p))))
    x = np.array(itf.init[chart](ic, p)).ravel()
    if not np.isfinite(x).all():
        raise ValueError(f"the start state of {spec.identifier} is not finite: {x}")
    if not spec.n_event and spec.n_chart == 1:                # nothing to locate: one call for the whole run
        mode = low.mode(chart, p)
        run = low.intervals[mode].mapaccum("run", t.size - 1, [1], [0])
        xs = np.array(run(t[None, :-1], x, u, p, np.diff(t)[None, :]))       # the states after each interval
        x_all = np.vstack([x, xs.T])
        ys = np.array(spec.outputs[0].map(t.size)(t, x_all.T, u, p)).T
        return Flight(low, t, x_all, np.zeros(t.size, int), ys.reshape(t.size, -1), [], None)
    xs, charts, ys, events = [], [], [], []
    frozen_y, stopped_at = None, None
    kinds = {i: low.event_kind(i) for i in range(spec.n_event)}
    if not stop_on:
        kinds[spec.stop_event] = None
    for k, tk in enumerate(t):
        if k:
            tc = t[k - 1]
            h = (tk - tc) / SUBSTEPS
            for _ in range(SUBSTEPS):
                if stopped_at is not None:
                    break
                tc, x, chart, stopped_at, frozen_y = _substep(low, kinds, tc, h, x, chart, u, p, events)
        xs.append(x.copy())
        charts.append(chart)
        ys.append(frozen_y if stopped_at is not None else np.array(spec.outputs[chart](tk, x, u, p)).ravel())
    return Flight(low, t, np.array(xs), np.array(charts), np.array(ys), events, stopped_at)


def _substep(low, kinds, tc, h, x, chart, u, p, events):
    """One RK4 substep of size h from (tc, x): located events handled, the chart rule applied after it.
    Returns (time, state, chart, stop time or None, frozen outputs or None)."""
    spec = low.spec
    t_end = tc + h
    while True:
        mode = low.mode(chart, p)
        g0 = _g(low, chart, tc, x, u, p)
        x1 = np.array(low.steps[mode](tc, x, u, p, t_end - tc)).ravel()
        g1 = _g(low, chart, t_end, x1, u, p)
        crossed = [i for i, kind in kinds.items() if kind and g0[i] > 0 and g1[i] <= 0]
        if not crossed:
            x, tc = x1, t_end
            break
        lo, hi = 0.0, t_end - tc                  # the first crossing: bisect the step size
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            xm = np.array(low.steps[mode](tc, x, u, p, mid)).ravel()
            if any(_g(low, chart, tc + mid, xm, u, p)[i] <= 0 for i in crossed):
                hi = mid
            else:
                lo = mid
        x = np.array(low.steps[mode](tc, x, u, p, hi)).ravel()
        tc = tc + hi
        g = _g(low, chart, tc, x, u, p)
        i = min(crossed, key=lambda j: g[j])
        if kinds[i] == "stop":
            events.append((tc, i, "stop"))
            return tc, x, chart, tc, np.array(spec.outputs[chart](tc, x, u, p)).ravel()
        new, stop = (np.array(v).ravel() for v in spec.resets[i](tc, x, u, p))
        x = new
        if stop[0] > 0:
            events.append((tc, i, "reset_stop"))
            return tc, x, chart, tc, np.array(spec.outputs[chart](tc, x, u, p)).ravel()
        events.append((tc, i, "reset"))
        if t_end - tc <= 1e-15 * max(1.0, abs(t_end)):
            break
    if spec.chart_next:
        nxt = int(round(float(spec.chart_next[chart](x))))
        if nxt != chart:
            x = np.array(spec.chart_change[(chart, nxt)](x)).ravel()
            chart = nxt
    return tc, x, chart, None, None

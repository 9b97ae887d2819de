"""Checking a model's generated C against its CasADi description, item by item, at random points.

``verify(model)`` writes the FMU's C sources (or takes a folder of them), compiles them with
``c/probe.c`` into a library, and compares, in every chart and variant: the right-hand side, the
Jacobian (against CasADi's and against central differences of the C right-hand side) and df/dt, the
outputs, the directional and adjoint derivatives, the event indicators and their rates, the resets,
the chart rule with its transition maps, and the initial state and chart. The points: states about
the start state (each within its nominal), parameters inside their declared ranges (about their
defaults where a range is open), inputs about their start, times within the default experiment.
"""

from __future__ import annotations

import ctypes
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import codegen, compiler
from .fmu import load_interface, write_sources

PROBE_C = codegen.C_DIR / "probe.c"
#: relative tolerance of C against CasADi (the same expressions: rounding only) and against differences
EXACT, DIFFERENCES = 1e-9, 1e-5

_DP = ctypes.POINTER(ctypes.c_double)


@dataclass
class Check:
    """One item: its largest relative error over the points, the tolerance, and how many points it saw."""
    name: str
    error: float
    tolerance: float
    points: int
    detail: str = ""

    @property
    def passed(self) -> bool:
        return self.error <= self.tolerance          # an item no point reached (points 0) passes, said so


class _Probe:
    """The compiled model functions (c/probe.c)."""

    def __init__(self, path: Path):
        self.lib = ctypes.CDLL(str(path))
        sizes = (ctypes.c_int * 7)()
        self.lib.bm_probe_sizes(sizes)
        self.nx, self.nu, self.np, self.ny, self.nchart, self.nevent, self.nic = list(sizes)

    @staticmethod
    def _arr(values, n=None):
        a = np.ascontiguousarray(values if n is None else np.zeros(n), dtype=float)
        return a, a.ctypes.data_as(_DP)

    def call(self, name: str, chart, t, x, u, p, *arrays, n_out: int = 1):
        """bm_probe_<name>(chart, t, x, u, p, *arrays): (status, the last n_out arrays as written)."""
        args = [ctypes.c_int(chart), ctypes.c_double(t)]
        keep = []
        for a in (x, u, p, *arrays):
            arr, ptr = self._arr(a)
            keep.append(arr)
            args.append(ptr)
        status = getattr(self.lib, f"bm_probe_{name}")(*args)
        return status, keep[len(keep) - n_out:]


def _library(itf, sources: Path | None, out: Path) -> Path:
    src = out / "sources"
    if sources is None:
        src.mkdir(parents=True)
        write_sources(itf, 3, src)
    else:
        src = Path(sources)
    files = [src / f"{itf.identifier}_casadi.c", src / f"{itf.identifier}_model.c", src / f"{itf.identifier}_fmu.c",
             PROBE_C]
    lib = out / f"probe{compiler.shared_library_suffix()}"
    compiler.compile_shared(files, lib, [src, codegen.C_DIR])
    return lib


def _points(itf, n: int, rng) -> list:
    """(t, x in the start chart, u, p without options) at n random points."""
    params = itf.by_kind("param")
    ic, p_default = itf.default_vectors()
    p0 = np.array(p_default[:len(params)])
    chart = int(float(itf.initial_chart(ic, p_default)))
    x0 = np.array(itf.init[chart](ic, p_default)).ravel()
    nominal = np.array([v.nominal or max(abs(x), 1.0) for v, x in zip(itf.by_kind("state"), x0)])
    u0 = np.array([float(v.start) for v in itf.by_kind("input")])
    stop = float(itf.experiment["stopTime"])
    out = []
    for _ in range(n):
        p = []
        for v, value in zip(params, p0):
            lo = v.low if v.low is not None else (value - max(abs(value), 1.0) if v.high is None else v.high - 2 * max(abs(value), 1.0))
            hi = v.high if v.high is not None else value + max(abs(value), 1.0) * (0.5 if v.low is not None else 1.0)
            lo = max(lo, value - 10 * max(abs(value), 1.0))
            hi = min(hi, value + 10 * max(abs(value), 1.0))
            draw = rng.uniform(lo, hi)
            p.append(draw if not (v.low_open and draw <= v.low) else 0.5 * (v.low + hi))
        out.append((rng.uniform(0, stop), x0 + rng.uniform(-1, 1, x0.size) * nominal,
                    u0 + rng.uniform(-1, 1, u0.size), np.array(p)))
    return out


def _rel(a, b) -> float:
    """max |a - b| relative to the largest entry of a or b (0 for two zero vectors); where either is not
    finite both must be so at the same entries."""
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    finite = np.isfinite(a) & np.isfinite(b)
    if not np.array_equal(np.isfinite(a), np.isfinite(b)):
        return math.inf
    a, b = a[finite], b[finite]
    scale = max(float(np.max(np.abs(a), initial=0.0)), float(np.max(np.abs(b), initial=0.0)))
    return float(np.max(np.abs(a - b)) / scale) if scale > 0 else 0.0


def verify(model, points: int = 20, seed: int = 0, sources: Path | str | None = None) -> list[Check]:
    """The checks of model's generated C (an OdeModel, FmuInterface or a reference load_interface takes);
    ``sources``: a folder of the model's generated sources to check instead of generating them."""
    itf = load_interface(model)
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory(prefix="beermat-verify-") as tmp:
        probe = _Probe(_library(itf, None if sources is None else Path(sources), Path(tmp)))
        checks = _run(itf, probe, _points(itf, points, rng), rng)
        del probe
    return checks


def _run(itf, probe: _Probe, pts: list, rng) -> list[Check]:
    spec = itf.spec
    acc: dict = {}

    def record(name, err, tol, detail=""):
        e, tl, n, d = acc.get(name, (0.0, tol, 0, detail))
        acc[name] = (max(e, err), tl, n + 1, d or detail)
    nv = spec.n_variant
    jacobians, event_rates = spec.jacobians(), spec.event_rates()
    for t, x, u, p_base in pts:
        for mode in range(spec.n_mode):
            chart, variant = divmod(mode, nv)
            p = np.concatenate([p_base, _option_codes(spec, variant)])
            _compare_equations(spec, jacobians[mode], probe, chart, mode, t, x, u, p, rng, record)
            _compare_events(spec, event_rates, probe, chart, mode, t, x, u, p, record)
        _compare_charts(spec, probe, x, record)
    _compare_initial(itf, probe, pts, record)
    checks = [Check(name, e, tol, n, d) for name, (e, tol, n, d) in acc.items()]
    if spec.n_chart > 1 and "chart rule and transition maps" not in acc:
        checks.append(Check("chart rule and transition maps", 0.0, EXACT, 0,
                            "no point reached a chart boundary: the transition maps were not exercised"))
    return checks


def _option_codes(spec, variant: int) -> np.ndarray:
    codes = []
    for _, n in reversed(spec.variant_params):
        codes.append(variant % n)
        variant //= n
    return np.array(codes[::-1], float)


def _compare_equations(spec, jacobian, probe, chart, mode, t, x, u, p, rng, record):
    f = spec.rhs[mode]
    _, (xdot,) = probe.call("rhs", chart, t, x, u, p, np.zeros(spec.n_x))
    record("right-hand side", _rel(xdot, f(t, x, u, p)), EXACT)
    J_ref, T_ref = jacobian(t, x, u, p)
    _, (J, T) = probe.call("jac", chart, t, x, u, p, np.zeros(spec.n_x ** 2), np.zeros(spec.n_x), n_out=2)
    J = J.reshape(spec.n_x, spec.n_x).T                     # column-major
    record("Jacobian df/dx (CasADi)", _rel(J, np.array(ca.densify(J_ref))), EXACT)
    record("df/dt (CasADi)", _rel(T, T_ref), EXACT)
    fd = np.zeros_like(J)
    for j in range(spec.n_x):
        h = 1e-6 * max(abs(x[j]), 1.0)
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        _, (fp,) = probe.call("rhs", chart, t, xp, u, p, np.zeros(spec.n_x))
        _, (fm,) = probe.call("rhs", chart, t, xm, u, p, np.zeros(spec.n_x))
        fd[:, j] = (fp - fm) / (2 * h)
    record("Jacobian df/dx (central differences of the C rhs)", _rel(J, fd), DIFFERENCES)
    y_ref = spec.outputs[chart](t, x, u, p)
    _, (y,) = probe.call("outputs", chart, t, x, u, p, np.zeros(max(spec.n_y, 1)))
    record("outputs", _rel(y[:spec.n_y], y_ref), EXACT)
    sx, su = rng.normal(size=spec.n_x), rng.normal(size=spec.n_u)
    by, bf = rng.normal(size=spec.n_y), rng.normal(size=spec.n_x)
    xs, us = ca.SX.sym("x", spec.n_x), ca.SX.sym("u", spec.n_u)
    F = ca.vertcat(f(t, xs, us, p), spec.outputs[chart](t, xs, us, p))
    dF = ca.Function("dF", [xs, us], [ca.jacobian(F, ca.vertcat(xs, us))])
    JF = np.array(dF(x, u))
    _, (dx, dy) = probe.call("directional", chart, t, x, u, p, sx, su, np.zeros(spec.n_x), np.zeros(max(spec.n_y, 1)),
                              n_out=2)
    ref = JF @ np.concatenate([sx, su])
    record("directional derivative J v", _rel(np.concatenate([dx, dy[:spec.n_y]]), ref), EXACT)
    _, (bx, bu) = probe.call("adjoint", chart, t, x, u, p, bf, by, np.zeros(spec.n_x), np.zeros(max(spec.n_u, 1)),
                             n_out=2)
    ref = np.concatenate([bf, by]) @ JF
    record("adjoint derivative v^T J", _rel(np.concatenate([bx, bu[:spec.n_u]]), ref), EXACT)


def _compare_events(spec, event_rates, probe, chart, mode, t, x, u, p, record):
    if not spec.n_event:
        return
    g_ref, gdot_ref = event_rates[mode](t, x, u, p)
    _, (g, gdot) = probe.call("events", chart, t, x, u, p, np.zeros(spec.n_event), np.zeros(spec.n_event), n_out=2)
    record("event indicators", _rel(g, g_ref), EXACT)
    record("event indicator rates dg/dt", _rel(gdot, gdot_ref), EXACT)
    for i, reset in spec.resets.items():
        new_ref, stop_ref = reset(t, x, u, p)
        lib = probe.lib
        xa, xn, st = (np.ascontiguousarray(v, float) for v in (x, np.zeros(spec.n_x), np.zeros(1)))
        ua, pa = np.ascontiguousarray(u, float), np.ascontiguousarray(p, float)
        status = lib.bm_probe_reset(ctypes.c_int(i), ctypes.c_int(chart), ctypes.c_double(t), xa.ctypes.data_as(_DP),
                                    ua.ctypes.data_as(_DP), pa.ctypes.data_as(_DP), xn.ctypes.data_as(_DP),
                                    st.ctypes.data_as(_DP))
        ok = status == 1
        record(f"reset of event indicator {i}", _rel(xn, new_ref) + _rel(st, stop_ref) if ok else math.inf, EXACT)


def _compare_charts(spec, probe, x, record):
    if spec.n_chart < 2:
        return
    for chart in range(spec.n_chart):
        nxt = int(round(float(spec.chart_next[chart](x))))
        expected = x if nxt == chart else np.array(spec.chart_change[(chart, nxt)](x)).ravel()
        c = ctypes.c_int(chart)
        xa = np.ascontiguousarray(x, float).copy()
        status = probe.lib.bm_probe_chart_update(ctypes.byref(c), xa.ctypes.data_as(_DP))
        ok = status == int(nxt != chart) and c.value == nxt
        name = "chart rule and transition maps" if nxt != chart else "chart rule (chart kept)"
        record(name, _rel(xa, expected) if ok else math.inf, EXACT,
               "each point in every chart: the chart the rule picks and the state mapped into it")


def _compare_initial(itf, probe, pts, record):
    params = itf.by_kind("param")
    ic0 = np.array(itf.default_vectors()[0])
    n_opt = itf.spec.n_p - len(params)
    for k, (_, _, _, p_base) in enumerate(pts):
        ic = ic0 * (1 + 0.1 * np.sin(np.arange(ic0.size) + k))
        p = np.concatenate([p_base, np.zeros(n_opt)])
        chart_ref = int(round(float(itf.initial_chart(ic, p))))
        x_ref = np.array(itf.init[chart_ref](ic, p)).ravel()
        c = ctypes.c_int(-1)
        xa = np.zeros(itf.spec.n_x)
        ica, pa = np.ascontiguousarray(ic, float), np.ascontiguousarray(p, float)
        status = probe.lib.bm_probe_initial_state(ica.ctypes.data_as(_DP) if ic.size else None, pa.ctypes.data_as(_DP),
                                                  ctypes.byref(c), xa.ctypes.data_as(_DP))
        ok = status == 0 and c.value == chart_ref
        record("initial state and chart", _rel(xa, x_ref) if ok else math.inf, EXACT)


def format_checks(checks: list[Check]) -> str:
    """A table of the checks, one line each."""
    width = max(len(c.name) for c in checks)
    lines = [f"{'check':<{width}}  {'max rel. error':>14}  {'tolerance':>9}  {'points':>6}  result"]
    for c in checks:
        lines.append(f"{c.name:<{width}}  {c.error:>14.3g}  {c.tolerance:>9.0e}  {c.points:>6}  "
                     + ("FAILED" if not c.passed else "not reached" if not c.points else "ok"))
    return "\n".join(lines)

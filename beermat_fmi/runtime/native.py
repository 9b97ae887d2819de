"""The embedded solvers (DOPRI54, ROW23, auto) from Python, through ctypes.

A model's CasADi Functions are code-generated, compiled together with the
same ``solver.c`` that goes into the Co-Simulation FMUs, and loaded; the
library is cached (``$BEERMAT_FMI_CACHE``, default ``~/.cache/beermat-fmi``)
under a hash of every source it was made from.
"""

from __future__ import annotations

import ctypes
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from beermat_fmi.fmu_build import codegen, compiler
from beermat_fmi.fmu_build.shared_lists import SOLVER_METHODS, SOLVER_STATS
from beermat_fmi.runtime.fmu_files import source_key

METHODS = {name: code for code, name in enumerate(SOLVER_METHODS)}
_STAT_NAMES = SOLVER_STATS
_DP = ctypes.POINTER(ctypes.c_double)
_IP = ctypes.POINTER(ctypes.c_int)
_LP = ctypes.POINTER(ctypes.c_long)
_LONG = np.dtype(ctypes.c_long)           # the C long arrays (statistics, counts)
_lock = threading.Lock()
_loaded: dict[str, "NativeModel"] = {}


class SolverError(RuntimeError):
    """The embedded solver failed; the message says what and at which time."""


def solver_method(name: str) -> int:
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown solver {name!r}; valid: {', '.join(METHODS)}") from None


@dataclass
class NativeResult:
    t: np.ndarray                 # output times reached
    x: np.ndarray                 # states at t (rows), each in its chart
    chart: np.ndarray
    event_time: float | None      # floor reached (s), if stop_at_event
    event_state: np.ndarray | None
    event_chart: int | None
    stats: dict
    step_t: np.ndarray            # accepted steps: time after the step
    step_h: np.ndarray            # and its size (s)
    step_method: np.ndarray       # 1 ROW23, 2 DOPRI54


class NativeModel:
    """A compiled model library: rhs, outputs and simulate through the embedded solvers."""

    def __init__(self, path: Path, warnings: str = ""):
        self.path = Path(path)
        self.warnings = warnings
        lib = ctypes.CDLL(str(self.path))
        self._lib = lib
        sizes = (ctypes.c_int * 6)()
        lib.bm_sizes(sizes)
        self.n_x, self.n_u, self.n_p, self.n_y, self.n_chart, self.stop_event = list(sizes)
        lib.bm_simulate.restype = ctypes.c_int
        ptr = ctypes.c_void_p      # integrate passes its arrays' addresses (a cast each costs ~2 us)
        lib.bm_simulate.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                    ctypes.c_double, ctypes.c_int, ptr, ptr, ptr,
                                    ctypes.c_int, ptr, ptr, ptr, ctypes.c_int, ptr, ptr,
                                    ptr, ptr, ptr, ctypes.c_long, ptr, ctypes.c_char_p, ctypes.c_int]
        for name in ("bm_rhs", "bm_outputs"):
            getattr(lib, name).argtypes = [ctypes.c_int, ctypes.c_double, _DP, _DP, _DP, _DP]

    def time_flight(self, x0, p, t_end: float, *, u=None, chart: int = 0, method: str = "auto",
                    rtol: float = 1e-6, atol: float = 1e-9, stop_at_event: bool = False,
                    repeats: int = 100) -> tuple[float, np.ndarray, dict]:
        """(seconds per flight, final state, stats), the flight repeated in C (benchmarks)."""
        lib = self._lib
        lib.bm_time_flight.restype = ctypes.c_double
        lib.bm_time_flight.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int,
                                       _DP, _DP, _DP, ctypes.c_double, ctypes.c_int, _DP, _LP]
        x0, p = self._vec(x0, self.n_x, "x0"), self._vec(p, self.n_p, "p")
        u = self._vec(np.zeros(self.n_u) if u is None else u, self.n_u, "u")
        x_end, stats = np.empty(self.n_x), np.zeros(len(SOLVER_STATS), dtype=_LONG)
        sec = lib.bm_time_flight(int(repeats), solver_method(method), rtol, atol, int(chart),
                                 x0.ctypes.data_as(_DP), u.ctypes.data_as(_DP), p.ctypes.data_as(_DP),
                                 float(t_end), int(stop_at_event), x_end.ctypes.data_as(_DP),
                                 stats.ctypes.data_as(_LP))
        if sec < 0:
            raise SolverError("benchmark flight failed")
        return sec, x_end, dict(zip(_STAT_NAMES, map(int, stats)))

    def flight_floor(self, x0, p, t_end: float, *, u=None, chart: int = 0, method: str = "auto",
                     rtol: float = 1e-6, atol: float = 1e-9, stop_at_event: bool = False, repeats: int = 100,
                     min_time: float = 0.2) -> tuple[dict, dict]:
        """({"flight", "rhs", "jac", "lu"}: seconds per flight and per evaluation, the evaluations timed on
        the points that flight visited, and "points": how many rhs and Jacobian points it recorded; the stats
        of that flight) -- the floor n_rhs t_rhs + n_jac t_jac + n_lu t_lu (benchmarks)."""
        lib = self._lib
        lib.bm_flight_floor.restype = ctypes.c_int
        lib.bm_flight_floor.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int,
                                        _DP, _DP, _DP, ctypes.c_double, ctypes.c_int, ctypes.c_double, _DP, _LP]
        x0, p = self._vec(x0, self.n_x, "x0"), self._vec(p, self.n_p, "p")
        u = self._vec(np.zeros(self.n_u) if u is None else u, self.n_u, "u")
        times, stats = np.zeros(6), np.zeros(len(SOLVER_STATS), dtype=_LONG)
        if lib.bm_flight_floor(int(repeats), solver_method(method), rtol, atol, int(chart), x0.ctypes.data_as(_DP),
                               u.ctypes.data_as(_DP), p.ctypes.data_as(_DP), float(t_end), int(stop_at_event),
                               float(min_time), times.ctypes.data_as(_DP), stats.ctypes.data_as(_LP)) != 0:
            raise SolverError("benchmark flight failed")
        timed = dict(zip(("flight", "rhs", "jac", "lu"), map(float, times[:4])))
        return {**timed, "points": (int(times[4]), int(times[5]))}, dict(zip(_STAT_NAMES, map(int, stats)))

    def time_functions(self, x, p, *, u=None, chart: int = 0, repeats: int = 100000) -> tuple[float, float]:
        """Seconds per call of the compiled right-hand side and Jacobian."""
        lib = self._lib
        lib.bm_time_functions.argtypes = [ctypes.c_int, ctypes.c_int, _DP, _DP, _DP, _DP]
        x, p = self._vec(x, self.n_x, "x"), self._vec(p, self.n_p, "p")
        u = self._vec(np.zeros(self.n_u) if u is None else u, self.n_u, "u")
        times = np.empty(2)
        lib.bm_time_functions(int(repeats), int(chart), x.ctypes.data_as(_DP), u.ctypes.data_as(_DP),
                              p.ctypes.data_as(_DP), times.ctypes.data_as(_DP))
        return float(times[0]), float(times[1])

    @staticmethod
    def _vec(v, n: int, what: str) -> np.ndarray:
        a = np.ascontiguousarray(np.asarray(v, dtype=float).ravel())
        if a.size != n:
            raise ValueError(f"{what} must have {n} entries, got {a.size}")
        return a

    def _call(self, name: str, n_out: int, chart, t, x, u, p) -> np.ndarray:
        x = self._vec(x, self.n_x, "x")
        u = self._vec(np.zeros(self.n_u) if u is None else u, self.n_u, "u")
        p = self._vec(p, self.n_p, "p")
        out = np.empty(n_out)
        if getattr(self._lib, name)(int(chart), float(t), x.ctypes.data_as(_DP), u.ctypes.data_as(_DP),
                                    p.ctypes.data_as(_DP), out.ctypes.data_as(_DP)) != 0:
            raise SolverError(f"{name} failed")
        return out

    def rhs(self, x, p, u=None, chart: int = 0, t: float = 0.0) -> np.ndarray:
        return self._call("bm_rhs", self.n_x, chart, t, x, u, p)

    def outputs(self, x, p, u=None, chart: int = 0, t: float = 0.0) -> np.ndarray:
        return self._call("bm_outputs", self.n_y, chart, t, x, u, p)

    def one_step(self, x0, p, h: float, *, method: str = "ROW23", u=None, t0: float = 0.0,
                 chart: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """One step of fixed size h (s) from x0: (the new state, the method's error estimate)."""
        x0, p = self._vec(x0, self.n_x, "x0"), self._vec(p, self.n_p, "p")
        u = self._vec(np.zeros(self.n_u) if u is None else u, self.n_u, "u")
        y1, err = np.empty(self.n_x), np.empty(self.n_x)
        msg = ctypes.create_string_buffer(512)
        lib = self._lib
        lib.bm_one_step.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int, _DP, _DP, _DP,
                                    _DP, _DP, ctypes.c_char_p, ctypes.c_int]
        if lib.bm_one_step(solver_method(method), float(h), float(t0), int(chart), x0.ctypes.data_as(_DP),
                           u.ctypes.data_as(_DP), p.ctypes.data_as(_DP), y1.ctypes.data_as(_DP),
                           err.ctypes.data_as(_DP), msg, len(msg)) != 0:
            raise SolverError(msg.value.decode())
        return y1, err

    def integrate(self, x0, p, t_out, *, u=None, t0: float = 0.0, chart: int = 0,
                 method: str = "auto", rtol: float = 1e-6, atol: float = 1e-9, h_fixed: float = 0.0,
                 stop_at_event: bool = False, log_steps: int = 0) -> NativeResult:
        """Integrate from x0 at t0 through every output time (reached exactly, in order)."""
        code = solver_method(method)
        x0 = self._vec(x0, self.n_x, "x0")
        p = self._vec(p, self.n_p, "p")
        u = self._vec(np.zeros(self.n_u) if u is None else u, self.n_u, "u")
        t_out = np.ascontiguousarray(np.asarray(t_out, dtype=float).ravel())
        if (t_out.size == 0 or not np.isfinite(t_out).all() or (t_out[1:] < t_out[:-1]).any()
                or not t_out[0] >= t0):
            raise ValueError("t_out must be finite, ascending and not before t0")
        if not 0 <= chart < self.n_chart:
            raise ValueError(f"chart must be in 0..{self.n_chart - 1}, got {chart}")
        n = t_out.size
        x_out = np.empty((n, self.n_x))
        chart_out = np.empty(n, dtype=np.intc)
        result = np.empty(2 + self.n_x)
        stats = np.zeros(len(SOLVER_STATS), dtype=_LONG)
        cap = int(log_steps)
        log_t, log_h = np.empty(max(cap, 1)), np.empty(max(cap, 1))
        log_m = np.empty(max(cap, 1), dtype=np.intc)
        log_n = np.zeros(1, dtype=_LONG)
        msg = ctypes.create_string_buffer(512)
        rows = self._lib.bm_simulate(
            code, float(rtol), float(atol), float(h_fixed), float(t0), int(chart),
            x0.ctypes.data, u.ctypes.data, p.ctypes.data, n, t_out.ctypes.data, x_out.ctypes.data,
            chart_out.ctypes.data, int(stop_at_event), result.ctypes.data, stats.ctypes.data,
            log_t.ctypes.data, log_h.ctypes.data, log_m.ctypes.data, cap, log_n.ctypes.data, msg, len(msg))
        if rows < 0:
            raise SolverError(msg.value.decode())
        hit = not np.isnan(result[0])
        k = int(log_n[0])
        return NativeResult(t_out[:rows], x_out[:rows], chart_out[:rows].astype(int),
                            float(result[0]) if hit else None,
                            result[1:1 + self.n_x].copy() if hit else None,
                            int(result[1 + self.n_x]) if hit else None,
                            dict(zip(_STAT_NAMES, map(int, stats))),
                            log_t[:k].copy(), log_h[:k].copy(), log_m[:k].astype(int))


def build_native(spec: codegen.ModelSpec, output: Path) -> NativeModel:
    """Generate, compile and load a model library (no cache)."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        codegen.generate(spec, tmp)
        sources = [tmp / f"{spec.identifier}_casadi.c", tmp / f"{spec.identifier}_model.c",
                   *(codegen.C_DIR / n for n in (*codegen.SOLVER_C, "model_problem.c", "native.c", "native_bench.c"))]
        tmp_out = tmp / output.name
        warnings = compiler.compile_shared(sources, tmp_out, [tmp, codegen.C_DIR])
        output.parent.mkdir(parents=True, exist_ok=True)
        tmp_out.replace(output)
    return NativeModel(output, warnings)


def native_model(key: str, make_spec: Callable[[], codegen.ModelSpec]) -> NativeModel:
    """The compiled library for spec ``key`` (built on first use, then cached on disk)."""
    with _lock:
        if key in _loaded:
            return _loaded[key]
        path = compiler.cache_dir() / f"{key}-{source_key()}{compiler.shared_library_suffix()}"
        lib = NativeModel(path) if path.exists() else build_native(make_spec(), path)
        _loaded[key] = lib
        return lib


def full_native(laminar: str = "invariant", extension: str | None = None) -> NativeModel:
    """The full model with the embedded solvers (with an extension of model.full.EXTENSIONS: its
    parameters after FullParameters' in p)."""
    from beermat_fmi.model import full
    full.laminar_form(laminar)
    full.extension_parameters(extension)
    key = f"BeerMat-{laminar}" + (f"-{extension}" if extension else "")
    return native_model(key, lambda: full.model(laminar, extension).spec())


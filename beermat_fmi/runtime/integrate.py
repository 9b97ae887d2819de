"""Full-model flights with the embedded solvers (DOPRI54, ROW23, auto) — the toolkit's fast path.

The same compiled solver as the Co-Simulation FMUs, called in-process. For
the independent SciPy reference see ``beermat_fmi.model.scipy_flight.fly_scipy``.
"""

from __future__ import annotations

import math

import numpy as np

from beermat_fmi.model import FullParameters, InitialConditions, initial_state
from beermat_fmi.model.scipy_flight import Flight, flight_from_states
from beermat_fmi.runtime.native import full_native


def fly_states(params: FullParameters, t_end: float, initial: InitialConditions | tuple | None = None, *,
               method: str = "auto", rtol: float = 1e-6, atol: float = 1e-9, t_eval=None,
               floor: bool = False, laminar: str = "invariant", wind=(0.0, 0.0, 0.0),
               log_steps: int = 0, extension: str | None = None, extra: dict | None = None):
    """The states of :func:`fly`'s flight without its outputs: (t (s), states (rows, each in its chart),
    charts, the native result). For callers that need states alone (the calibration's y(t)): the
    outputs and invariants, evaluated by CasADi, cost more than the flight."""
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be a positive finite time in s, got {t_end!r}")
    initial = InitialConditions() if initial is None else initial
    chart, x0 = initial_state(initial) if isinstance(initial, InitialConditions) else initial
    t_eval = np.arange(int(round(t_end / 0.002)) + 1) * 0.002 if t_eval is None else np.asarray(t_eval, float)
    t_out = t_eval[t_eval > 0]
    lib = full_native(laminar, extension)
    p = list(params.vector())
    if extension is not None:
        from beermat_fmi.model.full import EXTENSIONS
        values = dict(extra or {})
        p += [float(values.pop(name, default)) for name, default, *_ in EXTENSIONS[extension]]
        if values:
            raise ValueError(f"{', '.join(values)}: not parameters of the extension {extension}")
    elif extra:
        raise ValueError(f"{', '.join(extra)}: parameters of an extension, but no extension given")
    res = lib.integrate(x0, p, t_out, u=wind, chart=chart, method=method, rtol=rtol,
                       atol=atol, stop_at_event=floor, log_steps=log_steps)
    t = np.concatenate([[0.0], res.t]) if t_eval.size and t_eval[0] == 0 else res.t
    X = np.vstack([x0, res.x]) if t.size > res.t.size else res.x
    C = np.concatenate([[chart], res.chart]) if t.size > res.t.size else res.chart
    if res.event_time is not None:
        t, X, C = np.append(t, res.event_time), np.vstack([X, res.event_state]), np.append(C, res.event_chart)
    return t, X, C, res


def fly(params: FullParameters, t_end: float, initial: InitialConditions | tuple | None = None, *,
        method: str = "auto", rtol: float = 1e-6, atol: float = 1e-9, t_eval=None,
        floor: bool = False, laminar: str = "invariant", wind=(0.0, 0.0, 0.0),
        log_steps: int = 0, extension: str | None = None, extra: dict | None = None) -> Flight:
    """Fly the full model to t_end (s) or, with ``floor``, to the landing (z = 0).

    Samples at ``t_eval`` (default 2 ms apart, the paper's 500 fps) come from
    the solver's dense output, as in the Co-Simulation FMU. Stats and (with
    ``log_steps``) the accepted steps are in ``flight.native``. extension: one of
    ``model.full.EXTENSIONS``, its parameters' values in ``extra`` (name -> value; default theirs).
    """
    t, X, C, res = fly_states(params, t_end, initial, method=method, rtol=rtol, atol=atol, t_eval=t_eval,
                              floor=floor, laminar=laminar, wind=wind, log_steps=log_steps, extension=extension,
                              extra=extra)
    flight = flight_from_states(t, X, C, params, wind, laminar=laminar, landing_time=res.event_time,
                                final_state=(int(C[-1]), X[-1]), nfev=res.stats["nfev"])
    flight.native = res
    return flight

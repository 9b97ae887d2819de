"""Independent references for the FMU tests: SciPy's DOP853 on the CasADi right-hand sides.

Nothing here uses the project's C code (solver.c, the generated model or the
FMI layer): the full model goes through ``model.scipy_flight`` (SciPy with
the chart change as a terminal event), the effective theory through
``solve_ivp`` on ``effective.effective_model``.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from beermat_fmi.model import FullParameters, InitialConditions
from beermat_fmi.model.effective import effective_model
from beermat_fmi.model.parameters import EffectiveInitialConditions, EffectiveParameters
from beermat_fmi.model.scipy_flight import flight_from_states, fly_scipy

TIGHT = dict(method="DOP853", rtol=1e-12, atol=1e-13)
FULL_OUTPUTS = ("x", "y", "z", "vx", "vy", "vz", "Dx", "Dy", "Dz")


#: a throw that tumbles through several charts in 2 s
TUMBLING = dict(theta0=0.62, phi0=-1.03, dtheta0=15.0, dphi0=10.0, dpsi0=5.0)


def full_reference(values: dict, t_end: float, wind=(0.0, 0.0, 0.0), floor: bool = True):
    """(the flight, its landing time or None) of the full model with FMU-style parameter and start
    values by name; the flight's last sample is at t_end or, with the floor, at the landing."""
    params = FullParameters().replace(**{k: v for k, v in values.items() if k in FullParameters.names()})
    ic = InitialConditions(**{k: v for k, v in values.items() if k in InitialConditions.field_names()})
    laminar = values.get("laminar", "invariant")
    flight = fly_scipy(params, t_end, ic, wind=wind, floor=floor, t_eval=np.linspace(0.0, t_end, 201),
                 laminar=laminar, **TIGHT)
    if flight.landing_time is not None:         # the state at the landing, as the last sample
        chart, x = flight.final_state
        end = flight_from_states([flight.landing_time], [x], [chart], params, wind, laminar=laminar)
        flight.t, flight.outputs = end.t, end.outputs
    return flight, flight.landing_time


def full_reference_schedule(values: dict, schedule):
    """The full model flown through [(duration, wind), ...] (no floor): outputs at the end of each."""
    params = FullParameters().replace(**{k: v for k, v in values.items() if k in FullParameters.names()})
    state = InitialConditions(**{k: v for k, v in values.items() if k in InitialConditions.field_names()})
    ends = []
    for duration, wind in schedule:
        flight = fly_scipy(params, duration, state, wind=wind, t_eval=np.array([duration]), **TIGHT)
        state = flight.final_state
        ends.append({n: float(flight[n][-1]) for n in FULL_OUTPUTS})
    return ends


def effective_reference(values: dict, t_end: float):
    """(landing time or None, final state) of the effective ODE, floor z = 0 terminal."""
    p = EffectiveParameters()
    flat = p.flat()
    flat.update({k: v for k, v in values.items() if k in flat})
    ic = EffectiveInitialConditions(**{k: v for k, v in values.items()
                                       if k in EffectiveInitialConditions.field_names()})
    rhs = effective_model()[0]
    pv = list(flat.values())

    def floor(_t, y):
        return y[2]
    floor.terminal, floor.direction = True, -1
    sol = solve_ivp(lambda _t, y: np.asarray(rhs(y, pv)).ravel(), (0.0, t_end), [v for _, v in ic.items()],
                    events=[floor], **TIGHT)
    landing = float(sol.t_events[0][0]) if sol.t_events[0].size else None
    return landing, sol.y[:, -1]

"""Profile-likelihood intervals of a model fit's values (fits/model_fit): where the RSS, with the value
held and everything else refitted, rises by RSS/dof of the fit (Delta chi2 = 1 in the units the errors are
scaled to)."""

from __future__ import annotations

import math

import numpy as np

from beermat_fmi.fits import profiles
from beermat_fmi.fits.model_fit import ModelFit, _fit_growing, _flights, _Problem


def profile_names(fit: ModelFit) -> list[str]:
    """The values a profile can be computed for: the parameters, and the start values of a single run."""
    return list(fit.parameters) + (list(fit.starts[0]) if len(fit.starts) == 1 else [])


def profile_interval(fit: ModelFit, name: str, steps: int = 8, bisections: int = 5) -> list:
    """[lo, hi] of `name` (None: open within steps doublings of its error from the best value)."""
    if name not in profile_names(fit):
        raise ValueError(f"{name!r}: no profile for it; profiles of: {', '.join(profile_names(fit)) or 'none'}"
                         + (" (start values only with one data file)" if len(fit.starts) > 1 else ""))
    problem = fit.problem
    others = [n for n in fit.names if n != name]
    best = {**fit.parameters, **fit.starts[0]} if len(fit.starts) == 1 else dict(fit.parameters)
    centre = float(best[name])
    error = fit.parameter_errors.get(name, fit.start_errors[0].get(name) if fit.start_errors else None)
    lo, hi, _ = problem.bounds[name]
    rss_hat, scale = fit.rss, fit.rss / fit.dof
    noises = fit.noise

    def rss_at(value, start):
        held = _Problem(problem.model, problem.data, others, {**problem.fixed, name: value}, allow_none=True,
                        start={n: v for n, v in problem.start.items() if n != name})
        c = {n: start[n] for n in held.fit_params}
        starts = [{n: start[n] if len(fit.starts) == 1 else s[n] for n in held.fit_starts} for s in fit.starts]
        if not others:
            return _rss_without_unknowns(held, noises), start
        try:
            solved, _, _ = _fit_growing(held, c, starts, noises, 300)
        except (RuntimeError, ValueError):
            return math.inf, start
        moved = {**start, **solved["c"], **(solved["starts"][0] if len(fit.starts) == 1 else {})}
        return solved["rss"], moved
    first = error if error and math.isfinite(error) and error > 0 else max(abs(centre), 1.0) * 0.01
    return profiles.interval(rss_at, centre, first, lo, hi, rss_hat + scale, best, steps, bisections)


def _rss_without_unknowns(problem: _Problem, noises: list) -> float:
    """The RSS of the runs flown with every value known (a profile of the only fitted value)."""
    rss = 0.0
    for run, flight, noise in zip(problem.runs, _flights(problem, {}, [{} for _ in problem.runs]), noises):
        for n, values in run["columns"].items():
            r = (flight.column(n) - values) / noise[n]
            rss += float(np.nansum(r ** 2))
    return rss

"""Parameters and start values of any OdeModel fitted to measured time series by multiple shooting
(CasADi + IPOPT), with Gauss-Newton errors, correlations and warnings; profile intervals in
fits/model_profiles.

The data (fits/model_data) give states or outputs at sample times. Each run is integrated by RK4
(SUBSTEPS steps per sample interval) from its start, which the model computes from the parameters
and start values (fitted ones are unknowns of the run); shooting nodes every NODE_EVERY samples are
unknowns with continuity constraints. Events are handled as the FMU handles them: a run is split
into phases at its reset and stop events, each event time an unknown with the constraint that its
indicator is 0 there, the next phase starting from the reset state (after a stop, or a reset with
stop_when > 0, the state is frozen). Charts change at shooting nodes, by the model's chart rule,
through its transition maps. Which samples fall in which phase and which chart each node uses come
from a flight of the start values and are found again from the fitted flight until they agree
(MAX_ROUNDS). Residuals are divided by each column's noise (declared, else estimated: from the
data's second differences, then from the fit's residuals); the covariance is the Gauss-Newton one
from the KKT matrix, scaled by RSS/dof.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from beermat_fmi.fits.model_data import DataError, ModelData, noise_from_differences
from beermat_fmi.fits.model_flight import Flight, fly, lower
from beermat_fmi.fits.model_nlp import Round

MAX_ROUNDS = 10
#: rms of the noise-normalised residuals above which the fit is said to miss the data
MISS_RATIO = 1.5
#: relative error above which a fitted value counts as not determined by the data
UNDETERMINED = 0.5
#: the least noise estimated for a column, relative to its largest value (data without noise)
NOISE_FLOOR = 1e-7


@dataclass
class ModelFit:
    """The fitted values: shared parameters and, per run, the fitted start values."""
    names: tuple                         # the fitted names: parameters first, then start values
    parameters: dict                     # fitted parameter -> value
    parameter_errors: dict
    starts: list                         # per run: fitted start value name -> value
    start_errors: list
    correlation: np.ndarray              # over parameters, then every run's start values
    correlation_names: list
    rss: float                           # sum of squared normalised residuals
    dof: int
    noise: list                          # per run: column -> the noise used (declared or estimated)
    noise_declared: list                 # per run: column -> whether it was declared
    residuals: list                      # per run: column -> fitted minus measured (SI units)
    iterations: int
    rounds: int
    values: list                         # per run: every parameter and start value the flight used
    flights: list = field(repr=False, default_factory=list)   # per run: the fitted Flight
    warnings: list = field(default_factory=list)
    problem: object = field(repr=False, default=None)         # what was fitted (for profiles, refits)

    @property
    def chi2_dof(self) -> float:
        return self.rss / self.dof

    def as_dict(self) -> dict:
        """JSON-ready: each parameter and its _err; start values (lists over runs where several)."""
        out = {}
        for name, value in self.parameters.items():
            out[name], out[f"{name}_err"] = value, self.parameter_errors[name]
        start_names = [n for n in self.names if n not in self.parameters]
        for name in start_names:
            vals = [s[name] for s in self.starts]
            errs = [e[name] for e in self.start_errors]
            out[name], out[f"{name}_err"] = (vals[0], errs[0]) if len(vals) == 1 else (vals, errs)
        out.update(chi2_dof=self.chi2_dof, dof=self.dof, iterations=self.iterations, rounds=self.rounds,
                   rms={name: [float(np.sqrt(np.nanmean(r ** 2))) for r in (run[name] for run in self.residuals)]
                        for name in self.residuals[0]},
                   noise=self.noise, correlation={"names": self.correlation_names,
                                                  "matrix": np.round(self.correlation, 6).tolist()},
                   warnings=self.warnings)
        return out


class _Problem:
    """What the fit needs of the model and the data: names, bounds, the columns' places."""

    def __init__(self, model, data: list, fit: list, fixed: dict, allow_none: bool = False, start: dict | None = None):
        self.model = model
        self.low = lower(model)
        self.data = data
        itf, spec = self.low.itf, self.low.spec
        self.param_names = [v.name for v in itf.by_kind("param")]
        self.ic_names = list(itf.ic_names)
        fit = list(dict.fromkeys(fit))
        if not fit and not allow_none:
            raise ValueError("give the names to fit (--fit NAME,...)")
        unknown = [n for n in fit + list(fixed) if n not in self.param_names and n not in self.ic_names]
        if unknown:
            raise ValueError(f"{', '.join(repr(n) for n in unknown)}: no parameter or settable start value of "
                             f"{spec.identifier}; parameters: {', '.join(self.param_names) or 'none'}; start values: "
                             f"{', '.join(self.ic_names) or 'none'}")
        self.fit_params = [n for n in fit if n in self.param_names]
        self.fit_starts = [n for n in fit if n in self.ic_names]
        self.fixed = dict(fixed)
        self.start = dict(start or {})
        not_fitted = [n for n in self.start if n not in fit]
        if not_fitted:
            raise ValueError(f"start values are guesses of fitted names; {', '.join(map(repr, not_fitted))} "
                             f"{'is' if len(not_fitted) == 1 else 'are'} not fitted (hold a value with fix)")
        held = [n for n in self.fixed if n in fit]
        if held:
            raise ValueError(f"{', '.join(map(repr, held))}: both fitted and held fixed")
        self.bounds = {v.name: (-math.inf if v.low is None else v.low, math.inf if v.high is None else v.high,
                                v.low_open) for v in itf.variables if v.kind in ("param", "ic") or v.start_ic is not None}
        self.runs = [self._run(d) for d in data]

    def _run(self, d: ModelData) -> dict:
        """A run's known values: p, ic, u, the option codes, the measured columns and their places."""
        itf = self.low.itf
        ic, p = itf.default_vectors()
        u = [float(v.start) for v in itf.by_kind("input")]
        options = {v.name: v for v in itf.by_kind("option")}
        inputs = {v.name: v.index for v in itf.by_kind("input")}
        for key, value in {**d.meta, **self.fixed, **self.start}.items():
            if key == "noise" or key.startswith("noise_"):
                continue
            if key in options:
                if value not in options[key].options:
                    raise DataError(f"{d.source}: '# {key}: {value}' is not one of {', '.join(options[key].options)}")
                p[options[key].index] = float(options[key].options.index(value))
                continue
            if not isinstance(value, float):
                raise DataError(f"{d.source}: '# {key}: {value}' is not a number")
            if key in self.param_names:
                p[self.param_names.index(key)] = value
            elif key in self.ic_names:
                ic[self.ic_names.index(key)] = value
            elif key in inputs:
                u[inputs[key]] = value
            else:
                raise DataError(f"{d.source}: '# {key}' is no parameter, start value, input or option of "
                                f"{self.low.spec.identifier}")
        columns = {}
        for name, values in d.columns.items():
            if name not in self.low.spec.state_names and name not in self.low.spec.output_names:
                raise DataError(f"{d.source}: column {name!r} is no state or output of {self.low.spec.identifier}; "
                                f"valid: {', '.join(dict.fromkeys((*self.low.spec.state_names, *self.low.spec.output_names)))}")
            if not np.isfinite(values).any():
                raise DataError(f"{d.source}: column {name!r} has no value")
            columns[name] = np.asarray(values, float)
        return dict(p=np.array(p), ic=np.array(ic), u=np.array(u), columns=columns, t=np.asarray(d.t, float))

    def check_bounds(self, name: str, value: float) -> None:
        lo, hi, low_open = self.bounds[name]
        if value < lo or value > hi or (low_open and value == lo):
            raise ValueError(f"the start value {value!r} of {name} lies outside its range "
                             f"{'(' if low_open else '['}{lo}, {hi}]")


def _noise(problem: _Problem, run: dict, d: ModelData) -> tuple[dict, dict]:
    noise, declared = {}, {}
    for name, values in run["columns"].items():
        given = d.noise(name)
        declared[name] = given is not None
        scale = float(np.nanmax(np.abs(values))) or 1.0
        noise[name] = given if given is not None else max(noise_from_differences(values), NOISE_FLOOR * scale)
    return noise, declared


def _values(problem: _Problem, run: dict, c: dict, s: dict) -> tuple[np.ndarray, np.ndarray]:
    """(p, ic) of a run with the fitted values c (parameters) and s (its start values)."""
    p, ic = run["p"].copy(), run["ic"].copy()
    for n, v in c.items():
        p[problem.param_names.index(n)] = v
    for n, v in s.items():
        ic[problem.ic_names.index(n)] = v
    return p, ic


def fit_model(model, data: list, fit, fixed: dict | None = None, *, start: dict | None = None,
              max_iter: int = 300) -> ModelFit:
    """Fit the parameters and start values named in `fit` of an OdeModel (or 'file.py:function',
    'package.module:function') to the ModelData runs `data`; `fixed` holds names at values for every run
    and `start` gives first guesses of fitted names (both over the files' own '# name: value' lines; the
    model's defaults where neither says)."""
    problem = _Problem(model, list(data), list(fit), dict(fixed or {}), start=start)
    for n in problem.fit_starts + problem.fit_params:
        for run in problem.runs:
            p, ic = _values(problem, run, {}, {})
            value = p[problem.param_names.index(n)] if n in problem.param_names else ic[problem.ic_names.index(n)]
            problem.check_bounds(n, float(value))
    noises = [_noise(problem, run, d) for run, d in zip(problem.runs, problem.data)]
    c = {n: float(problem.runs[0]["p"][problem.param_names.index(n)]) for n in problem.fit_params}
    starts = [{n: float(run["ic"][problem.ic_names.index(n)]) for n in problem.fit_starts} for run in problem.runs]
    result, rounds, total = None, 0, 0
    for reweight in (False, True):
        if reweight:         # undeclared noise: weigh the columns by their residuals (one column: no change)
            if all(all(decl.values()) for _, decl in noises) or sum(len(n) for n, _ in noises) == 1:
                break
            noises = [(_reestimated(noise, decl, res), decl) for (noise, decl), res
                      in zip(noises, _residuals(problem, result))]
        result, n_rounds, iterations = _fit_growing(problem, c, starts, [n for n, _ in noises], max_iter)
        c, starts = result["c"], result["starts"]
        rounds, total = rounds + n_rounds, total + iterations
    return _model_fit(problem, result, noises, rounds, total)


def _fit_growing(problem: _Problem, c: dict, starts: list, noises: list, max_iter: int):
    """The fit of all samples; if it fails from the start values, fits of the first quarter, then half of each
    run first, each starting from the last (a start far from the data: events or oscillations the start
    values misplace)."""
    try:
        return _fit_rounds(problem, c, starts, noises, max_iter)
    except RuntimeError:
        pass
    rounds = total = 0
    for fraction in (0.25, 0.5):
        try:
            solved, n, it = _fit_rounds(_window(problem, fraction), c, starts, noises, max_iter)
        except RuntimeError:
            continue
        c, starts, rounds, total = solved["c"], solved["starts"], rounds + n, total + it
    solved, n, it = _fit_rounds(problem, c, starts, noises, max_iter)
    return solved, rounds + n, total + it


def _window(problem: _Problem, fraction: float) -> _Problem:
    """The problem with only the first `fraction` of each run's samples (at least 3)."""
    part = copy.copy(problem)
    part.runs = []
    for run in problem.runs:
        n = max(3, int(fraction * run["t"].size))
        part.runs.append({**run, "t": run["t"][:n], "columns": {k: v[:n] for k, v in run["columns"].items()}})
    return part


def _reestimated(noise: dict, declared: dict, residuals: dict) -> dict:
    """Undeclared noises replaced by the rms of the fit's residuals in that column."""
    return {n: noise[n] if declared[n] else max(float(np.sqrt(np.nanmean(residuals[n] ** 2))), 1e-300)
            for n in noise}


def _residuals(problem: _Problem, result: dict) -> list:
    out = []
    for run, flight in zip(problem.runs, result["flights"]):
        out.append({n: flight.column(n) - v for n, v in run["columns"].items()})
    return out


def _flights(problem: _Problem, c: dict, starts: list) -> list[Flight]:
    flights = []
    for run, s in zip(problem.runs, starts):
        p, ic = _values(problem, run, c, s)
        flights.append(fly(problem.low, run["t"], p, ic, run["u"]))
    return flights


def _fit_rounds(problem: _Problem, c: dict, starts: list, noises: list, max_iter: int):
    """Fit, re-deriving the phases and node charts from the fitted flight until they agree."""
    flights = _flights(problem, c, starts)
    total = 0
    for round_number in range(1, MAX_ROUNDS + 1):
        nlp = Round(problem, flights, noises, max_iter)
        solved = nlp.solve(c, starts, flights)
        total += solved["iterations"]
        fitted = _flights(problem, solved["c"], solved["starts"])
        solved["flights"] = fitted
        if all(f.structure() == g.structure() for f, g in zip(fitted, flights)) and not solved["event_bound"]:
            return solved, round_number, total
        c, starts, flights = solved["c"], solved["starts"], fitted
    raise RuntimeError(f"the fit's events or charts kept changing over {MAX_ROUNDS} rounds (each round refits with "
                       "those of the last fitted flight); start closer to the data")


def _model_fit(problem: _Problem, result: dict, noises: list, rounds: int, iterations: int) -> ModelFit:
    cov, names = result["cov"], result["cov_names"]
    err = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(err, err)
    corr[~np.isfinite(corr)] = 0.0
    by_name = dict(zip(names, err))
    p_err = {n: float(by_name[n]) for n in problem.fit_params}
    s_err = [{n: float(by_name[f"{n}[{i}]"]) for n in problem.fit_starts} for i in range(len(problem.runs))]
    values = []
    for run, s in zip(problem.runs, result["starts"]):
        p, ic = _values(problem, run, result["c"], s)
        values.append({**dict(zip(problem.param_names, map(float, p))), **dict(zip(problem.ic_names, map(float, ic)))})
    fit = ModelFit(tuple(problem.fit_params + problem.fit_starts), dict(result["c"]), p_err, result["starts"], s_err,
                   corr, list(names), result["rss"], result["dof"], [n for n, _ in noises], [d for _, d in noises],
                   _residuals(problem, result), iterations, rounds, values, result["flights"], problem=problem)
    fit.warnings = _warnings(problem, fit)
    return fit


def _warnings(problem: _Problem, fit: ModelFit) -> list[str]:
    out = []
    checks = [(n, v, fit.parameter_errors[n]) for n, v in fit.parameters.items()]
    for i, (s, e) in enumerate(zip(fit.starts, fit.start_errors)):
        checks += [(f"{n}" + (f" (run {i + 1})" if len(fit.starts) > 1 else ""), s[n], e[n]) for n in s]
    for label, value, error in checks:
        lo, hi, _ = problem.bounds[label.split(" ")[0]]
        scale = max(abs(value), abs(lo) if math.isfinite(lo) else 0.0, abs(hi) if math.isfinite(hi) else 0.0, 1e-300)
        near = max(1e-6 * scale, 1e-2 * error if math.isfinite(error) else 0.0)    # IPOPT stays just inside
        if (math.isfinite(lo) and abs(value - lo) <= near) or (math.isfinite(hi) and abs(hi - value) <= near):
            out.append(f"{label} = {value:.6g} lies on its bound: the data push it further; its error is not meaningful")
        elif not error < UNDETERMINED * max(abs(value), 1e-300):
            out.append(f"{label} = {value:.6g} +- {error:.2g}: the data hardly determine it")
    declared = [n for run in fit.noise_declared for n, d in run.items() if d]
    if declared and math.sqrt(fit.chi2_dof) > MISS_RATIO:
        out.append(f"the residuals are {math.sqrt(fit.chi2_dof):.3g}x the declared noise: the model misses the data")
    for i, (run, noise, decl) in enumerate(zip(fit.residuals, fit.noise, fit.noise_declared)):
        for name, r in run.items():
            if not decl[name]:
                estimate = noise_from_differences(problem.runs[i]["columns"][name])
                rms = float(np.sqrt(np.nanmean(r ** 2)))
                if estimate > 0 and rms > 3 * estimate:
                    out.append(f"{problem.data[i].source}: {name}: the fit's rms {rms:.3g} is {rms / estimate:.3g}x the "
                               f"noise estimated from the data ({estimate:.3g}): the model misses the data")
    return out

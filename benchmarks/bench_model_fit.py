"""Model-fit benchmark: identify --model's multiple shooting against SciPy single shooting, at equal accuracy.

The problem: Van der Pol's mu and x(0) (examples/own_model_vdp.py, mu = 5) from a noisy x(t) over 5 s at
100 Hz (2 % noise), for five noise draws. The contenders, each with its best settings and reaching the
same optimum (checked: |delta mu| and |delta x0| below 1e-3 of their errors):

- the toolkit: beermat_fmi.fits.model_fit.fit_model (CasADi + IPOPT, Gauss-Newton Hessian, RK4 at two
  steps per sample, the model's compiled C nowhere: CasADi's virtual machine), from mu = 4;
- SciPy: scipy.optimize.least_squares (trust-region reflective, its Jacobian by finite differences)
  on solve_ivp (DOP853, rtol 1e-9: the loosest that reaches the equal optimum) of the same equations
  typed in NumPy, from mu = 4.

Besides the tool the two differ in the integrator (fixed-step RK4 inside the NLP against adaptive
DOP853) and in the derivatives (CasADi's exact ones against finite differences). Medians over the
draws, each fit once per draw.

Run: python3 benchmarks/bench_model_fit.py   (about a minute)
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from beermat_fmi.fits.model_data import ModelData
from beermat_fmi.fits.model_fit import fit_model

MODEL = f"{Path(__file__).resolve().parents[1] / 'examples' / 'own_model_vdp.py'}:model"
T = np.arange(0.0, 5.0001, 0.01)
MU, X0, SIGMA, DRAWS = 5.0, 2.0, 0.04, 5


def vdp(t, mu, x0, rtol):
    return solve_ivp(lambda _, y: [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]], (t[0], t[-1]), [x0, 0.0], t_eval=t,
                     method="DOP853", rtol=rtol, atol=rtol * 1e-2).y[0]


def scipy_fit(x, rtol=1e-9):
    res = least_squares(lambda q: vdp(T, q[0], q[1], rtol) - x, [4.0, 2.0], x_scale=[1.0, 0.1], xtol=1e-10)
    return res.x


def main():
    exact = vdp(T, MU, X0, 1e-12)
    ours, theirs, agree = [], [], []
    fit_model(MODEL, [ModelData(T, {"x": exact}, {}, "warm-up")], ["mu", "x"], start={"mu": 4.0})
    for seed in range(DRAWS):
        x = exact + np.random.default_rng(seed).normal(0, SIGMA, T.size)
        t0 = time.perf_counter()
        fit = fit_model(MODEL, [ModelData(T, {"x": x}, {}, f"draw {seed}")], ["mu", "x"], start={"mu": 4.0})
        ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        mu, x0 = scipy_fit(x)
        theirs.append(time.perf_counter() - t0)
        agree.append(max(abs(fit.parameters["mu"] - mu) / fit.parameter_errors["mu"],
                         abs(fit.starts[0]["x"] - x0) / fit.start_errors[0]["x"]))
    a, b = statistics.median(ours), statistics.median(theirs)
    print(f"Van der Pol mu = {MU}, x0 = {X0}: {T.size} samples of x, noise {SIGMA} ({100 * SIGMA / X0:.0f} %), "
          f"{DRAWS} draws")
    print(f"toolkit fit_model (multiple shooting, IPOPT)      {a:7.3f} s per fit (median)")
    print(f"SciPy least_squares on solve_ivp DOP853 rtol 1e-9  {b:7.3f} s per fit (median)")
    print(f"largest difference of the optima: {max(agree):.2g} of the errors (equal accuracy: < 1e-3)")
    print(f"SciPy / toolkit: {b / a:.2f}x")


if __name__ == "__main__":
    main()

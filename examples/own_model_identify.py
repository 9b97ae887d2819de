"""Your own model identified from data: Van der Pol's mu and x(0) from a noisy x(t) (Python API).

    python3 examples/own_model_identify.py [OUTDIR]

Flies the model's FMU (built into OUTDIR) at mu = 5 for 5 s, writes x(t) with 1 % noise as a data file,
fits mu and the start value of x by multiple shooting, and plots the data with the fitted flight.
"""

import numpy as np
from _common import OUT, plt, save

from beermat_fmi.fits.model_data import read_model_data
from beermat_fmi.fits.model_fit import fit_model
from beermat_fmi.fmu_build import build_fmu
from beermat_fmi.runtime.simulate import simulate

MODEL = f"{__file__.rsplit('/', 1)[0]}/own_model_vdp.py:model"
fmu = build_fmu(MODEL, 3, OUT / "build", platforms=["native"])
flight = simulate(fmu, values={"mu": 5.0, "rtol": 1e-10, "atol": 1e-12}, stop_time=5.0, output_interval=0.01,
                  outputs=["x"])
path = flight.to_csv(OUT / "vdp_data.csv", noise=0.02, seed=1)
fit = fit_model(MODEL, [read_model_data(path)], ["mu", "x"], start={"mu": 4.0})
print(f"mu = {fit.parameters['mu']:.4f} +- {fit.parameter_errors['mu']:.4f} (true 5), "
      f"x(0) = {fit.starts[0]['x']:.4f} +- {fit.start_errors[0]['x']:.4f} (true 2), chi2/dof = {fit.chi2_dof:.3f}")
data = read_model_data(path)
fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(data.t, data.columns["x"], ".", ms=2, color="grey", label="data (1 % noise)")
ax.plot(data.t, fit.flights[0].column("x"), "k", label=f"fit: mu = {fit.parameters['mu']:.3f}")
ax.set_xlabel("t / s")
ax.set_ylabel("x")
ax.legend()
ax.set_title("Van der Pol: mu and x(0) from x(t)")
save(fig, "own_model_identify.png")
np.testing.assert_allclose(fit.parameters["mu"], 5.0, atol=3 * fit.parameter_errors["mu"])

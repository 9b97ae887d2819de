"""The paper's Fig. (lambdas): lambda against (v0/omega0)^2 with the fit of lambda0, lambda1."""

import numpy as np
from _common import plt, save

from beermat_fmi.fits.identify import fit_paper_lambda, paper_flights
from beermat_fmi.model.effective import decay_rate_approx
from beermat_fmi.model.parameters import Disk, Environment

fit = fit_paper_lambda()
ratio, lam, err = paper_flights("rpm")
x = np.linspace(0, 1.1 * (ratio ** 2).max(), 100)
disk, air = Disk(), Environment()       # the beer mat in air, the paper's values
fig, ax = plt.subplots(figsize=(6, 4))
ax.errorbar(ratio ** 2, lam, yerr=err, fmt="o", label="per-flight lambda (paper's table)")
ax.plot(x, decay_rate_approx(fit.lambda0, fit.lambda1, disk.m, disk.r, air.rho, np.sqrt(x), 1.0),
        label=f"lambda0 = {fit.lambda0:.1f} +- {fit.lambda0_err:.1f}, lambda1 = {fit.lambda1:.1f} +- {fit.lambda1_err:.1f} /s")
ax.set_xlabel("(v0/omega0)^2 / m^2")
ax.set_ylabel("lambda / (1/s)")
ax.legend(fontsize=8)
save(fig, "lambda_fit.png")
print(fit)

"""The paper's Fig. (tis): tau = log 2 / lambda and t_i against v0/omega0, from its fit table."""

import csv
from importlib import resources

import numpy as np
from _common import plt, save

from beermat_fmi.fits.identify import paper_flights

ratio, lam, err = paper_flights("rpm")
with resources.files("beermat_fmi").joinpath("data", "paper_fit_results.csv").open() as f:
    rows = list(csv.DictReader(f))
t_i = np.array([float(r["t_i_s"]) for r in rows])
t_i_err = np.array([float(r["t_i_err_s"]) for r in rows])
tau = np.log(2) / lam
fig, ax = plt.subplots(figsize=(6, 4))
ax.errorbar(ratio, tau, yerr=np.log(2) * err / lam ** 2, fmt="o", label="tau = log 2 / lambda")
ax.errorbar(ratio, t_i, yerr=t_i_err, fmt="s", label="t_i")
ax.set_xlabel("v0/omega0 / m")
ax.set_ylabel("s")
ax.legend()
save(fig, "characteristic_times.png")
print(f"t_i << tau for every flight: max t_i/tau = {np.max(t_i / tau):.2f}")

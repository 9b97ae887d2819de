"""The paper's Fig. (y of t): sideways drift y(t) of the set-1 flight, full model and effective theory.

The full model's y(t) from its FMU, the effective ODE from its FMU, and the
closed form y(t) = -c2 g eps tau t_i log(1 + exp((t - tau)/t_i)) fitted to the
full model's samples (least squares), as the paper fits it to filmed flights.
"""

import numpy as np
from _common import SET1, plt, save
from scipy.optimize import least_squares

from beermat_fmi.model.effective import y_closed_form
from beermat_fmi.runtime.simulate import simulate

full = simulate("full", values=SET1, stop_time=1.0)
eff = simulate("effective", values={"z0": SET1["z0"], "vx0": SET1["vx0"], "omega0": SET1["dpsi0"]}, stop_time=1.0)
t, y = full["time"], full["y"]
flying = t < (full.landing_time or t[-1])
fit = least_squares(lambda q: y_closed_form(t[flying], *q) - y[flying], [0.4, 0.07, 0.3],
                    bounds=([0.01, 1e-3, 0.0], [5.0, 1.0, 5.0]))
tau, t_i, c2eps = fit.x
fig, ax = plt.subplots(figsize=(6, 4))
ax.plot(t, y, label="full model (FMU, CS)")
ax.plot(eff["time"], eff["y"], "--", label="effective theory (FMU)")
ax.plot(t[flying], y_closed_form(t[flying], *fit.x), ":", label=f"closed form: tau = {tau:.3f} s, t_i = {t_i:.3f} s")
ax.set_xlabel("t / s")
ax.set_ylabel("y / m")
ax.legend()
save(fig, "y_of_t.png")
print(f"closed-form fit to the full model: tau = {tau:.3f} s (lambda = {np.log(2) / tau:.2f} /s), "
      f"t_i = {t_i:.4f} s, c2 eps = {c2eps:.3f}; the paper's set 1: lambda = 1.753 /s, t_i = 0.0733 s")

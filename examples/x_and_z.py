"""The paper's Fig. (x and z of t) for the set-1 flight, with the appendix's closed forms fitted."""

import numpy as np
from _common import SET1, plt, save
from scipy.optimize import least_squares

from beermat_fmi.model.effective import x_closed_form, z_closed_form
from beermat_fmi.runtime.simulate import simulate

r = simulate("full", values=SET1, stop_time=1.0)
t = r["time"]
m = t < (r.landing_time or t[-1])
t, x, z = t[m], r["x"][m], r["z"][m]
fx = least_squares(lambda q: x_closed_form(t, SET1['vx0'], q[0]) - x, [1.0], bounds=([1e-3], [100.0]))
fz = least_squares(lambda q: z_closed_form(t, SET1['z0'], q[0], q[1], q[2], q[3], q[4]) - z,
                   [0.3, 0.1, 2.0, 0.4, 0.05], bounds=([0, 1e-3, 1.0, 0.01, 1e-3], [1, 5, 50, 5, 1]))
fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
a1.plot(t, x, label="full model (FMU)")
a1.plot(t, x_closed_form(t, SET1['vx0'], fx.x[0]), "--", label=f"v0 tau_x (1 - exp(-t/tau_x)), tau_x = {fx.x[0]:.2f} s")
a2.plot(t, z, label="full model (FMU)")
a2.plot(t, z_closed_form(t, SET1['z0'], *fz.x), "--", label="appendix z(t), fitted")
for a, n in ((a1, "x"), (a2, "z")):
    a.set_xlabel("t / s")
    a.set_ylabel(f"{n} / m")
    a.legend()
save(fig, "x_and_z.png")
print(f"tau_x = {fx.x[0]:.3f} s; z fit: eps = {fz.x[0]:.3f}, tau_z = {fz.x[1]:.3f} s, c_rel = {fz.x[2]:.2f}, "
      f"tau = {fz.x[3]:.3f} s, t_i = {fz.x[4]:.3f} s; rms {np.sqrt(np.mean(fz.fun ** 2)) * 1e3:.2f} mm")

"""The appendix's zero-spin experiment: omega0 = 0, small random tilts, 15.7 m/s from 0.98 m.

A non-spinning disk breaks the symmetry: it flies up or down. The paper filmed
about two thirds flying up. Prints the fraction and plots the landing points.
"""

import numpy as np
from _common import plt, save

from beermat_fmi.model.paper import LAUNCH_HEIGHT
from beermat_fmi.runtime.simulate import simulate

rng = np.random.default_rng(0)
N = 150
up, points = [], []
for _ in range(N):
    tilt, direction = abs(rng.normal(0.0, np.radians(2.0))), rng.uniform(0.0, 2 * np.pi)
    r = simulate("full", values={"z0": LAUNCH_HEIGHT, "vx0": 15.7, "vz0": 0.0, "dpsi0": 0.0, "theta0": tilt,
                                 "phi0": direction}, stop_time=4.0, output_interval=0.005)
    up.append(r["z"].max() > LAUNCH_HEIGHT + 0.05)
    points.append(r.landing_point or (r["x"][-1], r["y"][-1]))
up, points = np.array(up), np.array(points)
fig, ax = plt.subplots(figsize=(7, 3.8))
ax.scatter(points[up, 0], points[up, 1], s=10, label=f"flew up ({up.mean():.0%})")
ax.scatter(points[~up, 0], points[~up, 1], s=10, label=f"flew down ({1 - up.mean():.0%})")
ax.set_xlabel("x / m")
ax.set_ylabel("y / m (stretched)")
ax.margins(0.08)                                  # the landing points fill the frame (y stretched)
ax.legend(loc="best", fontsize=8, framealpha=0.9)
ax.set_title("Landing points of disks thrown without spin", fontsize=10)
save(fig, "zero_spin_landing.png")
print(f"{up.sum()} of {N} flew up ({up.mean():.0%}; the paper: about two thirds)")

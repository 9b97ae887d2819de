"""The paper's three numerical experiments (Figs. lift_magnus, only_magnus, only_lift) from the FMU.

All forces: the disk converges to backspin. c_lever = 0: no torque, the axis stays.
c_magnus = c_drag0 = 0: it oscillates about backspin without converging. 6 s, floor off.
"""

import numpy as np
from _common import plt, save

from beermat_fmi.runtime.simulate import simulate

START = {"z0": 1.0, "vx0": 2.62, "vz0": 0.05, "dpsi0": 49.0, "floor": False}
CASES = {"all forces": {}, "no lift torque (c_lever = 0)": {"c_lever": 0.0},
         "no Magnus, no zero-alpha drag": {"c_magnus": 0.0, "c_drag0": 0.0}}

fig, axes = plt.subplots(len(CASES), 1, figsize=(7, 8), sharex=True)
for ax, (name, change) in zip(axes, CASES.items()):
    r = simulate("full", values={**START, **change}, stop_time=6.0, output_interval=0.005)
    s = np.stack([r["Dx"], r["Dy"], r["Dz"]], 1) * np.sign(r["spin"])[:, None]
    b = np.stack([r["vy"], -r["vx"]], 1)
    b /= np.linalg.norm(b, axis=1)[:, None]
    azimuth = np.arctan2(b[:, 0] * s[:, 1] - b[:, 1] * s[:, 0], np.sum(b * s[:, :2], 1))
    elevation = np.arcsin(np.clip(s[:, 2], -1, 1))
    ax.plot(r["time"], -np.degrees(elevation), label="theta - pi/2 (elevation of the spin axis)")
    ax.plot(r["time"], np.where(np.abs(elevation) < np.radians(80), np.degrees(azimuth), np.nan),
            label="phi - phi0 - 3pi/2 (azimuth; drawn where the axis is tilted, |elevation| < 80°)")
    ax.set_title(f"{name} (FMU, Co-Simulation)", fontsize=9)
    ax.set_ylabel("from backspin / deg")
    print(f"{name}: backspin angle at 6 s = {np.degrees(r['backspin_angle'][-1]):.1f} deg")
axes[0].legend(fontsize=8)
axes[-1].set_xlabel("t / s")
save(fig, "orientation.png")

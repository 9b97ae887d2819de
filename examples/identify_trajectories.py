"""Identification from trajectories: "filmed" flights made by the full-model FMU (2.5 mm noise at
500 fps, as the paper's), written as flight files, read back, then
1. the full model's c_magnus, c_drag0, c_dyn fitted to them (and the FMU flown with the result),
2. the effective theory's constants fitted to the same flights.
Writes the data and fits as a figure: the effective theory misses part of the full model.
"""

import numpy as np
from _common import OUT, plt, save

from beermat_fmi.fits.flightdata import read_flight, write_flight
from beermat_fmi.fits.full_fit import fit_full, fmu_forward_check
from beermat_fmi.runtime.simulate import simulate
from beermat_fmi.model.throws import rpm_to_throw, throw_start_values
from beermat_fmi.fits.trajectory_fit import fit_effective

rng = np.random.default_rng(1)
files = []
for i, (ul, ur) in enumerate(((5000, 0), (6000, 1000), (7000, 0), (5000, 2000))):
    v0, w0 = rpm_to_throw(ul, ur)
    r = simulate("full", values={**throw_start_values(v0, w0), "rtol": 1e-10, "floor": False},
                 stop_time=0.5, output_interval=0.002, outputs=["x", "y", "z"])
    xyz = [r[n][:250] + rng.normal(0, 0.0025, 250) for n in ("x", "y", "z")]
    files.append(write_flight(OUT / f"flight{i + 1}.csv", r["time"][:250], xyz[1], x=xyz[0], z=xyz[2],
                              meta={"omega0": w0, "v0": v0}))
flights = [read_flight(f) for f in files]

full = fit_full(flights, start={"c_magnus": 4.0, "c_drag0": 0.1, "c_dyn": 1.0})
print("full model (truth c_magnus 3, c_drag0 0.2, c_dyn 0.5):")
for name, value in full.coefficients.items():
    print(f"  {name:>9} = {value:.4f} +- {full.errors[name]:.4f}")
fmu_rms = ", ".join(f"{1e3 * check['rms_data']:.2f}" for check in fmu_forward_check(full, flights))
print(f"  rms {1e3 * full.rms:.2f} mm; the FMU flown with the fit: rms {fmu_rms} mm")

eff = fit_effective(flights)
print(f"effective theory: lambda0 = {eff.lambda0:.1f} +- {eff.lambda0_err:.1f}, "
      f"lambda1 = {eff.lambda1:.1f} +- {eff.lambda1_err:.1f} /s, eps = {eff.constants['eps']:.3f}, "
      f"rms {1e3 * eff.rms:.2f} mm ({eff.note})")

THROWS = ("5000/0", "6000/1000", "7000/0", "5000/2000")
fig, axes = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
for k, (fl, r_full, r_eff) in enumerate(zip(flights, full.residuals, eff.residuals)):
    for ax, col, data in ((axes[0], 1, fl.y), (axes[1], 2, fl.z)):
        ax.plot(fl.t, 1e3 * data, ".", ms=2, color=f"C{k}", label=f"flight {k + 1}: {THROWS[k]} rpm" if col == 1 else None)
        ax.plot(fl.t, 1e3 * (data + r_full[:, col]), "-", color=f"C{k}", lw=1)
        ax.plot(fl.t, 1e3 * (data + r_eff[:, col]), "--", color=f"C{k}", lw=1)
axes[0].plot([], [], "k-", lw=1, label="full-model fit")
axes[0].plot([], [], "k--", lw=1, label="effective-theory fit")
axes[0].legend(fontsize=7, ncol=2, loc="lower left")
axes[0].set_ylabel("y / mm")
axes[1].set_ylabel("z / mm")
axes[1].set_xlabel("t / s")
axes[0].set_title(f"dots: data; lines: full-model fit (rms {1e3 * full.rms:.2f} mm), "
                  f"dashed: effective theory ({1e3 * eff.rms:.2f} mm)", fontsize=9)
save(fig, "identify_trajectories.png")

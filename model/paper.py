"""The paper's published numbers, each once: Ostmeyer, Schuermann, Urbach, "Beer mats make bad frisbees",
Eur. Phys. J. Plus 136, 769 (2021). SI units. Parameters, presets, throws, the demo, the checks and the
command line's defaults take them from here; the per-flight tables are data files
(beermat_fmi/data/*.csv)."""

#: the beer mat (appendix "Parameters used in the numerical simulation"): mass (kg), radius, thickness (m)
BEER_MAT_MASS, BEER_MAT_RADIUS, BEER_MAT_THICKNESS = 0.0059, 0.053, 0.0017
#: the shooting apparatus (section "Experimental method"): radius of the treadmills' driving gears (m) and
#: the launch height above the floor (m)
GEAR_RADIUS = 0.010
LAUNCH_HEIGHT = 0.98
#: set 1 of the table of flight sets: the treadmills' speeds (rpm) and, as the table prints them rounded,
#: v0 (m/s) and omega0 (rad/s)
SET1_RPM = (5000.0, 0.0)
SET1_V0, SET1_OMEGA0 = 2.6, 49.4
#: the fit lambda = (rho r / m)(lambda1 v0^2 / omega0^2 + lambda0 A) (section "Results and Discussion"), 1/s
LAMBDA0, LAMBDA0_ERR = 12.4, 1.5
LAMBDA1, LAMBDA1_ERR = 10.7, 0.7

"""Presets: real thin disks (mass, radius, thickness) and a typical throw of each, each with its source.

A preset's throw is launched along x with speed v0, spin omega0 about the upright axis and from height h;
``validity()`` says where the throw or the disk leaves the conditions of the paper's measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .parameters import Disk, ParameterError
from .paper import LAUNCH_HEIGHT
from .throws import set1_throw

#: v0/omega0 (m) of the paper's filmed sets (its table of sets): the range lambda(v0/omega0) was fitted on
PAPER_RATIO_RANGE = (0.04, 0.21)
#: thickness / radius up to which a disk counts as thin here (the model has no profile or camber)
THIN = 0.1


@dataclass(frozen=True)
class Throw:
    v0: float          # m/s, horizontal, along x
    omega0: float      # rad/s, spin about the symmetry axis (upright at the launch)
    h: float           # m, launch height
    source: str

    def __post_init__(self):
        for name in ("v0", "omega0", "h"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"Throw.{name} must be > 0, got {value!r}")


@dataclass(frozen=True)
class Preset:
    name: str
    disk: Disk
    source: str
    throw: Throw
    #: full-model coefficients that differ from the defaults (a calibrated preset), their standard errors
    #: and correlation matrix (in the order of coefficients)
    coefficients: dict = field(default_factory=dict)
    coefficient_errors: dict = field(default_factory=dict)
    coefficient_correlation: tuple = ()

    def validity(self) -> list[str]:
        """Where this preset leaves the conditions the paper measured and the model assumes (empty: none)."""
        out = []
        ratio = self.throw.v0 / self.throw.omega0
        lo, hi = PAPER_RATIO_RANGE
        if not lo <= ratio <= hi:
            out.append(f"v0/omega0 = {ratio:.3g} m lies outside the paper's measured {lo}-{hi} m: lambda(v0/omega0) "
                       "is extrapolated")
        if self.disk.d / self.disk.r > THIN:
            out.append(f"d/r = {self.disk.d / self.disk.r:.2f} > {THIN}: not a thin flat disk (the model has no "
                       "profile or camber, which a frisbee's and a discus' flight depend on)")
        return out


SET1_SOURCE = f"the paper's set 1: the shooter at 5000/0 rpm (10 mm gears), from {LAUNCH_HEIGHT:g} m"

PRESETS: dict[str, Preset] = {p.name: p for p in (
    Preset("beer_mat", Disk(),
           "the paper's beer mat (appendix 'Parameters used in the numerical simulation')",
           Throw(*set1_throw(), LAUNCH_HEIGHT, SET1_SOURCE)),
    Preset("beer_mat_calibrated", Disk(),
           "the paper's beer mat with the full model's c_magnus, c_lever, c_dyn, c_drag0 calibrated to the paper's "
           "13 per-flight fits ('beermat-fmi calibrate', weighted by their errors; launched flat from 0.98 m, filmed "
           "at 500 fps to the landing): c_magnus ends on its bound 0. It reproduces lambda(v0/omega0) -- "
           "lambda0 = 13.9 +- 1.8, lambda1 = 9.9 +- 0.8 1/s against the measured 12.4 +- 1.5, 10.7 +- 0.7 -- "
           "but not each flight (chi2/dof = 488; t_i 4-61 % too long on 12 of 13): the full model has no "
           "counterpart of the effective theory's c_rot term",
           Throw(*set1_throw(), LAUNCH_HEIGHT, SET1_SOURCE),
           coefficients={"c_magnus": 0.0, "c_lever": 0.82153, "c_dyn": 0.26606, "c_drag0": 1.09543},
           coefficient_errors={"c_magnus": 0.0, "c_lever": 0.0282, "c_dyn": 0.0156, "c_drag0": 0.0223},
           coefficient_correlation=((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, -0.59, 0.92), (0.0, -0.59, 1.0, -0.57),
                                    (0.0, 0.92, -0.57, 1.0))),
    Preset("playing_card", Disk(m=0.0018, r=0.042, d=0.0003),
           "poker card 63 x 88 mm, 1.8 g, 0.3 mm; r of the disk of equal area (assumption)",
           Throw(10.0, 100.0, 1.5, "a hand flick: 10 m/s, 16 turns/s, from shoulder height (assumption)")),
    Preset("cd", Disk(m=0.016, r=0.060, d=0.0012),
           "compact disc, IEC 60908: 120 mm diameter, 1.2 mm thick; about 16 g",
           Throw(6.0, 60.0, 1.2, "thrown like a frisbee, gently: 6 m/s, 10 turns/s (assumption)")),
    Preset("frisbee", Disk(m=0.175, r=0.1365, d=0.032),
           "ultimate disc (WFDF rules): 175 g, 273 mm diameter; d = rim height 32 mm (assumption)",
           Throw(14.0, 50.0, 1.0, "a recreational backhand: 14 m/s, 8 turns/s, from 1 m (assumption, the "
                                  "order of throws in frisbee flight studies)")),
    Preset("discus", Disk(m=2.0, r=0.110, d=0.045),
           "men's discus (World Athletics rules): 2 kg, 220 mm diameter, 45 mm thick at the centre",
           Throw(25.0, 40.0, 1.8, "an elite release: 25 m/s, 6 turns/s, from 1.8 m (assumption)")),
)}


def preset(name: str) -> Preset:
    """The preset called ``name``; an unknown name raises listing the valid ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ParameterError(
            f"unknown disk preset {name!r}; valid: {', '.join(PRESETS)}") from None


def disk(name: str) -> Disk:
    """The :class:`Disk` of preset ``name``."""
    return preset(name).disk

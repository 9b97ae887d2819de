"""Typed, validated parameter sets of the disk models (SI units throughout).

Defaults are the paper's (appendix "Parameters used in the numerical
simulation"; Eqs. constant_coeffs and initial_params). Every set is a frozen
dataclass whose fields carry their unit, description and admissible range as
metadata, so that the CasADi parameter vector, the FMU's modelDescription and
the error messages all come from one place.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Iterator

from . import paper


#: the laminar damping's forms (the full model's option ``laminar``): chart-invariant (the default) and the
#: paper's literal appendix form
LAMINAR_FORMS = ("invariant", "paper")


class ParameterError(ValueError):
    """A parameter value, name or preset is not admissible."""


def _param(default: float, unit: str, description: str, *, low: float | None = None,
           low_open: bool = False, high: float | None = None) -> Any:
    """A dataclass field with unit, description and the admissible range."""
    return field(default=default, metadata={
        "unit": unit, "description": description,
        "low": low, "low_open": low_open, "high": high})


def _check_value(owner: str, name: str, value: Any, meta: dict) -> float:
    """Return ``value`` as float or raise :class:`ParameterError` naming it."""
    unit = meta.get("unit", "")
    if isinstance(value, bool):
        raise ParameterError(f"{owner}.{name} must be a real number, got {value!r}")
    if not isinstance(value, (int, float)):
        try:
            value = float(value)  # numpy scalars, 0-d arrays
        except (TypeError, ValueError):
            raise ParameterError(
                f"{owner}.{name} must be a real number, got {value!r}") from None
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{owner}.{name} must be finite, got {value!r}")
    low, high = meta.get("low"), meta.get("high")
    unit_s = "" if unit in ("", "1") else f" {unit}"
    if low is not None:
        ok = value > low if meta.get("low_open") else value >= low
        if not ok:
            op = ">" if meta.get("low_open") else ">="
            raise ParameterError(f"{owner}.{name} must be {op} {low:g}{unit_s}, got {value!r}")
    if high is not None and not value <= high:
        raise ParameterError(f"{owner}.{name} must be <= {high:g}{unit_s}, got {value!r}")
    return value


class _Validated:
    """Mixin: validate and normalise every float field after construction."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if "unit" in f.metadata:
                value = _check_value(type(self).__name__, f.name,
                                     getattr(self, f.name), f.metadata)
                object.__setattr__(self, f.name, value)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls) if "unit" in f.metadata)

    @classmethod
    def field_info(cls, name: str) -> dict:
        """Unit and description of field ``name``."""
        for f in dataclasses.fields(cls):
            if f.name == name:
                return dict(f.metadata)
        raise ParameterError(f"{cls.__name__} has no field {name!r}")

    def items(self) -> Iterator[tuple[str, float]]:
        for name in self.field_names():
            yield name, getattr(self, name)

    def replace(self, **changes: float):
        """A copy with fields changed by name (unknown names are an error)."""
        unknown = sorted(set(changes) - set(self.field_names()))
        if unknown:
            raise ParameterError(
                f"unknown {type(self).__name__} field(s) {', '.join(unknown)}; "
                f"valid: {', '.join(self.field_names())}")
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Environment(_Validated):
    """The air and gravity the disk flies in."""
    g: float = _param(9.81, "m/s2", "gravitational acceleration", low=0.0)
    rho: float = _param(1.25, "kg/m3", "density of air", low=0.0)
    eta: float = _param(18.5e-6, "Pa.s", "dynamic viscosity of air", low=0.0)


def in_plane_inertia(m, r):
    """A thin disk's moment of inertia about an axis in its plane, I = m r^2 / 4 (kg m^2; numbers or
    CasADi expressions). About the symmetry axis it is 2 I."""
    return m * r ** 2 / 4


@dataclass(frozen=True)
class Disk(_Validated):
    """A thin disk: mass, radius and thickness (the paper's beer mat by default)."""
    m: float = _param(paper.BEER_MAT_MASS, "kg", "mass of the disk", low=0.0, low_open=True)
    r: float = _param(paper.BEER_MAT_RADIUS, "m", "radius of the disk", low=0.0, low_open=True)
    d: float = _param(paper.BEER_MAT_THICKNESS, "m", "thickness of the disk", low=0.0)

    @property
    def area(self) -> float:
        """A = pi r^2 (m^2)."""
        return math.pi * self.r ** 2

    @property
    def inertia(self) -> float:
        """Moment of inertia about an in-plane axis, I = m r^2 / 4 (kg m^2)."""
        return in_plane_inertia(self.m, self.r)


@dataclass(frozen=True)
class Aerodynamics(_Validated):
    """Coefficients of the forces of the appendix "Forces" (dimensionless unless noted)."""
    c_drag0: float = _param(0.2, "1", "turbulent drag coefficient at zero angle of attack", low=0.0)
    c_drag_alpha: float = _param(1.28, "1", "turbulent drag coefficient multiplying sin^2(alpha)", low=0.0)
    c_magnus: float = _param(3.0, "1", "Magnus force coefficient", low=0.0)
    c_vis: float = _param(1.0, "1", "viscous part of the laminar damping of the axis", low=0.0)
    c_dyn: float = _param(0.5, "1", "dynamic part of the laminar damping of the axis", low=0.0)
    c_skin: float = _param(0.0, "1", "skin friction on the spin about the symmetry axis", low=0.0)
    c_lever: float = _param(math.pi / 8, "1", "lever arm of the lift towards the leading edge, as a fraction of r", low=0.0)
    alpha0: float = _param(math.radians(25.0), "rad", "stall angle of the lift sigmoid", low=0.0)
    sigma_alpha: float = _param(math.radians(5.0), "rad", "width of the lift stall sigmoid", low=0.0, low_open=True)


@dataclass(frozen=True)
class Torque(_Validated):
    """The constant vector T of the potential T.D (zero for a flying disk; for checks)."""
    T_x: float = _param(0.0, "N.m", "x component of the potential torque vector T")
    T_y: float = _param(0.0, "N.m", "y component of the potential torque vector T")
    T_z: float = _param(0.0, "N.m", "z component of the potential torque vector T")


@dataclass(frozen=True)
class FullParameters:
    """All parameters of the full 12-state model, grouped; ``flat()`` gives the CasADi order."""
    environment: Environment = field(default_factory=Environment)
    disk: Disk = field(default_factory=Disk)
    aerodynamics: Aerodynamics = field(default_factory=Aerodynamics)
    torque: Torque = field(default_factory=Torque)

    GROUPS = ("disk", "environment", "aerodynamics", "torque")

    def __post_init__(self) -> None:
        for group, cls in (("environment", Environment), ("disk", Disk),
                           ("aerodynamics", Aerodynamics), ("torque", Torque)):
            if not isinstance(getattr(self, group), cls):
                raise ParameterError(f"FullParameters.{group} must be a {cls.__name__}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Flat parameter names in the order of the CasADi parameter vector."""
        return Disk.field_names() + Environment.field_names() + \
            Aerodynamics.field_names() + Torque.field_names()

    def flat(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for group in self.GROUPS:
            out.update(getattr(self, group).items())
        return out

    def vector(self) -> list[float]:
        return list(self.flat().values())

    def replace(self, **changes: float) -> "FullParameters":
        """A copy with flat parameters changed by name (``m=0.01, c_lever=0``)."""
        unknown = sorted(set(changes) - set(self.names()))
        if unknown:
            raise ParameterError(
                f"unknown parameter(s) {', '.join(unknown)}; valid: {', '.join(self.names())}")
        groups = {}
        for group in self.GROUPS:
            obj = getattr(self, group)
            mine = {k: v for k, v in changes.items() if k in obj.field_names()}
            groups[group] = obj.replace(**mine) if mine else obj
        return FullParameters(**groups)

    def without_air(self) -> "FullParameters":
        """The same disk in vacuum (rho = eta = 0): all aerodynamic forces vanish."""
        return self.replace(rho=0.0, eta=0.0)


@dataclass(frozen=True)
class InitialConditions(_Validated):
    """Initial state of the full model; the axis D is given by (theta0, phi0) in the z chart.

    The defaults are the paper's starting parameters of its simulations (appendix "Forces"):
    flat at 1 m, 2.62 m/s along x, 0.05 m/s up, psi rate 49 rad/s.
    """
    x0: float = _param(0.0, "m", "initial x position")
    y0: float = _param(0.0, "m", "initial y position")
    z0: float = _param(1.0, "m", "initial height")
    vx0: float = _param(2.62, "m/s", "initial x velocity")
    vy0: float = _param(0.0, "m/s", "initial y velocity")
    vz0: float = _param(0.05, "m/s", "initial z velocity")
    theta0: float = _param(0.0, "rad", "initial polar angle of D from the z axis", low=0.0, high=math.pi)
    phi0: float = _param(0.0, "rad", "initial azimuth of D about the z axis")
    dtheta0: float = _param(0.0, "rad/s", "initial rate of theta (z chart)")
    dphi0: float = _param(0.0, "rad/s", "initial rate of phi (z chart)")
    dpsi0: float = _param(49.0, "rad/s", "initial rate of psi (z chart); spin = dpsi0 + cos(theta0) dphi0")


@dataclass(frozen=True)
class EffectiveConstants(_Validated):
    """Constants of the effective theory (section "Effective theory").

    The defaults are consistent with the paper's fit of lambda0 and lambda1
    (model.paper; lambda_i = 2 pi c_i / c_damp_theta) at c_damp_theta =
    0.02 s; eps and c_damp_x are plausible values, to be identified from data.
    """
    c_pot: float = _param(paper.LAMBDA1 * 0.02 / (2 * math.pi), "1", "lift torque constant of the tilt equation", low=0.0)
    c_rot: float = _param(paper.LAMBDA0 * 0.02 / (2 * math.pi), "1", "spin-dependent torque constant of the tilt equation", low=0.0)
    c_damp_theta: float = _param(0.02, "s", "damping constant of the tilt equation", low=0.0, low_open=True)
    eps: float = _param(0.5, "1", "alignment of the lift with D (0: free fall, 1: strict alignment)", low=0.0, high=1.0)
    c_damp_x: float = _param(0.5, "m/s", "translational damping constant", low=0.0)

    @property
    def lambda0(self) -> float:
        """lambda0 = 2 pi c_rot / c_damp_theta (1/s)."""
        return 2 * math.pi * self.c_rot / self.c_damp_theta

    @property
    def lambda1(self) -> float:
        """lambda1 = 2 pi c_pot / c_damp_theta (1/s)."""
        return 2 * math.pi * self.c_pot / self.c_damp_theta


@dataclass(frozen=True)
class EffectiveInitialConditions(_Validated):
    """Initial state of the effective theory (sidespin at height h by default, set 1)."""
    x0: float = _param(0.0, "m", "initial x position")
    y0: float = _param(0.0, "m", "initial y position")
    z0: float = _param(paper.LAUNCH_HEIGHT, "m", "initial height h")
    vx0: float = _param(paper.SET1_V0, "m/s", "initial x velocity v0")
    vy0: float = _param(0.0, "m/s", "initial y velocity")
    vz0: float = _param(0.0, "m/s", "initial z velocity")
    vartheta0: float = _param(0.0, "rad", "initial tilt (0 sidespin, -pi/2 backspin, +pi/2 topspin)",
                              low=-math.pi, high=math.pi)
    dvartheta0: float = _param(0.0, "rad/s", "initial tilt rate")


@dataclass(frozen=True)
class EffectiveParameters:
    """Everything the effective ODE needs: air, disk, spin omega0 and the constants."""
    environment: Environment = field(default_factory=Environment)
    disk: Disk = field(default_factory=Disk)
    omega0: float = paper.SET1_OMEGA0
    constants: EffectiveConstants = field(default_factory=EffectiveConstants)
    #: unit, description and range of omega0
    OMEGA0: ClassVar[dict] = {"unit": "rad/s", "description": "spin omega0 (constant)", "low": 0.0, "low_open": True}

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega0", _check_value("EffectiveParameters", "omega0", self.omega0, self.OMEGA0))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return ("m", "r", "rho", "g", "omega0") + EffectiveConstants.field_names()

    def flat(self) -> dict[str, float]:
        out = {"m": self.disk.m, "r": self.disk.r, "rho": self.environment.rho,
               "g": self.environment.g, "omega0": self.omega0}
        out.update(self.constants.items())
        return out

    def vector(self) -> list[float]:
        return list(self.flat().values())


def declare(model, groups, initial: bool = False, names=None) -> list:
    """Declare the fields of the parameter classes `groups` on an OdeModel (as initial parameters if
    `initial`; only `names`, in that order, if given), with their defaults, units, descriptions and
    ranges. Returns their CasADi symbols."""
    fields = [(cls, name) for cls in groups for name in cls.field_names()]
    if names is not None:
        fields = [next(f for f in fields if f[1] == name) for name in names]
    add = model.initial_parameter if initial else model.parameter
    symbols = []
    for cls, name in fields:
        info = cls.field_info(name)
        symbols.append(add(name, getattr(cls(), name), "" if info["unit"] == "1" else info["unit"],
                           info["description"], low=info.get("low"), high=info.get("high"),
                           low_open=bool(info.get("low_open"))))
    return symbols

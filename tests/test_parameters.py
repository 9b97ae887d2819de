import math

import numpy as np
import pytest

from beermat_fmi.model import (PRESETS, Aerodynamics, Disk, EffectiveConstants, EffectiveParameters,
                               Environment, FullParameters, InitialConditions, ParameterError,
                               disk, preset)


def test_defaults_are_the_papers():
    p = FullParameters().flat()
    assert (p["m"], p["r"], p["d"]) == (0.0059, 0.053, 0.0017)
    assert (p["g"], p["rho"], p["eta"]) == (9.81, 1.25, 18.5e-6)
    assert (p["c_drag0"], p["c_drag_alpha"], p["c_magnus"], p["c_vis"], p["c_dyn"], p["c_skin"]) == \
        (0.2, 1.28, 3.0, 1.0, 0.5, 0.0)
    assert p["c_lever"] == pytest.approx(math.pi / 8)
    assert math.degrees(p["alpha0"]) == pytest.approx(25) and math.degrees(p["sigma_alpha"]) == pytest.approx(5)
    ic = InitialConditions()
    assert (ic.z0, ic.vx0, ic.vz0, ic.theta0, ic.dpsi0) == (1.0, 2.62, 0.05, 0.0, 49.0)


def test_names_follow_the_fmu_contract():
    names = FullParameters.names()
    for n in ("m", "r", "d", "g", "rho", "eta", "c_drag0", "c_drag_alpha", "c_magnus", "c_vis",
              "c_dyn", "c_skin", "c_lever", "alpha0", "sigma_alpha"):
        assert n in names
    assert len(FullParameters().vector()) == len(names)
    assert EffectiveParameters.names() == ("m", "r", "rho", "g", "omega0", "c_pot", "c_rot",
                                           "c_damp_theta", "eps", "c_damp_x")


@pytest.mark.parametrize("cls, field, value, words", [
    (Disk, "m", -1.0, "Disk.m must be > 0 kg, got -1.0"),
    (Disk, "m", 0.0, "Disk.m must be > 0 kg, got 0.0"),
    (Disk, "r", 0.0, "Disk.r must be > 0 m"),
    (Disk, "d", -0.001, "Disk.d must be >= 0 m, got -0.001"),
    (Disk, "m", float("nan"), "Disk.m must be finite, got nan"),
    (Environment, "rho", -1.25, "Environment.rho must be >= 0 kg/m3, got -1.25"),
    (Environment, "eta", float("inf"), "Environment.eta must be finite"),
    (Aerodynamics, "sigma_alpha", 0.0, "Aerodynamics.sigma_alpha must be > 0 rad"),
    (Aerodynamics, "c_magnus", -3.0, "Aerodynamics.c_magnus must be >= 0, got -3.0"),
    (InitialConditions, "theta0", 4.0, "InitialConditions.theta0 must be <= 3.14159 rad"),
    (EffectiveConstants, "eps", 1.5, "EffectiveConstants.eps must be <= 1"),
])
def test_invalid_values_name_field_and_value(cls, field, value, words):
    with pytest.raises(ParameterError) as err:
        cls(**{field: value})
    assert words in str(err.value)


@pytest.mark.parametrize("value", ["heavy", None, True, [1.0]])
def test_non_numbers_are_rejected(value):
    with pytest.raises(ParameterError, match="Disk.m must be a real number"):
        Disk(m=value)


def test_numpy_scalars_are_accepted_as_floats():
    d = Disk(m=np.float32(0.01), r=np.array(0.05))
    assert isinstance(d.m, float) and isinstance(d.r, float)


def test_replace_by_flat_name_validates_and_rejects_unknown_names():
    p = FullParameters().replace(m=0.01, c_lever=0.0)
    assert p.disk.m == 0.01 and p.aerodynamics.c_lever == 0.0
    with pytest.raises(ParameterError, match="unknown parameter.*mass.*valid: m, r, d"):
        FullParameters().replace(mass=0.01)
    with pytest.raises(ParameterError, match="Disk.m must be > 0"):
        FullParameters().replace(m=-0.01)
    assert FullParameters().without_air().flat()["rho"] == 0.0


def test_groups_must_have_the_right_type():
    with pytest.raises(ParameterError, match="FullParameters.disk must be a Disk"):
        FullParameters(disk=Environment())


def test_effective_constants_reproduce_the_papers_lambdas():
    c = EffectiveConstants()
    assert c.lambda0 == pytest.approx(12.4) and c.lambda1 == pytest.approx(10.7)
    with pytest.raises(ParameterError, match="omega0 must be > 0"):
        EffectiveParameters(omega0=0.0)


def test_presets():
    assert set(PRESETS) == {"beer_mat", "beer_mat_calibrated", "playing_card", "cd", "frisbee", "discus"}
    assert preset("beer_mat_calibrated").disk == Disk() and preset("beer_mat").coefficients == {}
    assert disk("beer_mat") == Disk()
    for p in PRESETS.values():
        assert p.disk.m > 0 and p.disk.r > 0 and p.source
    assert disk("discus").inertia == pytest.approx(2.0 * 0.11 ** 2 / 4)
    assert disk("cd").area == pytest.approx(math.pi * 0.06 ** 2)
    with pytest.raises(ParameterError, match="unknown disk preset 'coaster'; valid: beer_mat, beer_mat_calibrated, playing_card"):
        preset("coaster")


def test_a_preset_is_a_disk_and_a_throw_with_its_validity():
    import csv
    from importlib import resources

    from beermat_fmi.model.presets import PAPER_RATIO_RANGE, THIN
    from beermat_fmi.model.throws import LAUNCH_HEIGHT, rpm_to_throw
    with resources.files("beermat_fmi").joinpath("data", "paper_flight_sets.csv").open() as f:
        ratios = [float(row["v0_over_omega0_m"]) for row in csv.DictReader(f)]
    assert PAPER_RATIO_RANGE == (min(ratios), max(ratios))
    beer = preset("beer_mat").throw                           # the paper's set 1, as the shooter threw it
    assert (beer.v0, beer.omega0, beer.h) == pytest.approx((*rpm_to_throw(5000, 0), LAUNCH_HEIGHT), rel=1e-12)
    for name, p in PRESETS.items():
        ratio, thin = p.throw.v0 / p.throw.omega0, p.disk.d / p.disk.r <= THIN
        inside = PAPER_RATIO_RANGE[0] <= ratio <= PAPER_RATIO_RANGE[1]
        assert len(p.validity()) == (not inside) + (not thin), name
        assert p.throw.source
    assert preset("beer_mat").validity() == [] and len(preset("discus").validity()) == 2
    from beermat_fmi.model.presets import Throw
    with pytest.raises(ParameterError, match="Throw.omega0 must be > 0"):
        Throw(2.0, -1.0, 1.0, "backwards")

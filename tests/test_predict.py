"""Throws from the shooter's rpm and the effective theory's predictions."""

import csv
import math

import pytest

from beermat_fmi.predict import prediction_table, tau_max, throw_decay_rate
from beermat_fmi.throws import rpm_to_throw


def test_rpm_reproduces_every_row_of_the_papers_set_table():
    from importlib import resources
    with resources.files("beermat_fmi").joinpath("data", "paper_flight_sets.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 11
    for row in rows:
        v0, w0 = rpm_to_throw(float(row["u_l_rpm"]), float(row["u_r_rpm"]))
        assert round(v0, 1) == pytest.approx(float(row["v0_m_per_s"]), abs=0.051), row["set"]
        assert round(w0, 1) == pytest.approx(float(row["omega0_rad_per_s"]), abs=0.051), row["set"]
        assert round(v0 / w0, 2) == pytest.approx(float(row["v0_over_omega0_m"]), abs=0.0051), row["set"]


def test_predict_against_the_effective_theory():
    from beermat_fmi.model import Environment, disk
    d = disk("beer_mat")
    # tau_max = log 2 m / (rho pi r^3 lambda0) by hand
    rho = Environment().rho
    assert tau_max(d) == pytest.approx(math.log(2) * d.m / (rho * math.pi * d.r ** 3 * 12.4), rel=1e-12)
    lam = throw_decay_rate(d, 2.6, 49.4)
    assert math.log(2) / lam < tau_max(d)                 # a throw with v0 > 0 is less stable
    table = {row["disk"]: row["tau_max"] for row in prediction_table()}
    assert table["discus"] > table["cd"] > table["beer_mat"] > table["playing_card"]
    with pytest.raises(ValueError, match="lambda0 must be > 0"):
        tau_max(d, lambda0=-1.0)

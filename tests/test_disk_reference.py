"""The disk FMUs, built from their OdeModel descriptions, fly the trajectories of the FMUs as they were
assembled by hand before (tests/data/disk_reference_trajectories.csv, made at commit 8521eac by FMPy; its
Co-Simulation rows flown again when the embedded solvers began to weigh atol by the nominals, see its header):
the same variables, value references, units and start values, and the same flights to 1e-12 m."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

DATA = Path(__file__).parent / "data"
CASES = {
    "full_default": ("full", {}),
    "full_paper_tumbling": ("full", {"laminar": "paper", "dtheta0": 6.0, "theta0": 0.3, "floor": False}),
    "full_wobble_wind_free": ("full", {"theta0": 1.2, "phi0": 0.4, "dphi0": 3.0, "dpsi0": 30.0, "floor": False}),
    "effective_default": ("effective", {}),
    "effective_tilted": ("effective", {"vartheta0": -0.7, "dvartheta0": 2.0, "floor": False}),
}
COLUMNS = {"full": ["x", "y", "z", "vx", "vy", "vz", "Dx", "Dy", "Dz"],
           "effective": ["x", "y", "z", "vx", "vy", "vz", "vartheta"]}


def _reference():
    rows = {}
    with open(DATA / "disk_reference_trajectories.csv") as f:
        for row in csv.reader(line for line in f if not line.startswith("#")):
            if row[0] == "case":
                continue
            rows.setdefault((row[0], int(row[1]), row[2]), []).append([float(v) for v in row[3:] if v != ""])
    return {k: np.array(v) for k, v in rows.items()}


REFERENCE = _reference()


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_the_disk_fmus_fly_the_stored_trajectories(fmus, case, version, interface):
    model, start = CASES[case]
    names = COLUMNS[model]
    r = simulate_fmu(str(fmus[(model, version)]), fmi_type=interface, start_values=start, stop_time=1.0,
                     output_interval=0.01, output=names,
                     relative_tolerance=1e-8 if interface == "ModelExchange" else None)
    got = np.column_stack([r["time"]] + [r[n] for n in names])
    ref = REFERENCE[(case, version, interface)]
    assert got.shape == ref.shape
    assert np.abs(got - ref).max() < 1e-12


@pytest.mark.parametrize("model", ["full", "effective"])
@pytest.mark.parametrize("version", [2, 3])
def test_the_disk_fmus_keep_their_variables(fmus, model, version):
    """Names, value references, types, causalities, variabilities, units and start values as before."""
    identifier = {"full": "BeerMat", "effective": "BeerMatEffective"}[model]
    expected = json.loads((DATA / "disk_contract_variables.json").read_text())[f"{identifier}-fmi{version}"]
    md = read_model_description(str(fmus[(model, version)]))
    got = [[v.name, v.valueReference, v.type, v.causality, v.variability, v.unit or "", v.start]
           for v in md.modelVariables]
    assert got == expected

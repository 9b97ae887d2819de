"""beermat-fmi: flying spinning thin disks as CasADi models and FMI units.

Subpackages by concern: ``model`` (the disk models as OdeModel descriptions), ``fmu_build`` (any
OdeModel to FMUs), ``runtime`` (running FMUs), ``fits`` (identification and calibration), ``cli``
(the command line). The modules' former flat names (``beermat_fmi.simulate``, ...) still import:
they are the same module objects under their new names (MOVED).
"""

import importlib
import importlib.abc
import importlib.util
import sys

__version__ = "0.1.0"

#: the flat layout's module names -> where the modules live now
MOVED = {**{name: f"beermat_fmi.runtime.{name}" for name in
            ("simulate", "sweep", "instances", "native", "integrate", "fmu_files")},
         **{name: f"beermat_fmi.fits.{name}" for name in
            ("identify", "trajectory_fit", "full_fit", "shooting", "profiles", "calibrate", "flight_tables",
             "full_predict", "predict", "flightdata", "synthetic")},
         "throws": "beermat_fmi.model.throws"}


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports beermat_fmi.<old name> as the module at its new place (the same object)."""

    def find_spec(self, fullname, path=None, target=None):
        package, _, name = fullname.rpartition(".")
        if package == __name__ and name in MOVED:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        return importlib.import_module(MOVED[spec.name.rpartition(".")[2]])

    def exec_module(self, module):
        """Nothing to run: the module ran under its new name."""


if not any(isinstance(f, _MovedModules) for f in sys.meta_path):
    sys.meta_path.append(_MovedModules())

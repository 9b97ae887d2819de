"""Opening FMU instances safely: one lock around FMPy's library loading, the extraction removed.

FMPy changes the process's working directory while it loads an FMU's binary
(and restores it afterwards); threads share the working directory, so two
loads at once can leave a thread in another's temporary folder, which is then
deleted. Every load in the toolkit goes through LOAD_LOCK.
"""

from __future__ import annotations

import contextlib
import shutil
import threading

LOAD_LOCK = threading.Lock()


@contextlib.contextmanager
def open_instance(path, model_description, fmi_type: str):
    """(unzip folder, instantiated FMPy FMU) for path; freed and the extraction removed on exit."""
    from fmpy import extract, instantiate_fmu
    unzipdir = extract(str(path))
    fmu = None
    try:
        with LOAD_LOCK:
            fmu = instantiate_fmu(unzipdir, model_description, fmi_type)
        yield unzipdir, fmu
    finally:
        if fmu is not None:
            fmu.freeInstance()                  # FMPy unloads the library with it
        shutil.rmtree(unzipdir, ignore_errors=True)

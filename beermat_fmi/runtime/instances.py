"""Opening FMU instances safely: one lock around FMPy's library loading, the extraction removed.

FMPy changes the process's working directory while it loads an FMU's binary
(and restores it afterwards); threads share the working directory, so two
loads at once can leave a thread in another's temporary folder, which is then
deleted. Every load in the toolkit goes through LOAD_LOCK.
"""

from __future__ import annotations

import contextlib
import ctypes
import shutil
import threading

LOAD_LOCK = threading.Lock()


@contextlib.contextmanager
def open_instance(path, model_description, fmi_type: str, logging_on: bool = False):
    """(unzip folder, instantiated FMPy FMU, its log as a list of (status, category, message)) for path;
    freed and the extraction removed on exit. logging_on: the FMU's debug logging (all categories)."""
    from fmpy import extract
    unzipdir = extract(str(path))
    fmu, log = None, []
    try:
        version = 2 if model_description.fmiVersion == "2.0" else 3
        fmu = load_fmu(unzipdir, model_description, version, "cs" if fmi_type == "CoSimulation" else "me")
        callbacks = instantiate_logging(fmu, version, lambda status, category, message:
                                        log.append((status, category, message)), logging_on)
        yield unzipdir, fmu, log
        del callbacks                           # kept alive (ctypes) as long as the instance
    finally:
        if fmu is not None:
            fmu.freeInstance()                  # FMPy unloads the library with it
        shutil.rmtree(unzipdir, ignore_errors=True)


def load_fmu(unzipdir, model_description, version: int, kind: str = "cs", name: str = "instance"):
    """FMPy's low-level FMU object (FMU2Slave, FMU2Model, FMU3Slave or FMU3Model) of an extracted FMU,
    its library loaded under LOAD_LOCK; kind 'cs' or 'me'."""
    from fmpy.fmi2 import FMU2Model, FMU2Slave
    from fmpy.fmi3 import FMU3Model, FMU3Slave
    cls = {(2, "cs"): FMU2Slave, (2, "me"): FMU2Model, (3, "cs"): FMU3Slave, (3, "me"): FMU3Model}[(version, kind)]
    md = model_description
    ident = (md.coSimulation if kind == "cs" else md.modelExchange).modelIdentifier
    with LOAD_LOCK:
        return cls(guid=md.guid, unzipDirectory=str(unzipdir), modelIdentifier=ident, instanceName=name)


def instantiate_logging(fmu, version: int, on_message, logging_on: bool = False, **kwargs):
    """Instantiate an FMPy FMU object with every log message passed to on_message(status, category,
    message) (str arguments). Returns the callback object, which must live as long as the instance."""
    if version == 2:
        from ctypes import byref

        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(
            lambda env, name, status, category, message: on_message(status, category.decode(), message.decode()))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        fmu.instantiate(callbacks=cb, loggingOn=logging_on)
        return cb

    def log3(env, status, category, message):
        on_message(status, category.decode(), message.decode())
    fmu.instantiate(logMessage=log3, loggingOn=logging_on, **kwargs)
    return log3


def initialize(fmu, version: int, start_time: float = 0.0) -> None:
    """Initialise an instantiated FMPy FMU (its start values set) at start_time, FMI 2 or 3."""
    if version == 2:
        fmu.setupExperiment(startTime=start_time)
        fmu.enterInitializationMode()
    else:
        fmu.enterInitializationMode(startTime=start_time)
    fmu.exitInitializationMode()


def getters(fmu, version: int) -> dict:
    """FMPy's getter of each numeric variable type of an FMU instance (FMI 2 or 3)."""
    if version == 2:
        return {"Real": fmu.getReal, "Boolean": fmu.getBoolean, "Integer": fmu.getInteger}
    return {"Float64": fmu.getFloat64, "Boolean": fmu.getBoolean, "Int32": fmu.getInt32}


#: the Python type of each numeric FMI variable type's values (others: float)
_VALUE_TYPES = {"Boolean": bool, "Integer": int, "Int32": int}


def value_reader(fmu, version: int, variables: dict, names):
    """A function reading the named numeric variables of an FMPy FMU instance (FMI 2 or 3): their values in
    the order of names, each of its type (bool, int or float), one getter call per variable type."""
    get, by_type = getters(fmu, version), {}
    for k, name in enumerate(names):
        var = variables[name]
        by_type.setdefault(var.type, ([], []))
        by_type[var.type][0].append(k)
        by_type[var.type][1].append(var.valueReference)
    groups = [(get[kind], _VALUE_TYPES.get(kind, float), index, vrs) for kind, (index, vrs) in by_type.items()]

    def read() -> list:
        out = [None] * len(names)
        for getter, kind, index, vrs in groups:
            for k, value in zip(index, getter(vrs)):
                out[k] = kind(value)
        return out
    return read


class PreparedCalls:
    """FMPy's low-level get, set and doStep calls of a Co-Simulation instance (FMI 2 or 3) with their
    value-reference arrays and output buffers made once, as a master stepping many runs would: FMPy's
    convenience methods build them anew at every call (about 2 us of a throw's 80 each). The same C
    functions are called, through FMPy's wrappers, so errors raise FMICallException as before."""

    def __init__(self, fmu, version: int):
        self.fmu, self.version = fmu, version
        self._vr_arrays: dict = {}
        if version == 2:
            from fmpy.fmi2 import fmi2Boolean, fmi2Real, fmi2ValueReference
            self._vr_t, self._real_t, self._bool_t = fmi2ValueReference, fmi2Real, fmi2Boolean
        else:
            from fmpy.fmi3 import fmi3Boolean, fmi3Float64, fmi3ValueReference
            self._vr_t, self._real_t, self._bool_t = fmi3ValueReference, fmi3Float64, fmi3Boolean
            self._step_flags = [fmi3Boolean(), fmi3Boolean(), fmi3Boolean()]
            self._step_out = [ctypes.pointer(v) for v in self._step_flags] + [ctypes.pointer(fmi3Float64())]

    def _vr_array(self, vrs: tuple):
        arr = self._vr_arrays.get(vrs)
        if arr is None:
            arr = self._vr_arrays[vrs] = (self._vr_t * len(vrs))(*vrs)
        return arr

    def reader(self, vrs, kind: str = "real"):
        """A function returning the values of value references vrs (kind 'real' or 'bool') as a list."""
        arr, n = self._vr_array(tuple(vrs)), len(vrs)
        out = ((self._real_t if kind == "real" else self._bool_t) * n)()
        fmu, c = self.fmu, self.fmu.component
        if self.version == 2:
            get = fmu.fmi2GetReal if kind == "real" else fmu.fmi2GetBoolean
            return lambda: (get(c, arr, n, out), out[:])[1]
        get = fmu.fmi3GetFloat64 if kind == "real" else fmu.fmi3GetBoolean
        return lambda: (get(c, arr, n, out, n), out[:])[1]

    def set_reals(self, vrs, values) -> None:
        """Set the Float64 (Real) value references vrs to values."""
        n = len(vrs)
        arr, vals = self._vr_array(tuple(vrs)), (self._real_t * n)(*values)
        if self.version == 2:
            self.fmu.fmi2SetReal(self.fmu.component, arr, n, vals)
        else:
            self.fmu.fmi3SetFloat64(self.fmu.component, arr, n, vals, n)

    def do_step(self, t: float, h: float) -> None:
        """One communication step from t over h (s)."""
        if self.version == 2:
            self.fmu.fmi2DoStep(self.fmu.component, t, h, 1)
        else:
            self.fmu.fmi3DoStep(self.fmu.component, t, h, True, *self._step_out)


def variables_by_name(md) -> dict:
    """An FMPy model description's variables by name."""
    return {v.name: v for v in md.modelVariables}


def coerce(var, value):
    """A start value of the variable's type (from Python values or CLI strings)."""
    if var.type == "Boolean":
        if isinstance(value, str):
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError(f"{var.name} is Boolean: give true or false, got {value!r}")
            return value.lower() in ("true", "1")
        return bool(value)
    if var.type == "String":
        return str(value)
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{var.name} takes a number, got {value!r}") from None
    if var.type in ("Integer", "Int32"):
        if number != int(number):
            raise ValueError(f"{var.name} takes an integer, got {value!r}")
        return int(number)
    return number


def settable(variable) -> bool:
    """Whether an importer may set the variable before initialisation: a parameter, an input, or a state
    (or other variable) with an exact start value."""
    return (variable.causality in ("parameter", "input")
            or (variable.initial == "exact" and variable.start is not None and variable.causality in ("output", "local")))

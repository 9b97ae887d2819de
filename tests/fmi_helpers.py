"""Driving an FMU through FMPy's low-level API, with its log messages captured."""

import shutil

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

from beermat_fmi.runtime.instances import instantiate_logging, load_fmu


class Opened:
    """An instance with its model description, value references by name and captured log.

    Every instance a test opens is closed after the test (conftest calls close_all): the
    extraction is removed, nothing is left in the temporary folder."""

    _open: list = []

    @classmethod
    def close_all(cls):
        while cls._open:
            cls._open.pop().close()

    def __init__(self, path, version, kind="cs", name="instance", instantiate=True, unzipped=None, md=None,
                 **kwargs):
        """unzipped, md: an extraction and model description to share (close() then keeps the folder)."""
        self.md = md or read_model_description(path)
        self.own_dir = unzipped is None
        self.dir = extract(path) if unzipped is None else unzipped
        self.closed = self.library_freed = False
        Opened._open.append(self)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log = []
        self.fmu = load_fmu(self.dir, self.md, version, kind, name)
        self.version, self.kind = version, kind
        if instantiate:
            self.instantiate(**kwargs)

    def _log3(self, env, status, category, message):
        """An FMI 3 logMessage callback into self.log (for tests that instantiate by hand)."""
        self.log.append((status, category.decode(), message.decode()))

    def instantiate(self, loggingOn=False, **kwargs):
        self._callbacks = instantiate_logging(self.fmu, self.version,
                                              lambda status, category, message: self.log.append(
                                                  (status, category, message)), loggingOn, **kwargs)
        return self

    def messages(self):
        return " | ".join(m for _, _, m in self.log)

    def init(self, start_time=0.0, **values):
        f = self.fmu
        if self.version == 2:
            f.setupExperiment(startTime=start_time)
        self.set(**values)
        if self.version == 2:
            f.enterInitializationMode()
        else:
            f.enterInitializationMode(startTime=start_time)
        f.exitInitializationMode()
        return self

    def set(self, **values):
        from beermat_fmi.runtime.simulate import set_value
        for name, value in values.items():
            var = next(v for v in self.md.modelVariables if v.name == name)
            set_value(self.fmu, self.version, var, value)

    def get(self, *names):
        vrs = [self.vr[n] for n in names]
        return (self.fmu.getReal if self.version == 2 else self.fmu.getFloat64)(vrs)

    def do_step(self, t, h):
        if self.version == 2:
            return self.fmu.doStep(t, h)
        return self.fmu.doStep(t, h)

    def free(self):
        """Free the instance (and remove the extraction, as close)."""
        self.close()

    def close(self):
        """Free the instance, unload the library and remove the extracted FMU (once)."""
        if self.closed:
            return
        self.closed = True
        if self in Opened._open:
            Opened._open.remove(self)
        try:
            if getattr(self.fmu, "component", None):
                self.fmu.freeInstance()         # FMPy unloads the library with it
            elif not self.library_freed:
                self.fmu.freeLibrary()
        finally:
            if self.own_dir:
                shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def save_state(self) -> bytes:
        """The FMU state, serialised."""
        f = self.fmu
        state = f.getFMUState()
        data = f.serializeFMUState(state)
        f.freeFMUState(state)
        return data

    def restore_state(self, data: bytes):
        """Deserialise a state and set it (an error raises FMICallException)."""
        f = self.fmu
        if self.version == 2:
            state = f.deSerializeFMUstate(data)
        else:
            from fmpy.fmi3 import fmi3FMUState
            state = fmi3FMUState()
            f.deserializeFMUState(data, state)
        f.setFMUState(state)
        f.freeFMUState(state)


def expect_error(call, *args, **kwargs):
    """Call an FMI function that must return an error status; return the status."""
    try:
        call(*args, **kwargs)
    except FMICallException as err:
        return err.status
    except Exception as err:   # FMPy raises plain Exception for failed instantiation
        return str(err)
    raise AssertionError(f"{call} did not fail")

"""Simulating an FMU through FMPy: presets, start values by name, wind, the treadmill throw."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from beermat_fmi.runtime.fmu_files import fmu_path
from beermat_fmi.runtime.instances import (coerce, initialize, open_instance, settable, value_reader,
                                           variables_by_name)
from beermat_fmi.model import preset as disk_preset
from beermat_fmi.model.throws import LAUNCH_HEIGHT, rpm_to_throw
from beermat_fmi.output_files import atomic, save_figure

INTERFACES = {"cs": "CoSimulation", "me": "ModelExchange"}


def halving_time(t, tilt) -> float | None:
    """The first time (s) the tilt from backspin has halved from its first value, linear between
    samples; None if it never does (or starts at 0)."""
    t, a = np.asarray(t, dtype=float), np.asarray(tilt, dtype=float)
    if not a.size or not a[0] > 0:
        return None
    below = np.nonzero(a <= a[0] / 2)[0]
    if not below.size:
        return None
    i = below[0]
    return float(t[i - 1] + (a[i - 1] - a[0] / 2) / (a[i - 1] - a[i]) * (t[i] - t[i - 1]))


def tilt_variable(names) -> str:
    """The variable the tilt from backspin comes from: the full model's backspin_angle, else the
    effective theory's vartheta."""
    return "backspin_angle" if "backspin_angle" in names else "vartheta"


def tilt_from_backspin(name: str, value):
    """The angle from backspin (rad) from the FMU's backspin_angle, or |vartheta + pi/2|."""
    return value if name == "backspin_angle" else np.abs(np.asarray(value, dtype=float) + math.pi / 2)


class SimulationError(RuntimeError):
    """The FMU refused a value or failed during the flight; the message is the FMU's own."""


def check_noise(noise: float) -> float:
    """A tracking noise (standard deviation, m): finite and >= 0, else ValueError."""
    if not (math.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be a standard deviation >= 0 in m, got {noise!r}")
    return noise


#: the most samples one flight records (each a row of every output): more would need GBs of memory
MAX_SAMPLES = 1_000_000


def _plain(value):
    """A NumPy scalar as the Python bool, int or float JSON takes."""
    kind = np.asarray(value).dtype.kind
    return bool(value) if kind == "b" else int(value) if kind in "iu" else float(value)


@dataclass
class SimulationResult:
    """Samples of one flight (named columns, SI units) and its landing."""
    columns: dict
    fmu: Path
    interface: str
    start_values: dict = field(default_factory=dict)
    stop_time: float | None = None          # the requested end (s); the samples end earlier at a landing
    log: list = field(default_factory=list)  # the FMU's log messages (status, category, message), if asked for

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"no column {name!r}; columns: {', '.join(self.columns)}") from None

    @property
    def is_disk(self) -> bool:
        """The flight of a disk FMU (positions and a tilt from backspin among its columns)."""
        return {"x", "y", "z"} <= set(self.columns) and tilt_variable(self.columns) in self.columns

    @property
    def landing_time(self) -> float | None:
        if "landed" in self.columns and bool(self.columns["landed"][-1]):
            return float(self.columns["t_landing"][-1])
        t = self.columns.get("time")
        if (t is not None and t.size and self.stop_time is not None and t[-1] < self.stop_time - 1e-9
                and "z" in self.columns and abs(float(self.columns["z"][-1])) < 1e-6):
            return float(t[-1])      # Model Exchange ended at the landing (FMPy keeps no sample after it)
        return None

    @property
    def landing_point(self) -> tuple | None:
        return (float(self["x"][-1]), float(self["y"][-1])) if self.landing_time is not None else None

    def tilt(self) -> np.ndarray:
        """Angle from backspin (rad): the backspin angle, or |vartheta + pi/2| (effective theory)."""
        if not self.is_disk:
            raise ValueError(f"{self.fmu.name} is no disk FMU (no x, y, z and backspin_angle or vartheta among the "
                             "recorded outputs): it has no tilt from backspin")
        name = tilt_variable(self.columns)
        return tilt_from_backspin(name, self[name])

    def stable_time(self) -> float | None:
        """tau: the first time the tilt from backspin has halved (s), None if it never does."""
        return halving_time(self["time"], self.tilt())

    def events(self) -> list[float]:
        """The times of the events the importer recorded (a time sampled twice: before and after it)."""
        t = self["time"]
        return [float(v) for v in t[1:][np.diff(t) == 0]]

    def summary(self) -> dict:
        """The disk's landing, halving time and final tilt; for any other FMU its final outputs and events."""
        if not self.is_disk:
            final = {n: _plain(v[-1]) for n, v in self.columns.items()
                     if n != "time" and np.asarray(v).dtype.kind in "fiub"}
            return {"fmu": str(self.fmu), "interface": self.interface, "stop_time": float(self["time"][-1]),
                    "samples": int(self["time"].size), "final": final, "events": self.events()}
        point = self.landing_point
        return {"fmu": str(self.fmu), "interface": self.interface, "landing_time": self.landing_time,
                "landing_x": None if point is None else point[0], "landing_y": None if point is None else point[1],
                "t_tilt_halved": self.stable_time(), "final_tilt_deg": math.degrees(float(self.tilt()[-1])),
                "stop_time": float(self["time"][-1]),
                "samples": int(self["time"].size),
                "ended": "landing" if self.landing_time is not None and self["time"][-1] < (self.stop_time or 0)
                else "stop_time"}

    def throw(self) -> dict:
        """The launch in the flight file's metadata: v0 (horizontal speed, m/s), omega0 (spin, rad/s),
        h (height, m), all from the first sample (omega0: the spin output, or the effective FMU's
        parameter)."""
        out = {"v0": float(np.hypot(self["vx"][0], self["vy"][0])), "h": float(self["z"][0])}
        if "spin" in self.columns:
            out["omega0"] = float(abs(self["spin"][0]))
        elif "omega0" in self.start_values:
            out["omega0"] = float(self.start_values["omega0"])
        return out

    def to_flight_csv(self, path: str | Path, noise: float = 0.0, seed: int = 0, after_landing: bool = False) -> Path:
        """The flight as a flight file (`beermat-fmi identify` reads it): t, x, y, z with the launch in
        `# omega0`, `# v0`, `# h` (and `# noise`), samples up to the landing unless after_landing,
        Gaussian noise of `noise` m on each coordinate (a filmed track)."""
        from beermat_fmi.fits.flightdata import write_flight
        check_noise(noise)
        if not self.is_disk:
            raise ValueError(f"a flight file needs a disk FMU's x, y, z; {self.fmu.name} is none: write every output "
                             "with to_csv (simulate --outputs-csv)")
        t = self["time"]
        keep = np.ones(t.size, dtype=bool)
        if not after_landing and self.landing_time is not None:
            keep = t <= self.landing_time + 1e-12
        rng = np.random.default_rng(seed)
        xyz = [np.asarray(self[n], dtype=float)[keep] for n in ("x", "y", "z")]
        if noise > 0:
            xyz = [c + rng.normal(0.0, noise, c.size) for c in xyz]
        meta = {**self.throw(), "fmu": self.fmu.name}
        if noise > 0:
            meta["noise"] = noise
        return write_flight(path, t[keep], xyz[1], x=xyz[0], z=xyz[2], meta=meta)

    def to_csv(self, path: str | Path, noise: float = 0.0, seed: int = 0) -> Path:
        """Every recorded column (time first), the format `identify --model` reads; with noise (a standard
        deviation in each column's own units) Gaussian noise on the Float64 outputs and a `# noise:` line.
        Written atomically (a temporary name in the folder, then renamed)."""
        check_noise(noise)
        path = Path(path)
        names = list(self.columns)
        rng = np.random.default_rng(seed)
        columns = {n: (np.asarray(v, float) + rng.normal(0.0, noise, len(v)) if noise > 0 and n != "time"
                       and np.asarray(v).dtype.kind == "f" else v) for n, v in self.columns.items()}
        with atomic(path) as tmp, open(tmp, "w", newline="") as f:
            if noise > 0:
                f.write(f"# noise: {noise!r}\n")
            w = csv.writer(f)
            w.writerow(names)
            for row in zip(*(columns[n] for n in names)):
                w.writerow([repr(float(v)) if not isinstance(v, (bool, np.bool_)) else int(v) for v in row])
        return path

    def plot(self, path: str | Path, outputs=None) -> Path:
        """A PNG: the chosen outputs against t, one panel each (default for a disk FMU: x, y, z and the tilt
        from backspin; for any other FMU: every numeric output, at most eight)."""
        if outputs or not self.is_disk:
            return self._plot_outputs(path, list(outputs or [n for n, v in self.columns.items() if n != "time"
                                                             and np.asarray(v).dtype.kind in "fiub"][:8]))
        return save_figure(self.figure(), path, 110)

    def figure(self):
        """A disk flight's figure: x, y, z and the tilt from backspin against t, titled with the FMU,
        the interface and the throw (v0, omega0, h)."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        t = self["time"]
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        for n in ("x", "y", "z"):
            ax1.plot(t, self[n], label=n)
        ax1.set_ylabel("position / m")
        ax2.plot(t, np.degrees(self.tilt()), color="k", label="tilt from backspin")
        ax2.set_ylabel("backspin angle / deg" if "backspin_angle" in self.columns else "|vartheta + pi/2| / deg")
        ax2.set_xlabel("t / s")
        if self.landing_time is not None:
            for ax in (ax1, ax2):
                ax.axvline(self.landing_time, ls=":", color="grey", label=f"landing, t = {self.landing_time:.4f} s")
        ax1.legend(fontsize=8)
        throw = self.throw()
        launch = f"v₀ = {throw['v0']:.4g} m/s" + (f", ω₀ = {throw['omega0']:.4g} rad/s" if "omega0" in throw else "") \
            + f", h = {throw['h']:.3g} m"
        fig.suptitle(f"{self.fmu.name} ({self.interface}): {launch}", fontsize=10)
        fig.tight_layout()
        return fig

    def _plot_outputs(self, path, names: list) -> Path:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        for n in names:
            self[n]                                   # an unknown name: its KeyError lists the columns
        t = self["time"]
        fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.2 + 1.6 * len(names)), sharex=True, squeeze=False)
        for ax, n in zip(axes[:, 0], names):
            ax.plot(t, np.asarray(self[n], dtype=float), color="k")
            ax.set_ylabel(n)
            for e in self.events():
                ax.axvline(e, ls=":", color="grey", lw=0.8)
        axes[-1, 0].set_xlabel("t / s")
        fig.suptitle(f"{self.fmu.name} ({self.interface}): " + ", ".join(f"{k} = {v:g}" for k, v in
                                                                         list(self.start_values.items())[:4]
                                                                         if isinstance(v, (int, float))))
        fig.tight_layout()
        return save_figure(fig, path, 110)


def set_value(fmu, fmi_version: int, var, value) -> None:
    """Set one variable of an FMPy low-level FMU instance by its type (FMI 2 or 3)."""
    value = coerce(var, value)
    vr = [var.valueReference]
    if var.type in ("Real", "Float64"):
        (fmu.setReal if fmi_version == 2 else fmu.setFloat64)(vr, [value])
    elif var.type == "Boolean":
        fmu.setBoolean(vr, [value])
    elif var.type == "String":
        fmu.setString(vr, [value])
    else:
        (fmu.setInteger if fmi_version == 2 else fmu.setInt32)(vr, [value])


def start_values(md, preset: str | None = None, values: dict | None = None, rpm=None) -> dict:
    """Validated start values by name: the preset's disk and throw, then the throw of rpm, then explicit
    values (each overrides the one before)."""
    variables = variables_by_name(md)
    names = sorted(n for n, v in variables.items() if settable(v))
    out: dict = {}
    disk = {"r", "z0", "vx0"} <= set(variables)
    if (preset is not None or rpm is not None) and not disk:
        raise ValueError(f"{'a preset' if preset is not None else 'rpm'} needs a disk FMU (with r, z0, vx0); "
                         f"set this FMU's values by name instead")
    if preset is not None:
        chosen = disk_preset(preset)
        d, throw = chosen.disk, chosen.throw
        spin = "dpsi0" if "dpsi0" in variables else "omega0"
        given = {"m": d.m, "r": d.r, "d": d.d, "z0": throw.h, "vx0": throw.v0, "vy0": 0.0, "vz0": 0.0,
                 spin: throw.omega0, **chosen.coefficients}
        out.update({k: v for k, v in given.items() if k in variables})
    values = dict(values or {})
    for name in values:
        if name not in variables or not settable(variables[name]):
            raise ValueError(f"unknown parameter {name!r}; valid: {', '.join(names)}")
    if rpm is not None:
        radius = float(values.get("r", out.get("r", variables["r"].start)))
        v0, omega0 = rpm_to_throw(rpm[0], rpm[1], disk_radius=radius)
        throw = {"z0": LAUNCH_HEIGHT, "vx0": v0, "vz0": 0.0}
        throw.update({"dpsi0": omega0} if "dpsi0" in variables else {"omega0": abs(omega0)})
        out.update(throw)
    out.update({k: coerce(variables[k], v) for k, v in values.items()})
    return out


def wind_input(wind, stop_time: float):
    """An FMPy input signal: constant (wx, wy, wz) or rows (t, wx, wy, wz)."""
    if wind is None:
        return None
    arr = np.asarray(wind, dtype=float)
    if arr.shape == (3,):
        arr = np.array([[0.0, *arr], [stop_time, *arr]])
    if arr.ndim != 2 or arr.shape[1] != 4 or not np.all(np.isfinite(arr)):
        raise ValueError("wind must be (wx, wy, wz) or rows (t, wx, wy, wz), finite, in m/s")
    signal = np.zeros(arr.shape[0], dtype=[("time", float), ("wind_x", float), ("wind_y", float), ("wind_z", float)])
    for i, n in enumerate(signal.dtype.names):
        signal[n] = arr[:, i]
    return signal


def simulate(fmu: str | Path = "full", *, interface: str = "cs", fmi_version: int = 3, preset: str | None = None,
             values: dict | None = None, stop_time: float = 2.0, output_interval: float = 0.002, wind=None,
             rpm=None, outputs=None, output_times=None, until_landing: bool = True,
             log_events: bool = False, relative_tolerance: float | None = None) -> SimulationResult:
    """Fly an FMU (a path, or 'full' / 'effective', built on demand) through FMPy.

    until_landing: the recording (every output_interval) ends at the landing (the FMU's
    terminate_on_landing, unless values set it); at most MAX_SAMPLES samples are recorded (SimulationError
    beyond). output_times are all sampled, the landing or not.

    log_events: switch the FMU's logging on and keep its messages (initialisation, chart changes,
    events) in the result's log.

    relative_tolerance: the importer's relative tolerance (default: the FMU's DefaultExperiment, 1e-4
    for beermat-fmi's FMUs): in Model Exchange FMPy's CVode integrates at it; in Co-Simulation FMPy
    passes it to the FMU, whose embedded solver takes it as rtol unless values set rtol.

    output_times: the times (s, ascending, from 0) to sample instead of every output_interval up
    to stop_time; Co-Simulation, one doStep to each time, with a constant wind (wx, wy, wz) at most.
    """
    if interface.lower() not in INTERFACES:
        raise ValueError(f"unknown interface {interface!r}; valid: cs, me")
    for name, v in (("stop_time", stop_time), ("output_interval", output_interval)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive time in s, got {v!r}")
    if relative_tolerance is not None and not (isinstance(relative_tolerance, (int, float))
                                               and 0 < relative_tolerance < 1):
        raise ValueError(f"relative_tolerance must be a number in (0, 1), got {relative_tolerance!r}")
    path = fmu_path(fmu, fmi_version)
    md = read_model_description(str(path))
    variables = variables_by_name(md)
    sv = start_values(md, preset, values, rpm)
    if wind is not None and "wind_x" not in variables:
        raise ValueError(f"{path.name} has no wind input")
    names = outputs or [v.name for v in md.modelVariables if v.causality == "output"]
    unknown = [n for n in names if n not in variables]
    if unknown:
        raise ValueError(f"unknown output(s) {', '.join(unknown)}; valid: {', '.join(variables)}")
    fmi_type = INTERFACES[interface.lower()]
    if output_times is not None:
        if relative_tolerance is not None and "rtol" in variables:    # as the FMU takes an importer's tolerance
            sv = {"rtol": float(relative_tolerance), **sv}
        return _simulate_at(path, md, fmi_type, sv, names, output_times, wind)
    run_values = dict(sv)
    if until_landing and "terminate_on_landing" in variables and "terminate_on_landing" not in sv:
        run_values["terminate_on_landing"] = True
    samples = [0]

    def bounded(_time, _recorder):
        samples[0] += 1
        return samples[0] < MAX_SAMPLES
    with open_instance(path, md, fmi_type, logging_on=log_events) as (unzipdir, instance, log):
        try:
            result = simulate_fmu(unzipdir, model_description=md, fmu_instance=instance, fmi_type=fmi_type,
                                  start_values=run_values, stop_time=stop_time, output_interval=output_interval,
                                  input=wind_input(wind, stop_time), output=names, step_finished=bounded,
                                  relative_tolerance=relative_tolerance)
        except FMICallException as err:
            errors = [message for status, _, message in log if status >= 3] or [str(err)]
            raise SimulationError(f"{path.name}: {'; '.join(errors)}") from None
        except RuntimeError as err:                # FMPy's CVode (Model Exchange) gave up
            if not str(err).startswith("CVode error"):
                raise
            reason = str(err).rsplit(": ", 1)[-1].rstrip(".")
            hint = ("it takes at most 500 steps between output points: give a smaller output_interval or a looser "
                    "relative_tolerance, or use interface cs") if "mxstep" in reason else "try interface cs"
            raise SimulationError(f"{path.name}: FMPy's CVode failed in Model Exchange: {reason} ({hint})") from None
    if samples[0] >= MAX_SAMPLES:
        raise SimulationError(f"{path.name}: stopped after {MAX_SAMPLES} samples at t = {result['time'][-1]:.6g} s "
                              f"without landing: give a larger output_interval or a shorter stop_time "
                              f"({stop_time:g} s every {output_interval:g} s asks for "
                              f"{stop_time / output_interval:.3g} samples)")
    columns = {n: np.asarray(result[n]) for n in result.dtype.names}
    return SimulationResult(columns, path, INTERFACES[interface.lower()], sv, stop_time, list(log))


_DTYPES = {"Boolean": bool, "Integer": np.int32, "Int32": np.int32}


def _simulate_at(path: Path, md, fmi_type: str, sv: dict, names: list, output_times, wind) -> SimulationResult:
    """One Co-Simulation flight sampled at output_times: one doStep to each (FMPy's low-level API)."""
    if fmi_type != "CoSimulation":
        raise ValueError("output_times needs interface cs (Model Exchange samples every output_interval)")
    start = dict(sv)
    if wind is not None:
        w = np.asarray(wind, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)):
            raise ValueError("with output_times, wind must be a constant (wx, wy, wz) in m/s")
        start.update(zip(("wind_x", "wind_y", "wind_z"), map(float, w)))
    times = np.asarray(output_times, dtype=float).ravel()
    if not (times.size and np.all(np.isfinite(times)) and times[0] >= 0 and np.all(np.diff(times) > 0)):
        raise ValueError("output_times must be finite, strictly ascending times in s from 0")
    variables = variables_by_name(md)
    strings = [n for n in names if variables[n].type == "String"]
    if strings:
        raise ValueError(f"output {strings[0]} is a String; give numeric outputs with output_times")
    with open_instance(path, md, fmi_type) as (_, fmu, log):
        try:
            values = _sampled(fmu, 2 if md.fmiVersion == "2.0" else 3, variables, start, names, times)
        except FMICallException as err:
            errors = [message for status, _, message in log if status >= 3] or [str(err)]
            raise RuntimeError(f"{path.name}: {'; '.join(errors)}") from None
    columns = {"time": times.copy()}
    for k, n in enumerate(names):
        kind = variables[n].type
        columns[n] = values[:, k].astype(_DTYPES[kind]) if kind in _DTYPES else values[:, k]
    return SimulationResult(columns, path, fmi_type, sv, float(times[-1]))


def _sampled(fmu, version: int, variables: dict, start: dict, names: list, times) -> np.ndarray:
    """(times, names) values of an instantiated CS FMU set to `start`, initialised at 0 and stepped to each
    time; after a terminal event (FMI 2: discard, FMI 3: terminateSimulation) the rows repeat the last state."""
    for name, value in start.items():
        set_value(fmu, version, variables[name], value)
    initialize(fmu, version)
    read = value_reader(fmu, version, variables, names)
    out = np.empty((times.size, len(names)))
    now, ended = 0.0, False
    for i, t in enumerate(times):
        if t > now and not ended:
            try:
                result = fmu.doStep(now, t - now)
                ended = version == 3 and bool(result[1])          # FMI 3: terminateSimulation
            except FMICallException as err:
                if not (version == 2 and err.status == 2):          # FMI 2: discard at the terminal event
                    raise
                ended = True
            now = t
        out[i] = read()
    return out

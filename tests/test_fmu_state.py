"""The FMU state as plain data: restored in another process, after the library was reloaded, and
rejected with a message when corrupted, of another FMU, FMI version or interface."""

import json
import math
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from fmi_helpers import FMICallException, Opened

ALL = [("full", 2), ("full", 3), ("effective", 2), ("effective", 3)]
WORKER = Path(__file__).parent / "state_worker.py"
WORD = 8
HEADER_WORDS = 1 + 1 + 6 + 2 + 5      # magic, format, token, FMI version, interface, 4 sizes, total size


def _worker(*args):
    proc = subprocess.run([sys.executable, str(WORKER), *map(str, args)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


@pytest.mark.slow
@pytest.mark.parametrize("key", ALL)
def test_state_saved_in_one_process_continues_bit_for_bit_in_another(fmus, key, tmp_path):
    state = tmp_path / "state.bin"
    uninterrupted = _worker(fmus[key], key[1], "save", state)
    restored = _worker(fmus[key], key[1], "restore", state)
    assert restored == uninterrupted            # hex strings of every output at every step: bit for bit
    assert float.fromhex(restored[-1][-1]) == pytest.approx(0.6)


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("solver", ["RODAS4", "ROW23"])
def test_a_stiff_flight_on_a_rosenbrock_method_continues_bit_for_bit_in_another_process(fmus, version, solver,
                                                                                       tmp_path):
    """The stiff variant (c_dyn = 2e4) on a Rosenbrock method: its state (Jacobian, factors, the
    controller's memory) saved mid-flight continues in a fresh process as the flight that was not
    interrupted."""
    state = tmp_path / "state.bin"
    start = json.dumps({"c_dyn": 2e4, "solver": solver, "rtol": 1e-6})
    uninterrupted = _worker(fmus[("full", version)], version, "save", state, start)
    restored = _worker(fmus[("full", version)], version, "restore", state)
    assert restored == uninterrupted
    assert float.fromhex(restored[-1][-1]) == pytest.approx(0.6)


@pytest.mark.parametrize("key", ALL)
def test_state_survives_unloading_and_reloading_the_library(fmus, key):
    with Opened(fmus[key], key[1], "cs") as o:
        o.init()
        for k in range(30):
            o.do_step(k * 0.01, 0.01)
        data = o.save_state()
        ref = []
        for k in range(30, 60):
            o.do_step(k * 0.01, 0.01)
            ref.append(o.get("x", "z", "vx", "vz"))
    with Opened(fmus[key], key[1], "cs") as o:          # a new load of the shared library
        o.restore_state(data)
        got = []
        for k in range(30, 60):
            o.do_step(k * 0.01, 0.01)
            got.append(o.get("x", "z", "vx", "vz"))
    assert got == ref


def _fnv1a(data: bytes) -> int:
    """The state's checksum, written here from its definition (FNV-1a, 64 bit)."""
    h = 1469598103934665603
    for b in data:
        h = ((h ^ b) * 1099511628211) % 2 ** 64
    return h


def _resealed(data: bytes, word: int, value: bytes) -> bytes:
    """The state with one 8-byte word replaced and a valid checksum: only field checks can catch it."""
    body = bytearray(data[:-WORD])
    body[word * WORD:(word + 1) * WORD] = value
    return bytes(body) + struct.pack("<Q", _fnv1a(bytes(body)))


def _word_of(o, field: str) -> int:
    """Index of a field of the FMU state (layout in fmu_state.c)."""
    n_vars = len(o.md.modelVariables)
    mode = HEADER_WORDS
    layout = {"mode": mode, "real": mode + 1, "ival": mode + 1 + n_vars, "time": mode + 1 + 2 * n_vars}
    n_x = len([v for v in o.md.modelVariables if v.derivative is not None])
    n_u = len([v for v in o.md.modelVariables if v.causality == "input"])
    after_u = layout["time"] + 4 + n_x + n_u
    layout.update(x=layout["time"] + 4, chart=after_u, stopped=after_u + 1, ready=after_u + 4,
                  solver_chart=after_u + 5, solver_n=after_u + 7, solver_method=after_u + 8)
    return layout[field]


@pytest.fixture
def stepped(fmus):
    """A full-model FMI 2 CS instance after 0.2 s, its saved state and its outputs then."""
    with Opened(fmus[("full", 2)], 2, "cs") as o:
        o.init()
        o.do_step(0.0, 0.2)
        yield o, o.save_state(), o.get("x", "z", "time")


def _rejected(o, data: bytes) -> str:
    o.log.clear()
    with pytest.raises(FMICallException):
        o.restore_state(data)
    return o.messages()


def test_the_checksum_defined_here_is_the_fmus(stepped):
    o, data, _ = stepped
    assert struct.unpack("<Q", data[-WORD:])[0] == _fnv1a(data[:-WORD])
    assert data[:8] == b"BMFMUST1"


@pytest.mark.parametrize("field, value, message", [
    ("mode", 99, "mode"), ("mode", 1 << 2, "mode"),          # 99: no mode; Event Mode: not a CS mode
    ("chart", 7, "chart"), ("chart", -1, "chart"),
    ("stopped", 2, "flags"), ("solver_chart", 3, "solver chart"), ("solver_n", 3, "number of states"),
    ("solver_method", 9, "method"),
])
def test_an_invalid_field_is_rejected_even_with_a_valid_checksum(stepped, field, value, message):
    o, data, before = stepped
    text = _rejected(o, _resealed(data, _word_of(o, field), struct.pack("<q", value)))
    assert "invalid field" in text and message in text
    assert o.get("x", "z", "time") == before          # the instance is untouched and goes on
    o.do_step(before[2], 0.1)


@pytest.mark.parametrize("field, value, message", [
    ("x", math.nan, "x (states)"), ("x", math.inf, "x (states)"), ("time", math.nan, "time")])
def test_non_finite_numbers_in_a_state_are_rejected(stepped, field, value, message):
    o, data, _ = stepped
    text = _rejected(o, _resealed(data, _word_of(o, field), struct.pack("<d", value)))
    assert "invalid field" in text and message in text


def test_a_parameter_outside_its_range_in_a_state_is_rejected(stepped):
    o, data, _ = stepped
    m = next(v.valueReference for v in o.md.modelVariables if v.name == "m")
    text = _rejected(o, _resealed(data, _word_of(o, "real") + m, struct.pack("<d", -1.0)))
    assert text.endswith("invalid field in the state: m")


def test_corrupted_truncated_and_random_states_are_rejected_with_a_message(stepped):
    o, data, before = stepped
    flipped = bytearray(data)
    for word in range(0, len(data) // WORD, 7):   # a byte in every 7th word, one at a time
        flipped[word * WORD] ^= 0x5A
        text = _rejected(o, bytes(flipped))
        flipped[word * WORD] ^= 0x5A
        assert text, word
    assert "checksum" in _rejected(o, data[:400] + bytes([data[400] ^ 1]) + data[401:])
    assert "bytes" in _rejected(o, data[:-8])
    assert "bytes" in _rejected(o, data + b"\0" * 8)
    size_word = HEADER_WORDS - 1
    assert "bytes" in _rejected(o, data[:size_word * WORD] + struct.pack("<q", 10 ** 12) + data[(size_word + 1) * WORD:])
    assert "magic" in _rejected(o, bytes(len(data)))
    import random
    rng = random.Random(1)
    assert "magic" in _rejected(o, bytes(rng.randrange(256) for _ in range(len(data))))
    assert "format version" in _rejected(o, data[:8] + struct.pack("<q", 1) + data[16:])
    o.restore_state(data)                         # the original is still accepted
    assert o.get("x", "z", "time") == before


def test_a_state_of_another_fmu_version_or_interface_is_refused(fmus):
    with Opened(fmus[("full", 3)], 3, "cs") as o3:
        o3.init()
        o3.do_step(0.0, 0.1)
        fmi3_state = o3.save_state()
    with Opened(fmus[("effective", 2)], 2, "cs") as eff:
        eff.init()
        other_model = eff.save_state()
    with Opened(fmus[("full", 2)], 2, "cs") as o2:
        o2.init()
        assert "FMI 3 instance; this instance is FMI 2" in _rejected(o2, fmi3_state)
        assert "bytes" in _rejected(o2, other_model) or "another FMU" in _rejected(o2, other_model)
        cs_state = o2.save_state()
    with Opened(fmus[("full", 2)], 2, "me") as me:
        me.init()
        assert "Co-Simulation instance; this instance is Model Exchange" in _rejected(me, cs_state)


@pytest.mark.parametrize("version", [2, 3])
def test_model_exchange_state_round_trip_restores_time_states_and_mode(fmus, version):
    with Opened(fmus[("full", version)], version, "me") as o:
        o.init()
        f = o.fmu
        f.enterContinuousTimeMode()
        f.setTime(0.25)
        data = o.save_state()
        x_saved = o.get("x", "z", "time")
        f.setTime(0.5)
        o.restore_state(data)
        assert o.get("x", "z", "time") == x_saved
        f.setTime(0.3)                            # restored into Continuous-Time Mode: SetTime is allowed

"""Run in a fresh Python process by the FMU-state tests: fly an FMU in Co-Simulation, saving or
restoring its serialised state, and print the outputs as exact hex floats (JSON on stdout).

    python state_worker.py FMU VERSION save STATE_FILE [START_VALUES_JSON] -> fly 0 .. 0.3 s, save, fly on to 0.6 s
    python state_worker.py FMU VERSION restore STATE_FILE                  -> restore, fly 0.3 .. 0.6 s
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from fmi_helpers import Opened  # noqa: E402

STEP, SAVE_AT, END = 0.01, 30, 60      # communication steps of 10 ms: save at 0.3 s, end at 0.6 s
OUTPUTS = ("x", "y", "z", "vx", "vy", "vz", "time")


def fly(o, start, stop):
    rows = []
    for k in range(start, stop):
        o.do_step(k * STEP, STEP)
        rows.append([v.hex() for v in o.get(*OUTPUTS)])
    return rows


def main(path, version, action, state_file, start_values="{}"):
    version = int(version)
    with Opened(path, version, "cs") as o:
        if action == "save":
            o.init(**json.loads(start_values))
            fly(o, 0, SAVE_AT)
            Path(state_file).write_bytes(o.save_state())
            rows = fly(o, SAVE_AT, END)
        else:
            o.restore_state(Path(state_file).read_bytes())
            rows = fly(o, SAVE_AT, END)
    print(json.dumps(rows))


if __name__ == "__main__":
    main(*sys.argv[1:])

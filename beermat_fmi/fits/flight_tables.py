"""Per-flight tables: the closed-form fits (lambda, t_i with errors) of filmed flights and their sets'
treadmill speeds -- the paper's, or a user's CSV in the same columns (SI units, rpm)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

from beermat_fmi.fits.identify import paper_table
from beermat_fmi.output_files import atomic

TABLE_COLUMNS = ("fit", "set", "lambda_per_s", "lambda_err_per_s", "t_i_s", "t_i_err_s", "u_l_rpm", "u_r_rpm")
#: optional: the rms residual of the row's closed-form fit (mm), the yardstick of the calibration's shape test
RMS_COLUMN = "rms_residual_mm"


class CalibrationError(ValueError):
    """A table or a request the calibration cannot use; the message says what."""


@dataclass(frozen=True)
class TableRow:
    """One fitted flight: its set's treadmills (rpm) and the closed-form fit's lambda (1/s), t_i (s)."""
    fit: str
    set: str
    u_l: float
    u_r: float
    lam: float
    lam_err: float
    t_i: float
    t_i_err: float
    rms: float | None = None      # m, the rms residual of the filmed flight's closed-form fit (if given)


def paper_rows() -> list[TableRow]:
    """The paper's 13 fitted flights with their sets' treadmill speeds (the project's copy of its tables)."""
    sets = {row["set"]: row for row in paper_table("paper_flight_sets.csv")}
    return [_row({**row, "u_l_rpm": sets[row["set"]]["u_l_rpm"], "u_r_rpm": sets[row["set"]]["u_r_rpm"]}, i + 2,
                 "the paper's table") for i, row in enumerate(paper_table("paper_fit_results.csv"))]


def _row(raw: dict, line: int, source: str) -> TableRow:
    values = {}
    for name in TABLE_COLUMNS[2:]:
        try:
            values[name] = float(raw[name])
        except (TypeError, ValueError):
            raise CalibrationError(f"{source}, line {line}: {name} must be a number, got {raw[name]!r}") from None
        if not math.isfinite(values[name]):
            raise CalibrationError(f"{source}, line {line}: {name} must be finite, got {raw[name]!r}")
    for name in ("lambda_per_s", "lambda_err_per_s", "t_i_s", "t_i_err_s"):
        if values[name] <= 0:
            raise CalibrationError(f"{source}, line {line}: {name} must be > 0, got {values[name]:g}")
    rms = None
    if raw.get(RMS_COLUMN) not in (None, ""):
        try:
            rms = float(raw[RMS_COLUMN]) / 1e3
        except ValueError:
            raise CalibrationError(f"{source}, line {line}: {RMS_COLUMN} must be a number, got "
                                   f"{raw[RMS_COLUMN]!r}") from None
        if not (math.isfinite(rms) and rms > 0):
            raise CalibrationError(f"{source}, line {line}: {RMS_COLUMN} must be > 0, got {raw[RMS_COLUMN]!r}")
    if values["u_l_rpm"] == values["u_r_rpm"]:
        raise CalibrationError(f"{source}, line {line}: u_l_rpm = u_r_rpm throws without spin")
    if values["u_l_rpm"] == -values["u_r_rpm"]:
        raise CalibrationError(f"{source}, line {line}: u_l_rpm = -u_r_rpm throws without forward speed (v0 = 0): "
                               "no flight to fit")
    return TableRow(str(raw["fit"]), str(raw["set"]), values["u_l_rpm"], values["u_r_rpm"], values["lambda_per_s"],
                    values["lambda_err_per_s"], values["t_i_s"], values["t_i_err_s"], rms)


def read_table(path: str | Path) -> list[TableRow]:
    """A user's table: CSV with the columns TABLE_COLUMNS (the paper's fit table plus the sets' rpm) and
    optionally RMS_COLUMN."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"no table file {path}")
    with path.open(newline="") as f:
        numbered = [(n, line) for n, line in enumerate(f, start=1) if line.strip() and not line.lstrip().startswith("#")]
    reader = csv.DictReader(line for _, line in numbered)
    header = reader.fieldnames or []
    missing = [c for c in TABLE_COLUMNS if c not in header]
    if missing:
        raise CalibrationError(f"{path}: missing column(s) {', '.join(missing)}; "
                               f"a table needs {', '.join(TABLE_COLUMNS)}")
    rows = [_row(raw, numbered[reader.line_num - 1][0], str(path)) for raw in reader]
    if len(rows) < 3:
        raise CalibrationError(f"{path}: {len(rows)} row(s); the calibration needs at least 3")
    return rows


def write_table(rows: list[TableRow], path: str | Path) -> Path:
    """rows as a CSV table in TABLE_COLUMNS, and RMS_COLUMN where every row has it (what read_table and
    `calibrate --table` read)."""
    path = Path(path)
    with_rms = bool(rows) and all(r.rms is not None for r in rows)
    with atomic(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TABLE_COLUMNS + ((RMS_COLUMN,) if with_rms else ()))
        for r in rows:
            w.writerow([r.fit, r.set, r.lam, r.lam_err, r.t_i, r.t_i_err, r.u_l, r.u_r]
                       + ([f"{1e3 * r.rms:.15g}"] if with_rms else []))
    return path

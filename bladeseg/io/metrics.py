"""The per-pass metrics of a run, declared once.

:data:`METRICS` lists every column of ``metrics.csv``: its name, type, unit,
meaning and how it is computed. The CSV header, the check of every record
(:func:`check_row`), the typed reading (:func:`read_metrics`) and the table in
``docs/run-directory.md`` (:func:`markdown_table`, kept in step by a test)
all come from it.
"""
from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence, Union

import numpy as np

from bladeseg.errors import RunError, damaged_file

__all__ = ["Metric", "METRICS", "COLUMN_NAMES", "TIMING_COLUMNS", "METRIC_COLUMNS", "format_value",
           "parse_value", "check_row", "read_metrics", "metrics_as_arrays", "MetricsFile", "markdown_table"]

METRICS_FILE = "metrics.csv"


@dataclass(frozen=True)
class Metric:
    name: str
    type: type
    unit: str
    meaning: str
    computed: str
    timing: bool = False


METRICS: tuple[Metric, ...] = (
    Metric("pass", int, "-", "pass number N (0: the settled bed, before the blade moves)", "run loop"),
    Metric("step", int, "-", "engine step count at the record", "engine"),
    Metric("time", float, "s", "simulated time since t = 0 (settling included)", "engine"),
    Metric("blade_time", float, "s", "simulated time since the blade started",
           "(step - blade start step) x dt"),
    Metric("blade_z", float, "m", "blade centre z in [0, L_z)", "blade spheres, wrapped"),
    Metric("segregation_index", float, "-", "Y_CM = (y_L/y_CM - 1)/(1 - c_L), outside the blade region",
           "analysis.segregation_index"),
    Metric("segregation_index_whole_bed", float, "-", "Y_CM over the whole bed (no blade region excluded)",
           "analysis.segregation_index"),
    Metric("y_large", float, "m", "y_L: volume-weighted mean height of large particles above the wall top",
           "analysis.segregation_index"),
    Metric("y_small", float, "m", "y_S: same for small particles", "analysis.segregation_index"),
    Metric("y_cm", float, "m", "y_CM = c_L y_L + (1 - c_L) y_S, the bed's centre-of-mass height",
           "analysis.segregation_index"),
    Metric("large_fraction", float, "-", "c_L: volume fraction of large particles outside the blade region",
           "analysis.segregation_index"),
    Metric("n_large", int, "-", "large particles outside the blade region", "analysis.segregation_index"),
    Metric("n_small", int, "-", "small particles outside the blade region", "analysis.segregation_index"),
    Metric("region_method", str, "-", "blade region: window (the run's blade window) or none (no blade)",
           "analysis.blade_window"),
    Metric("region_z_min", float, "m", "blade region start (periodic; > region_z_max when it wraps)",
           "analysis.blade_window"),
    Metric("region_z_max", float, "m", "blade region end", "analysis.blade_window"),
    Metric("region_length", float, "m", "blade region streamwise length", "analysis.blade_window"),
    Metric("region_rule", str, "-", "the one blade-region rule of the run (the same at every record)",
           "sim.measure.region_rule"),
    Metric("bump_outside_region", float, "m", "length of the bump detected on the surface that the blade "
                                              "window leaves in (0: covered, or no bump)",
           "analysis.detect_blade_region, analysis.outside_length"),
    Metric("surface_level", float, "m", "undisturbed free-surface height above the wall top (profile median)",
           "analysis.undisturbed_level"),
    Metric("bump_height", float, "m", "the bump: highest surface bin from L_z/8 behind to L_z/4 ahead of the "
                                      "blade, above the undisturbed level (as flow/bump.csv; NaN without a blade)",
           "analysis.blade_bump"),
    Metric("kinetic_energy", float, "J", "translational + rotational kinetic energy of the bed particles",
           "engine.kinetic_energy"),
    Metric("max_overlap", float, "m", "largest contact overlap", "engine.max_overlap"),
    Metric("max_overlap_over_d_small", float, "-", "max_overlap / d_S", "max_overlap / bed.d_small"),
    Metric("wall_seconds", float, "s", "wall time spent stepping this pass (N = 0: settling; 0 if the bed "
                                       "came from the cache)", "run loop", timing=True),
    Metric("particle_steps_per_second", float, "1/s", "all particles (wall and blade included) x steps / "
                                                      "wall_seconds", "run loop", timing=True),
    Metric("region_note", str, "-", "where the detected bump reaches beyond the blade window, if it does",
           "sim.measure"),
)
COLUMN_NAMES = tuple(m.name for m in METRICS)
TIMING_COLUMNS = tuple(m.name for m in METRICS if m.timing)
"""The only columns that differ between two runs of one scene on one backend, precision and thread count."""
METRIC_COLUMNS = tuple((m.name, m.type, m.unit, m.meaning) for m in METRICS)
"""(name, type, unit, meaning) in file order."""
_TYPES = {m.name: m.type for m in METRICS}
_TYPE_WORDS = {int: "an integer", float: "a number"}


def format_value(value) -> str:
    """A CSV cell: ``repr`` of floats (round-trips exactly), empty for None/NaN/inf."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return repr(v) if math.isfinite(v) else ""
    return str(value)


def parse_value(name: str, text: str):
    """A CSV cell of column ``name`` back to its type (empty: NaN, or None for ints)."""
    kind = _TYPES.get(name, str)
    if kind is str:
        return text
    if text == "":
        return None if kind is int else math.nan
    return kind(text) if kind is float else int(text)


def check_row(row: dict) -> dict:
    """Raise if ``row`` does not have exactly the declared columns; returns it."""
    missing = [n for n in COLUMN_NAMES if n not in row]
    extra = [n for n in row if n not in _TYPES]
    if missing or extra:
        raise ValueError(f"metrics row does not match bladeseg.io.metrics.METRICS: missing {missing}, "
                         f"undeclared {extra}")
    return row


METRICS_REMEDY = ("the run appends one line per record: a damaged line is usually the last one, cut by a "
                  "crash; resume from the checkpoint (it trims the file) or restore it from a backup")
REQUIRED_COLUMNS = ("pass", "segregation_index")


def read_metrics(run_dir: Union[str, Path]) -> list[dict]:
    """Rows of ``metrics.csv`` as dicts (typed; undefined floats are NaN);
    :class:`~bladeseg.errors.DamagedFileError` naming the file and the line
    when it is not a table bladeseg writes (no header, binary content, a line
    with another number of fields, a value of the wrong type)."""
    path = Path(run_dir) / METRICS_FILE
    if not path.exists():
        raise RunError(f"{path} does not exist (not a bladeseg run directory?)")
    try:
        with open(path, newline="", encoding="utf-8") as f:
            table = list(csv.reader(f))
    except (IsADirectoryError, PermissionError) as err:
        raise damaged_file(path, f"it cannot be read ({err.strerror or err})", METRICS_REMEDY) from None
    except (UnicodeDecodeError, csv.Error) as err:
        raise damaged_file(path, f"it is not a UTF-8 CSV table ({err})", METRICS_REMEDY) from None
    if not table:
        raise damaged_file(path, "it is empty (not even the header the run writes first)", METRICS_REMEDY)
    header = table[0]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing or len(set(header)) != len(header):
        raise damaged_file(path, f"its header line is not a metrics header (missing {', '.join(missing)})"
                           if missing else "its header repeats a column", METRICS_REMEDY)
    rows = []
    for line_no, values in enumerate(table[1:], start=2):
        if len(values) != len(header):
            raise damaged_file(path, f"line {line_no} has {len(values)} fields, the header {len(header)}",
                               METRICS_REMEDY)
        row = {}
        for k, v in zip(header, values):
            try:
                row[k] = parse_value(k, v)
            except ValueError:
                raise damaged_file(path, f"line {line_no}, column {k}: {v[:40]!r} is not {_TYPE_WORDS[_TYPES[k]]}",
                                   METRICS_REMEDY) from None
        rows.append(row)
    return rows


def metrics_as_arrays(rows: Sequence[dict]) -> dict:
    """Columns of metric rows as numpy arrays (strings as object arrays)."""
    if not rows:
        return {name: np.zeros(0) for name in COLUMN_NAMES}
    out = {}
    for name in rows[0]:
        kind = _TYPES.get(name, str)
        values = [r[name] for r in rows]
        if kind is int:
            out[name] = np.array([-1 if v is None else v for v in values], dtype=np.int64)
        elif kind is float:
            out[name] = np.array(values, dtype=np.float64)
        else:
            out[name] = np.array(values, dtype=object)
    return out


class MetricsFile:
    """``metrics.csv``: a header, then one appended and fsynced line per record."""

    def __init__(self, run_dir: Union[str, Path]):
        self.path = Path(run_dir) / METRICS_FILE

    def start(self):
        """Write the header (a new file)."""
        with open(self.path, "w", newline="", encoding="utf-8") as f:
            csv.writer(f).writerow(COLUMN_NAMES)
            f.flush()
            os.fsync(f.fileno())

    def append(self, row: dict):
        check_row(row)
        with open(self.path, "a", newline="", encoding="utf-8") as f:
            csv.writer(f).writerow([format_value(row[c]) for c in COLUMN_NAMES])
            f.flush()
            os.fsync(f.fileno())

    @property
    def size(self) -> int:
        return self.path.stat().st_size

    def truncate(self, size: int) -> int:
        """Cut the file back to ``size`` bytes; returns the bytes removed."""
        actual = self.path.stat().st_size if self.path.exists() else -1
        if actual < size:
            raise RunError(f"{self.path} is shorter ({actual} bytes) than at the checkpoint ({size} bytes): "
                           f"records the checkpoint relies on are missing")
        if actual > size:
            with open(self.path, "r+b") as f:
                f.truncate(size)
                f.flush()
                os.fsync(f.fileno())
        return actual - size


def markdown_table() -> str:
    """The metrics table of ``docs/run-directory.md``."""
    lines = ["| column | unit | meaning | computed by |", "|---|---|---|---|"]
    for m in METRICS:
        lines.append(f"| `{m.name}` | {m.unit} | {m.meaning} | {m.computed} |")
    return "\n".join(lines) + "\n"

"""The metrics declaration: the CSV header, the record check and the docs table come from it."""
import math
from pathlib import Path

import pytest

from bladeseg.io import metrics as M

DOCS = Path(__file__).resolve().parents[2] / "docs" / "run-directory.md"


def test_docs_table_is_generated_from_the_declaration():
    assert M.markdown_table() in DOCS.read_text()


def test_every_metric_has_a_unit_a_meaning_and_a_source():
    assert len(set(M.COLUMN_NAMES)) == len(M.COLUMN_NAMES)
    for m in M.METRICS:
        assert m.unit and m.meaning and m.computed, m.name
    assert M.TIMING_COLUMNS == ("wall_seconds", "particle_steps_per_second")


def test_a_row_must_match_the_declaration():
    row = {name: 0 for name in M.COLUMN_NAMES}
    assert M.check_row(row) is row
    with pytest.raises(ValueError, match="missing"):
        M.check_row({k: v for k, v in row.items() if k != "y_cm"})
    with pytest.raises(ValueError, match="undeclared"):
        M.check_row(dict(row, surprise=1))


def test_values_round_trip_through_the_file(tmp_path):
    f = M.MetricsFile(tmp_path)
    f.start()
    row = {name: (0.1 + 1e-17 if t is float else (3 if t is int else "surface"))
           for name, t in ((m.name, m.type) for m in M.METRICS)}
    row["bump_height"] = math.nan
    row["n_large"] = None
    f.append(row)
    size = f.size
    f.append(row)
    back = M.read_metrics(tmp_path)
    assert len(back) == 2 and back[0]["time"] == row["time"] and math.isnan(back[0]["bump_height"])
    assert back[0]["n_large"] is None and back[0]["region_method"] == "surface"
    assert f.truncate(size) > 0 and len(M.read_metrics(tmp_path)) == 1
    with pytest.raises(M.RunError, match="shorter"):
        f.truncate(size + 1)

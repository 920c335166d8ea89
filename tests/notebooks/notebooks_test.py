"""The notebooks under notebooks/: each executed top to bottom in FAST mode in
a fresh kernel (any cell error fails its test with that cell's error), and
what it produced checked; every notebook as kept in git: no outputs, a
"parameters" cell, and no timing that the documentation does not state."""
import csv
import json
import re
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))
CELL_TIMEOUT = 300  # seconds per cell; FAST cells take seconds, a loaded 2-core machine several times that
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), *sorted((REPO / "docs" / "measurements").glob("*.md"))]

nbformat = pytest.importorskip("nbformat")


def parameters_index(nb) -> int:
    return next(i for i, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", []))


def execute(path: Path, tmp_path: Path):
    """``path`` executed with FAST = True and its outputs under ``tmp_path``; the executed notebook."""
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    nb = nbformat.read(path, as_version=4)
    nb.cells.insert(parameters_index(nb) + 1, nbformat.v4.new_code_cell(
        f"FAST = True\nOUT = {str(tmp_path / 'outputs')!r}"))
    t0 = time.perf_counter()
    client = nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    try:
        client.execute()  # CellExecutionError names the cell and its error
    finally:
        nbformat.write(nb, tmp_path / path.name)  # the executed notebook, for a look at a failure
        print(f"{path.name}: executed in {time.perf_counter() - t0:.1f} s")
    return nb


def outputs(nb, kind=None):
    """Every output of every code cell (of output type or MIME type ``kind``)."""
    out = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    if kind is None:
        return out
    return [o for o in out if o.output_type == kind or kind in o.get("data", {})]


def text_of(nb) -> str:
    parts = []
    for o in outputs(nb):
        if o.output_type == "stream":
            parts.append(o.text)
        for mime in ("text/plain", "text/markdown", "text/html"):
            if mime in o.get("data", {}):
                parts.append(o.data[mime])
    return "\n".join(parts)


def check_quickstart(nb, out: Path):
    (run_dir,) = (out / "outputs").iterdir()
    with open(run_dir / "metrics.csv", newline="") as f:
        ycm = [float(r["segregation_index"]) for r in csv.DictReader(f)]
    assert len(ycm) == 3 and all(-1.0 <= y <= 1.0 for y in ycm)          # Y_CM is bounded by its definition
    assert "Y_CM by pass: " + ", ".join(f"{y:.3f}" for y in ycm) in text_of(nb)
    assert len(outputs(nb, "image/png")) >= 2                             # the settled bed, the Y_CM plot
    # the run's progress bar is a widget in the kernel; the watcher's frame is one display updated in place
    assert outputs(nb, "application/vnd.jupyter.widget-view+json")
    watcher = [o for o in outputs(nb, "text/html") if "data:image/png;base64" in o.data["text/html"]]
    assert len(watcher) == 1 and "<code>pass 2: Y_CM" in watcher[0].data["text/html"]  # one area, updated
    assert any("<video" in o.data["text/html"] for o in outputs(nb, "text/html"))


def check_explorer(nb, out: Path):
    text = text_of(nb)
    assert "run-1: Y_CM" in text and "run-2: Y_CM" in text
    (error,) = [line for line in text.splitlines() if line.startswith("bladeseg: error: ")]
    assert "bed.large_fraction" in error and "Traceback" not in text
    (table,) = [o.data["text/html"] for o in outputs(nb, "text/html") if "Y_CM last" in o.data["text/html"]]
    assert "run-1" in table and "run-2" in table and "run-3" not in table
    speeds = [float(s) for s in re.findall(r'<td>(0\.\d+)</td>', table)]
    assert 0.3 in speeds                                                  # the second click's blade speed
    assert "blade speed 0.2 m/s" in text
    assert outputs(nb, "image/png")


def check_study(nb, out: Path):
    (table,) = [o.data["text/markdown"] for o in outputs(nb, "text/markdown")]
    rows = [line for line in table.splitlines() if line.startswith("| tiny_")]
    assert [r.split("|")[1].strip() for r in rows] == ["tiny_blade.height_ratio-2.5", "tiny_blade.height_ratio-4"]
    assert [r.split("|")[3].strip() for r in rows] == ["2.5", "4"]
    assert "{'queued': 0, 'running': 0, 'done': 2, 'failed': 0}" in text_of(nb)
    # every figure of the collection is drawn or named with the reason it is not (two passes resolve no
    # tau: the collapse and the scaling say why); Y_CM(N) of the cases and the mean speed are drawn
    from bladeseg.sweep.collect_figures import FIGURE_NAMES
    text = text_of(nb)
    (line,) = [ln for ln in text.splitlines() if ln.startswith("drawn: ")]
    drawn = set(line[len("drawn: "):].split(", "))
    skipped = {name for name in FIGURE_NAMES if f"{name}: not drawn (" in text}
    assert drawn | skipped == set(FIGURE_NAMES) and not drawn & skipped, (drawn, skipped)
    assert {"ycm", "mean_speed"} <= drawn
    assert len(outputs(nb, "image/png")) >= len(drawn) + 1               # and one run's own figures


def check_accuracy(nb, out: Path):
    (table,) = [o.data["text/markdown"] for o in outputs(nb, "text/markdown")]
    labels = [line.split("|")[1].strip() for line in table.splitlines()
              if line.startswith("| ") and not line.startswith("| run")]
    assert labels[:3] == ["reference-seed0", "reference-seed1", "normal_clamp-true"]
    with open(out / "outputs" / "accuracy-fast" / "accuracy.csv", newline="") as f:
        assert [r["label"] for r in csv.DictReader(f)] == labels[:3]
    assert outputs(nb, "image/png")


CHECKS = {"01-quickstart.ipynb": check_quickstart, "02-parameter-explorer.ipynb": check_explorer,
          "03-the-study.ipynb": check_study, "04-accuracy-vs-cost.ipynb": check_accuracy}


def test_every_notebook_has_its_check():
    assert sorted(CHECKS) == [p.name for p in NOTEBOOKS]


# Every notebook runs in its FAST mode; in CI the explorer. The quickstart's FAST mode is a tiny run
# with its frame, figures and movie (tests/sim, tests/viz in CI), the study notebook's a small sweep
# and its collection (tests/sweep), the accuracy notebook's the quick accuracy study (tests/studies).
LONG: set = {"01-quickstart.ipynb", "03-the-study.ipynb", "04-accuracy-vs-cost.ipynb"}


@pytest.mark.slow
@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.long) if p.name in LONG else p
                                  for p in NOTEBOOKS], ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_in_fast_mode(path, tmp_path):
    nb = execute(path, tmp_path)
    CHECKS[path.name](nb, tmp_path)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_in_git_has_no_outputs_and_a_parameters_cell(path):
    text = path.read_text()
    nb = nbformat.reads(text, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)
    first = code[0]
    assert first.metadata.get("tags") == ["parameters"] and parameters_index(nb) == nb.cells.index(first)
    assert re.search(r"^FAST = False\b", first.source, re.M)
    assert re.search(r"^OUT = ", first.source, re.M)
    assert "# Cost" in first.source or "cost" in first.source.lower()
    assert json.loads(text)["nbformat"] == 4


UNITS = {"s": "s", "seconds": "s", "min": "min", "minutes": "min", "h": "h", "hours": "h"}
TIMING = re.compile(r"(\d+(?:\.\d+)?(?:-\d+(?:\.\d+)?)?)\s*(seconds|minutes|hours|min|s|h)\b")


def timings(text: str) -> set:
    return {f"{n} {UNITS[u]}" for n, u in TIMING.findall(" ".join(text.split()))}


def prose(nb) -> str:
    """The markdown cells and the comments of the code cells (where timings are stated)."""
    parts = []
    for c in nb.cells:
        if c.cell_type == "markdown":
            parts.append(c.source)
        else:
            parts += [line.split("#", 1)[1] for line in c.source.splitlines() if "#" in line]
    return "\n".join(parts)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_timings_are_the_documented_ones(path):
    nb = nbformat.read(path, as_version=4)
    stated = timings(prose(nb))
    documented = set().union(*(timings(p.read_text()) for p in DOCS))
    assert stated - documented == set(), "timings the README and docs/ do not state"
    if path.name == "01-quickstart.ipynb":  # the demo's measured cost, as the README states it
        assert {"5 min", "8 s", "12 s"} <= stated
    if path.name == "03-the-study.ipynb":
        assert "89 min" in stated

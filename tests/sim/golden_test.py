"""Golden test: the tiny preset's metrics are bit-identical to those the engine
produced before the run loop became writers on triggers.

The engine is deterministic (no float atomics; fixed summation order), so on
the same CPU features, backend, precision and thread count every non-timing
column of ``metrics.csv`` must match ``golden/tiny_metrics.csv`` exactly. On
other CPU features the JIT may contract floating-point operations
differently and a chaotic DEM run diverges, so the test is skipped there with
the reason (regenerate the file with the command in ``tiny_metrics.json``).
"""
import csv
import json
import platform
from pathlib import Path

import pytest

from bladeseg import runtime
from bladeseg.sim.run import Run

GOLDEN = Path(__file__).parent / "golden"
META = json.loads((GOLDEN / "tiny_metrics.json").read_text())


def cpu_features():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("flags"):
                flags = set(line.split(":")[1].split())
                return sorted(f for f in flags if f in {"avx", "avx2", "fma", "avx512f", "sse4_2"})
    except OSError:
        pass
    return None


@pytest.mark.slow
def test_tiny_metrics_match_the_golden_file(tmp_path):
    rt = runtime.current()
    if (rt.arch, rt.precision, rt.threads) != (META["arch"], META["precision"], META["threads"]):
        pytest.skip(f"golden metrics are for {META['arch']}/{META['precision']}/{META['threads']} threads")
    if platform.machine() != META["machine"] or cpu_features() != META["cpu_features"]:
        pytest.skip(f"golden metrics were made on {META['machine']} with {META['cpu_features']}")
    run = Run.create("tiny", tmp_path / "tiny", passes=META["passes"], use_cache=False, console=False)
    run.run()
    with open(GOLDEN / "tiny_metrics.csv", newline="") as f:
        golden = list(csv.DictReader(f))
    with open(tmp_path / "tiny" / "metrics.csv", newline="") as f:
        got = list(csv.DictReader(f))
    assert len(got) == len(golden)
    for g, r in zip(golden, got):
        for key, value in g.items():
            assert r[key] == value, (g["pass"], key, value, r[key])
    run.close()

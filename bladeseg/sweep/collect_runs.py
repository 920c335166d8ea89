"""The run directories a collection reads: one run (its ``scene.toml``,
``metrics.csv`` and, when recorded, ``flow/mean_speed.csv``), and a sweep
directory (``sweep.toml`` names each run's id, case, seed and folder;
``status.csv`` says which are done). :mod:`bladeseg.sweep.collect` combines them.
"""
from __future__ import annotations

import csv
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Union

import numpy as np

from bladeseg.analysis.fit import FitResult, fit_exponential
from bladeseg.errors import RunError
from bladeseg.io.flow import read_mean_speed
from bladeseg.io.metrics import METRICS_FILE, metrics_as_arrays, read_metrics
from bladeseg.sweep.plan import PLAN_FILE
from bladeseg.sweep.status import STATUS_FILE

__all__ = ["PLAN_FILE", "STATUS_FILE", "SCENE_FILE", "RunResult", "PendingRun", "fit_or_none", "read_run",
           "sweep_runs"]

SCENE_FILE = "scene.toml"
PathLike = Union[str, Path]


@dataclass
class RunResult:
    """One collected run: its series ``Y_CM(N)``, its own fit (None when it
    cannot be fitted, ``verdict`` says why), its cost and mean speed."""
    id: str
    case: str
    seed: int
    path: Path
    scene: object
    N: np.ndarray
    Y: np.ndarray
    fit: Optional[FitResult]
    verdict: str
    wall_seconds: float
    particle_steps: float
    mean_speed_over_vb: float = math.nan


@dataclass
class PendingRun:
    """A run of a sweep that is not collected (queued, running, failed, or no metrics yet)."""
    id: str
    case: str
    seed: int
    path: Path
    state: str
    note: str = ""


def fit_or_none(N, Y, sigma=None, sigma_dof=None) -> tuple:
    """``(FitResult or None, verdict)`` of a series (``sigma`` estimated with
    ``sigma_dof`` degrees of freedom: :func:`bladeseg.analysis.fit.fit_exponential`)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fit_exponential(N, Y, sigma=sigma, sigma_dof=sigma_dof)
    except (ValueError, RuntimeError) as err:
        return None, f"exponential model not fitted: {err}"
    return (fit if math.isfinite(fit.tau) else None), fit.verdict


def _scene(path: Path):
    from bladeseg.config import Scene
    toml = path / SCENE_FILE
    if not toml.exists():
        raise RunError(f"{path} has no {SCENE_FILE} (not a bladeseg run directory)")
    try:
        return Scene.from_toml(toml, validate=False)
    except (ValueError, TypeError, OSError) as err:
        raise RunError(f"{toml} cannot be read as a scene ({err})") from None


def read_run(path: PathLike, run_id: Optional[str] = None, case: Optional[str] = None,
             seed: Optional[int] = None) -> RunResult:
    """One run directory (case and seed from its scene unless given)."""
    path = Path(path)
    if not path.is_dir():
        raise RunError(f"{path} is not a directory (give a sweep directory or bladeseg run directories)")
    if not (path / METRICS_FILE).exists():
        raise RunError(f"{path} has no {METRICS_FILE} (not a bladeseg run directory)")
    scene = _scene(path)
    rows = read_metrics(path)
    if not rows:
        raise RunError(f"{path / METRICS_FILE} holds no rows yet (the run has not reached N = 0)")
    m = metrics_as_arrays(rows)
    N, Y = m["pass"].astype(np.float64), m["segregation_index"]
    wall, rate = m["wall_seconds"], m["particle_steps_per_second"]
    timed = np.isfinite(wall) & np.isfinite(rate) & (wall > 0)
    fit, verdict = fit_or_none(N, Y)
    speed = read_mean_speed(path)
    mean_speed = math.nan
    if speed is not None:
        v = speed["mean_speed_over_vb"][(speed["pass"] >= 1) & np.isfinite(speed["mean_speed_over_vb"])]
        mean_speed = float(v.mean()) if v.size else math.nan
    return RunResult(run_id or path.name, case or scene.name, int(scene.seed if seed is None else seed), path,
                     scene, N, Y, fit, verdict, float(np.nansum(wall)), float(np.sum(wall[timed] * rate[timed])),
                     mean_speed)


def _states(sweep_dir: Path) -> Optional[dict]:
    """``{id: state}`` from ``status.csv``, or None when the sweep has none."""
    path = sweep_dir / STATUS_FILE
    if not path.exists():
        return None
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if not reader.fieldnames or not {"id", "state"} <= set(reader.fieldnames):
                raise RunError(f"{path} has no id and state columns (not a bladeseg sweep status table)")
            return {row["id"]: row["state"] for row in reader}
    except (UnicodeDecodeError, csv.Error) as err:
        raise RunError(f"{path} cannot be read as a status table ({err})") from None


def sweep_runs(sweep_dir: Path) -> tuple:
    """``(runs, pending)`` of a sweep directory: the done runs read, the others listed."""
    from bladeseg.config.tomlio import read_toml_file
    plan_path = sweep_dir / PLAN_FILE
    try:
        plan = read_toml_file(plan_path)
    except (ValueError, OSError) as err:
        raise RunError(f"{plan_path} cannot be read ({err})") from None
    entries = plan.get("run", [])
    if not isinstance(entries, list) or not entries:
        raise RunError(f"{plan_path} lists no [[run]] (an empty sweep: nothing to collect)")
    states = _states(sweep_dir)
    runs, pending = [], []
    for i, e in enumerate(entries):
        try:
            rid, case, seed, rel = str(e["id"]), str(e["case"]), int(e["seed"]), str(e["dir"])
        except (KeyError, TypeError, ValueError) as err:
            raise RunError(f"{plan_path}: [[run]] number {i + 1} lacks id, case, seed or dir ({err})") from None
        path = sweep_dir / rel
        has_rows = (path / METRICS_FILE).exists() and bool(read_metrics(path))
        if states is not None:
            state = states.get(rid, "queued")
        elif has_rows:
            # no status table: a run is done when it reached the passes its scene asks for
            state = "done" if int(read_metrics(path)[-1]["pass"]) >= _scene(path).run.passes else "running"
        else:
            state = "queued"
        if state == "done" and has_rows:
            runs.append(read_run(path, rid, case, seed))
        else:
            note = "done in status.csv but metrics.csv holds no rows" if state == "done" else ""
            pending.append(PendingRun(rid, case, seed, path, state, note))
    return runs, pending

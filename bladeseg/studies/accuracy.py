"""What accuracy costs in time (spec section 4): ``bladeseg study accuracy``.

For one base scene, one knob at a time is moved away from a *reference* (every
studied knob at its most accurate value, the first of its list); every variant
is a real run (:meth:`bladeseg.run.Run.create` then ``run()``) in its own
directory, and each is reported as accuracy against the reference and against
analytic results versus wall time::

    python -m bladeseg.studies.accuracy --quick                       # tiny scene, seconds
    python -m bladeseg.studies.accuracy --knobs tc_over_dt,precision  # demo scene, minutes
    python -m bladeseg.studies.accuracy --values tc_over_dt=100,50,25 --passes 5 --seeds 3

Knobs (:data:`KNOBS`; the first value of each list is the reference's)
----------------------------------------------------------------------
``tc_over_dt``      ``numerics.tc_over_dt``, steps per contact time
``contact_time``    ``contact.contact_time`` t_c, stiffer first, then softer
``precision``       ``numerics.precision`` f64, then f32 (run in a subprocess,
                    ``python -m bladeseg.studies.accuracy worker``, because one process
                    holds one precision)
``width``           ``domain.width_over_dL`` L_x / d_L, wide first
``normal_clamp``    ``contact.normal_clamp`` False (the study's model), True
``kinematic_mass``  ``contact.kinematic_mass`` "infinite" (the spec's default),
                    "sphere"

The reference sets *only the studied knobs* to their first values; every other
setting stays as in the base scene, so ``--knobs`` changes the reference. The
reference runs with ``--seeds`` seeds (``base seed + 0, 1, ...``, at least 2;
the seed draws the bed); every variant runs with the first seed.

Measured per run
----------------
* cost: wall time per pass (mean over the passes after the first when there
  are two or more, so that Taichi's one-off kernel compilation does not count;
  settling is not included), per simulated second, particle-steps per second
  (all particles, wall and blade included), particles and steps per pass;
* ``ycm_rise_per_pass``: the least-squares slope through the origin of
  ``Y_CM(N) - Y_0`` against ``N`` over the recorded passes; ``ycm_last``:
  ``Y_CM`` at the last pass;
* ``profile_rms``: RMS over the 4 mm slabs of ``c_L(y)`` at the last pass
  minus the reference seeds' mean profile at their last pass (slabs where
  either is undefined are skipped);
* ``packing_fraction`` and ``settled_depth``: the run's settled-bed report
  (:func:`bladeseg.analysis.measure_settled_bed` on the N = 0 state, outside
  the blade window); ``max_overlap_over_d_small``: the largest contact overlap
  over all records (N = 0 included) divided by ``d_S``;
* analytic (no reference needed): a head-on collision of two equal free
  spheres and of a free sphere onto a frozen wall sphere, without gravity or
  friction, with the run's contact model (t_c, epsilon, clamp, kinematic mass)
  at its ``tc_over_dt``, in the run's precision, as
  :func:`bladeseg.validate.impact`: relative errors of the restitution and
  of the contact duration against epsilon and t_c (bed-bed and bed-wall).

Errors and the noise floor
--------------------------
DEM is chaotic, so statistics are compared, never particle positions. For a
statistic ``x``, a variant's error is ``|x - mean_ref|`` (``profile_rms`` is
already a difference). The reference's seed-to-seed standard deviation ``s``
(ddof = 1; per slab for the profile) gives the noise floor
``s sqrt(1 + 1/n)`` for ``n`` reference seeds: the RMS difference expected
between one more seed of the reference itself and the reference mean. An
error at most twice the floor is reported as *within noise* (``~`` in the
markdown table). With two seeds ``s`` is itself uncertain by about 70 %, so
take "within noise" as a rough verdict; more ``--seeds`` sharpen it.
Reference seed rows report their own distance to the reference mean.

Outputs (``--out``, default ``outputs/accuracy``)
-------------------------------------------------
``runs/<label>/``   the run directory of every run (scene.toml, metrics.csv,
                    profiles.npz, ...); labels ``reference-seed<k>`` and
                    ``<knob>-<value>``
``accuracy.csv``    one row per run (:data:`CSV_COLUMNS`)
``accuracy.json``   the rows, the reference statistics (mean, std, floor),
                    the settings and the total wall time
``accuracy.md``     the markdown table (also printed)
``accuracy.png``    error against wall time per pass, log axes, one panel per
                    statistic, one marker per variant, the noise floor dashed

Settled beds come from the usual cache (``$BLADESEG_CACHE``). Every knob here
changes what shapes the bed (dt, the contact model, the precision, the
domain), and so does the seed: each run settles its own bed the first time
(its settling is part of what the knob changes: the packing), and a rerun of
the study, or a later study sharing a setting, reuses them.

Cost (2 CPU threads, measured on a shared machine)
--------------------------------------------------
``--quick`` (base ``tiny`` with :data:`QUICK_BASE_OVERRIDES`, 679 particles,
2 passes; knobs tc_over_dt 40/20/10, contact_time 2/4 ms, normal_clamp,
kinematic_mass, precision: 8 runs): 83 s in all, nothing cached. The test
runs tc_over_dt and normal_clamp (5 runs) in about 50 s.

The default (base ``demo``, 3 passes, every knob with the values in
:data:`KNOBS`: 10 runs): about 20 minutes when nothing is cached, estimated
from a measured reference run (demo at t_c = 1 ms, dt = t_c/50,
L_x = 6 d_L: 7851 particles, 28 500 steps per pass; settling 18 s, 37 s per
pass, 92 s for 2 passes with the analytic impacts) times the five runs at the
reference's dt (the f32 one was about 2x slower than f64 in the quick study),
plus the cheaper variants. It has not been timed end to end.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from bladeseg import config as S

__all__ = ["Knob", "KNOBS", "STATISTICS", "CSV_COLUMNS", "StudyResult", "accuracy_study",
           "measure_run", "impact_accuracy", "run_variant", "write_outputs", "plot_accuracy",
           "markdown_table", "main"]


@dataclass(frozen=True)
class Knob:
    """One accuracy knob: a scene key and its values (reference first), for
    the default mode and for ``--quick``."""
    name: str
    key: str
    values: tuple
    quick_values: tuple
    doc: str


KNOBS: dict[str, Knob] = {k.name: k for k in (
    Knob("tc_over_dt", "numerics.tc_over_dt", (50.0, 25.0, 10.0), (40.0, 20.0, 10.0),
         "time steps per contact time (dt = t_c / value)"),
    Knob("contact_time", "contact.contact_time", (1e-3, 2e-3, 4e-3), (2e-3, 4e-3),
         "contact time t_c [s]: stiffer (reference), then 2x, 4x softer"),
    Knob("precision", "numerics.precision", ("f64", "f32"), ("f64", "f32"),
         "floating-point precision (positions stay f64); f32 runs in a subprocess"),
    Knob("width", "domain.width_over_dL", (6.0, 3.0), (5.2, 2.6),
         "spanwise period L_x in units of d_L"),
    Knob("normal_clamp", "contact.normal_clamp", (False, True), (False, True),
         "clamp the normal force at zero"),
    Knob("kinematic_mass", "contact.kinematic_mass", ("infinite", "sphere"), ("infinite", "sphere"),
         "m_eff of wall/blade spheres"),
)}
QUICK_KNOBS = ("tc_over_dt", "contact_time", "normal_clamp", "kinematic_mass", "precision")
QUICK_BASE = "tiny"
QUICK_BASE_OVERRIDES = {"numerics.skin": 1.2e-3, "domain.width_over_dL": 2.6, "blade.speed": 0.1}
"""``--quick`` runs ``tiny`` with demo's 1.2 mm Verlet skin (and the narrowest
width that skin allows) and the study's blade speed 0.1 m/s. Neighbour
rebuilds cost about the same per simulated second whatever dt is (particles
the blade throws cross the skin in a fixed time); with tiny's 0.4 mm skin and
0.4 m/s blade they dominate, and the time per pass would hardly show what
the time step costs."""

# (name, label for table/plot, compared against the reference?)
STATISTICS: tuple[tuple[str, str], ...] = (
    ("ycm_rise_per_pass", "per-pass rise of Y_CM"),
    ("ycm_last", "Y_CM at the last pass"),
    ("profile_rms", "RMS of c_L(y) - reference mean"),
    ("packing_fraction", "settled packing fraction"),
    ("settled_depth", "settled depth [m]"),
    ("max_overlap_over_d_small", "max overlap / d_S"),
)
ANALYTIC = ("impact_restitution_error", "impact_duration_error",
            "wall_impact_restitution_error", "wall_impact_duration_error")
COST = ("wall_per_pass", "wall_per_simulated_second", "particle_steps_per_second", "n_particles",
        "steps_per_pass", "passes", "settle_wall_seconds", "settle_cached")
CSV_COLUMNS: tuple[str, ...] = (
    ("label", "role", "knob", "value", "seed") + COST + ("y0",)
    + tuple(n for n, _ in STATISTICS)
    + tuple(f"{n}_error" for n, _ in STATISTICS if n != "profile_rms")
    + tuple(f"{n}_within_noise" for n, _ in STATISTICS)
    + ANALYTIC + ("run_dir",))
WITHIN_NOISE_FACTOR = 2.0


# ---------------------------------------------------------------------- analytic
def _impact(model, dt, onto_wall: bool):
    """(duration / t_c, restitution) of :func:`bladeseg.validate.measure_impact`,
    run long enough for the softest contact (a wall sphere's own mass in m_eff
    lengthens it)."""
    from bladeseg.studies.validate import measure_impact
    return measure_impact(model, dt, onto_wall=onto_wall, periods=8.0)


_IMPACTS: dict = {}


def impact_accuracy(scene: S.Scene) -> dict:
    """Relative errors of restitution and contact duration against the
    scene's epsilon and t_c, for a bed-bed and a bed-wall impact with the
    scene's contact model and time step (in the running precision; memoised
    per process)."""
    from bladeseg import runtime
    from bladeseg.contact import ContactModel
    c = scene.contact
    key = (c.contact_time, c.restitution, c.normal_clamp, c.kinematic_mass, scene.dt,
           runtime.ensure_init().precision)
    if key in _IMPACTS:
        return dict(_IMPACTS[key])
    model = ContactModel(c.contact_time, c.restitution, 0.0, c.normal_clamp, c.kinematic_mass)
    out = {}
    for prefix, wall in (("impact", False), ("wall_impact", True)):
        duration, restitution = _impact(model, scene.dt, wall)
        out[f"{prefix}_duration_error"] = abs(duration - 1.0)
        out[f"{prefix}_restitution_error"] = abs(restitution / c.restitution - 1.0)
    _IMPACTS[key] = dict(out)
    return out


# ---------------------------------------------------------------------- one run
def _run_meta(run_dir: Path) -> dict:
    with np.load(run_dir / "checkpoint.npz", allow_pickle=False) as z:
        return json.loads(str(z["run_meta"]))


def measure_run(run_dir, scene: Optional[S.Scene] = None) -> dict:
    """The statistics of one finished run directory (see the module docstring),
    read from its metrics.csv, profiles.npz and checkpoint; ``profile`` (the
    last pass's c_L per slab, a list) is included for comparison."""
    from bladeseg.sim.run import read_metrics, read_profiles
    run_dir = Path(run_dir)
    scene = scene or S.Scene.from_toml(run_dir / "scene.toml")
    rows = read_metrics(run_dir)
    prof = read_profiles(run_dir)
    settle = _run_meta(run_dir).get("settle", {})
    N = np.array([r["pass"] for r in rows], dtype=float)
    Y = np.array([r["segregation_index"] for r in rows], dtype=float)
    wall = np.array([r["wall_seconds"] for r in rows], dtype=float)
    rate = np.array([r["particle_steps_per_second"] for r in rows], dtype=float)
    timed = N >= (2 if N.max() >= 2 else 1)
    after = N >= 1
    rise = float(np.sum(N[after] * (Y[after] - Y[0])) / np.sum(N[after] ** 2)) if after.any() else math.nan
    from bladeseg.sim.run import Run
    steps = Run.pass_steps(scene)
    wall_per_pass = float(np.mean(wall[timed])) if timed.any() else math.nan
    overlaps = np.array([r["max_overlap_over_d_small"] for r in rows], dtype=float)
    return {
        "wall_per_pass": wall_per_pass,
        "wall_per_simulated_second": wall_per_pass / scene.pass_time,
        "particle_steps_per_second": float(np.mean(rate[timed])) if timed.any() else math.nan,
        "n_particles": S.estimate_counts(scene).total,
        "steps_per_pass": steps,
        "passes": int(N.max()),
        "settle_wall_seconds": float(settle.get("wall_seconds", math.nan)),
        "settle_cached": bool(settle.get("cached", False)),
        "y0": float(Y[0]),
        "ycm_rise_per_pass": rise,
        "ycm_last": float(Y[-1]),
        "packing_fraction": float(settle.get("packing_fraction", math.nan)),
        "settled_depth": float(settle.get("measured_depth", math.nan)),
        "max_overlap_over_d_small": float(np.nanmax(overlaps)),
        "profile": [float(v) for v in prof["c_large"][-1]],
    }


def _scene_for(base: S.Scene, settings: dict, seed: int, label: str, passes: int, arch: str) -> S.Scene:
    over = dict(settings)
    over.update({"seed": int(seed), "name": f"{base.name}.{label}", "run.passes": int(passes),
                 "run.snapshot_every_passes": 0, "run.frames_every": None,
                 "run.checkpoint_every_passes": 0, "run.checkpoint_every_minutes": 0.0,
                 "numerics.arch": arch, "numerics.threads": None})
    return base.with_overrides(over)


def _run_here(scene: S.Scene, out: Path) -> dict:
    from bladeseg.sim.run import Run
    t0 = time.perf_counter()
    run = Run.create(scene, out, overwrite=True, progress=False, console=False, frames=False)
    try:
        run.make_movie = False
        run.run()
    finally:
        run.close()
    stats = measure_run(out, scene)
    stats.update(impact_accuracy(scene))
    stats["total_wall_seconds"] = time.perf_counter() - t0
    return stats


def run_variant(scene: S.Scene, out, threads: Optional[int] = None) -> dict:
    """Run ``scene`` into ``out`` and measure it: in this process when the
    running Taichi runtime has the scene's precision (started if none runs),
    else in a subprocess (``python -m bladeseg.studies.accuracy worker``) with the same
    arch and ``threads``, which prints the statistics as JSON."""
    from bladeseg import runtime
    out = Path(out)
    rt = runtime.current()
    if rt is None:
        runtime.init(arch=scene.numerics.arch, precision=scene.numerics.precision, threads=threads)
        rt = runtime.current()
    if rt.precision == scene.numerics.precision and rt.arch == scene.numerics.arch:
        return _run_here(scene, out)
    out.mkdir(parents=True, exist_ok=True)
    toml = out / "study-scene.toml"
    scene.to_toml(toml)
    cmd = [sys.executable, "-m", "bladeseg.studies.accuracy", "worker", str(toml), str(out)]
    threads = rt.threads if threads is None else threads
    if threads:
        cmd += ["--threads", str(threads)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ))
    if proc.returncode != 0:
        raise RuntimeError(f"study worker for {out} failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    return json.loads(lines[-1])


def _worker(argv: Sequence[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m bladeseg.studies.accuracy worker",
                                 description="run one study variant in this process, print its statistics as JSON")
    ap.add_argument("scene", help="scene TOML")
    ap.add_argument("out", help="run directory")
    ap.add_argument("--threads", type=int, default=None)
    a = ap.parse_args(argv)
    scene = S.Scene.from_toml(a.scene)
    from bladeseg import runtime
    runtime.init(arch=scene.numerics.arch, precision=scene.numerics.precision, threads=a.threads)
    stats = _run_here(scene, Path(a.out))
    sys.stdout.write(json.dumps(stats) + "\n")
    sys.stdout.flush()
    return 0


# ---------------------------------------------------------------------- the study
@dataclass
class StudyResult:
    rows: list            # one dict per run (CSV_COLUMNS and more), reference seeds first
    reference: dict       # per statistic: mean, std, floor; and the mean profile
    settings: dict
    out_dir: Path
    total_wall_seconds: float
    paths: dict


def _label_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _mean_profile(profiles):
    n = max(len(p) for p in profiles)
    a = np.full((len(profiles), n), np.nan)
    for i, p in enumerate(profiles):
        a[i, :len(p)] = p
    return a


def _profile_rms(p, ref_mean) -> float:
    n = min(len(p), len(ref_mean))
    d = np.asarray(p[:n], float) - np.asarray(ref_mean[:n], float)
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d * d))) if d.size else math.nan


def _finish_errors(rows: list) -> dict:
    """Reference statistics and each row's errors (in place)."""
    refs = [r for r in rows if r["role"] == "reference"]
    n = len(refs)
    prof = _mean_profile([r["profile"] for r in refs])
    with np.errstate(all="ignore"):
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            ref_profile = np.nanmean(prof, axis=0)
            var = np.nanvar(prof, axis=0, ddof=1) if n > 1 else np.full(prof.shape[1], np.nan)
    scale = math.sqrt(1.0 + 1.0 / n)
    good = np.isfinite(var)
    reference = {"seeds": n, "profile_mean": [None if not math.isfinite(v) else float(v) for v in ref_profile]}
    reference["profile_rms"] = {"mean": 0.0, "std": float(np.sqrt(np.mean(var[good]))) if good.any() else math.nan}
    reference["profile_rms"]["floor"] = reference["profile_rms"]["std"] * scale
    for name, _ in STATISTICS:
        if name == "profile_rms":
            continue
        vals = np.array([r[name] for r in refs], float)
        std = float(np.std(vals, ddof=1)) if n > 1 else math.nan
        reference[name] = {"mean": float(np.mean(vals)), "std": std, "floor": std * scale}
    for r in rows:
        r["profile_rms"] = _profile_rms(r["profile"], ref_profile)
        floor = reference["profile_rms"]["floor"]
        r["profile_rms_within_noise"] = bool(r["profile_rms"] <= WITHIN_NOISE_FACTOR * floor)
        for name, _ in STATISTICS:
            if name == "profile_rms":
                continue
            err = abs(r[name] - reference[name]["mean"])
            r[f"{name}_error"] = err
            r[f"{name}_within_noise"] = bool(err <= WITHIN_NOISE_FACTOR * reference[name]["floor"])
    return reference


def accuracy_study(base=None, knobs: Optional[Sequence[str]] = None, *, quick: bool = False,
                   values: Optional[dict] = None, passes: Optional[int] = None, seeds: int = 2,
                   out="outputs/accuracy", threads: Optional[int] = None, log=print,
                   write: bool = True) -> StudyResult:
    """Run the study and (``write``) write its outputs into ``out``.

    ``base``: a Scene or a preset name (default ``demo``; ``quick``: ``tiny``
    with :data:`QUICK_BASE_OVERRIDES`); ``knobs``: names in :data:`KNOBS`
    (default: all; ``quick``: :data:`QUICK_KNOBS`); ``values``: knob name ->
    list of values replacing the defaults (the first is the reference's);
    ``quick`` uses each knob's ``quick_values`` and 2 passes; ``passes``
    (default 3, quick 2); ``seeds``: reference seeds (>= 2); ``threads``: CPU
    threads of a runtime started here and of f32 subprocesses (default: those
    of the running runtime)."""
    from bladeseg import runtime
    t_start = time.perf_counter()
    if seeds < 2:
        raise ValueError("the reference needs at least 2 seeds for its noise floor")
    if base is None:
        base = QUICK_BASE if quick else "demo"
    base_scene = S.preset(base) if isinstance(base, str) else base
    if quick and isinstance(base, str) and base == QUICK_BASE:
        base_scene = base_scene.with_overrides(QUICK_BASE_OVERRIDES)
    names = list(knobs) if knobs else list(QUICK_KNOBS if quick else KNOBS)
    for k in names:
        if k not in KNOBS:
            raise ValueError(f"unknown knob {k!r}; choose from {', '.join(KNOBS)}")
    values = dict(values or {})
    for k in values:
        if k not in KNOBS:
            raise ValueError(f"unknown knob {k!r} in values; choose from {', '.join(KNOBS)}")
    chosen = {k: tuple(values.get(k) or (KNOBS[k].quick_values if quick else KNOBS[k].values)) for k in names}
    for k, v in chosen.items():
        if len(v) < 2:
            raise ValueError(f"knob {k} needs a reference value and at least one variant, got {list(v)}")
    passes = int(passes if passes is not None else (2 if quick else 3))
    if passes < 1:
        raise ValueError("passes must be >= 1")
    rt = runtime.current() or runtime.init(arch=base_scene.numerics.arch, precision="f64", threads=threads)
    ref_settings = {KNOBS[k].key: v[0] for k, v in chosen.items()}
    if "numerics.precision" not in ref_settings:
        ref_settings["numerics.precision"] = rt.precision
    out = Path(out)
    runs_dir = out / "runs"
    plan = []
    for i in range(seeds):
        plan.append(dict(label=f"reference-seed{i}", role="reference", knob="", value="",
                         seed=base_scene.seed + i, settings=ref_settings))
    for k, vals in chosen.items():
        for v in vals[1:]:
            s = dict(ref_settings)
            s[KNOBS[k].key] = v
            plan.append(dict(label=f"{k}-{_label_value(v)}", role="variant", knob=k, value=_label_value(v),
                             seed=base_scene.seed, settings=s))
    rows = []
    for i, item in enumerate(plan):
        scene = _scene_for(base_scene, item["settings"], item["seed"], item["label"], passes, rt.arch)
        if log:
            log(f"[{i + 1}/{len(plan)}] {item['label']}: {S.estimate_counts(scene).total} particles, "
                f"{passes} passes of {scene.pass_time:.3g} s, dt = {scene.dt:.3g} s")
        stats = run_variant(scene, runs_dir / item["label"], threads=threads)
        row = {k: item[k] for k in ("label", "role", "knob", "value", "seed")}
        row.update(stats)
        row["run_dir"] = str(runs_dir / item["label"])
        rows.append(row)
        if log:
            log(f"    {row['wall_per_pass']:.3g} s/pass, Y_CM rise {row['ycm_rise_per_pass']:+.4f}/pass, "
                f"phi {row['packing_fraction']:.4f} ({stats.get('total_wall_seconds', math.nan):.1f} s)")
    reference = _finish_errors(rows)
    settings = {"base": base_scene.name, "quick": quick, "passes": passes, "seeds": seeds,
                "knobs": {k: list(v) for k, v in chosen.items()},
                "reference_settings": ref_settings, "arch": rt.arch, "threads": rt.threads,
                "within_noise_factor": WITHIN_NOISE_FACTOR}
    result = StudyResult(rows, reference, settings, out, time.perf_counter() - t_start, {})
    if write:
        result.paths = write_outputs(result)
    if log:
        log(markdown_table(result))
        if result.paths:
            log("wrote " + ", ".join(str(p) for p in result.paths.values()))
        log(f"total wall time {result.total_wall_seconds:.1f} s")
    return result


# ---------------------------------------------------------------------- outputs
def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return _clean(v.item())
    if isinstance(v, Path):
        return str(v)
    return v


def _fmt(v, digits=4):
    if isinstance(v, bool):
        return "yes" if v else "no"
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def markdown_table(result: StudyResult) -> str:
    """The study as a markdown table: cost, statistics and their errors
    (``~``: within noise), analytic errors; then the reference's spread."""
    ref = result.reference
    head = ["run", "s/pass", "s/sim-s", "Mpart-steps/s", "rise/pass", "err", "Y_CM last", "err",
            "c_L(y) RMS", "phi", "err", "depth mm", "err mm", "max ov/d_S", "err", "e err", "t_c err",
            "wall e err", "wall t_c err"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def err(r, name, scale=1.0):
        v = r.get(f"{name}_error" if name != "profile_rms" else name)
        mark = "~" if r.get(f"{name}_within_noise") else ""
        return _fmt(v * scale if v is not None else v, 2) + mark

    for r in result.rows:
        cells = [r["label"], _fmt(r["wall_per_pass"], 3), _fmt(r["wall_per_simulated_second"], 3),
                 _fmt(r["particle_steps_per_second"] / 1e6, 3),
                 _fmt(r["ycm_rise_per_pass"]), err(r, "ycm_rise_per_pass"),
                 _fmt(r["ycm_last"]), err(r, "ycm_last"), err(r, "profile_rms"),
                 _fmt(r["packing_fraction"]), err(r, "packing_fraction"),
                 _fmt(r["settled_depth"] * 1e3), err(r, "settled_depth", 1e3),
                 _fmt(r["max_overlap_over_d_small"], 3), err(r, "max_overlap_over_d_small"),
                 _fmt(r["impact_restitution_error"], 2), _fmt(r["impact_duration_error"], 2),
                 _fmt(r["wall_impact_restitution_error"], 2), _fmt(r["wall_impact_duration_error"], 2)]
        lines.append("| " + " | ".join(cells) + " |")
    floor = ["noise floor", "", "", "", "", _fmt(ref["ycm_rise_per_pass"]["floor"], 2), "",
             _fmt(ref["ycm_last"]["floor"], 2), _fmt(ref["profile_rms"]["floor"], 2), "",
             _fmt(ref["packing_fraction"]["floor"], 2), "", _fmt(ref["settled_depth"]["floor"] * 1e3, 2), "",
             _fmt(ref["max_overlap_over_d_small"]["floor"], 2), "", "", "", ""]
    lines.append("| " + " | ".join(floor) + " |")
    s = result.settings
    knobs = "; ".join(f"{k} = {', '.join(_label_value(x) for x in v)}" for k, v in s["knobs"].items())
    lines += ["", f"Base scene {s['base']}, {s['passes']} passes, reference with {s['seeds']} seeds; "
              f"knobs (reference first): {knobs}.",
              f"err = |value - reference mean|; ~ = within {WITHIN_NOISE_FACTOR:g}x the noise floor "
              f"(reference seed spread x sqrt(1 + 1/seeds)). e err, t_c err: analytic relative errors "
              f"of restitution and contact duration (bed-bed; wall: bed onto a wall sphere). "
              f"Wall time per pass excludes settling and, with 2+ passes, the first pass."]
    return "\n".join(lines)


def write_outputs(result: StudyResult) -> dict:
    """accuracy.csv, accuracy.json, accuracy.md, accuracy.png in ``result.out_dir``."""
    out = Path(result.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"csv": out / "accuracy.csv", "json": out / "accuracy.json", "md": out / "accuracy.md",
             "png": out / "accuracy.png"}
    with open(paths["csv"], "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for r in result.rows:
            w.writerow(["" if r.get(c) is None or (isinstance(r.get(c), float) and not math.isfinite(r[c]))
                        else r.get(c) for c in CSV_COLUMNS])
    doc = {"settings": result.settings, "reference": result.reference, "rows": result.rows,
           "total_wall_seconds": result.total_wall_seconds, "columns": list(CSV_COLUMNS)}
    paths["json"].write_text(json.dumps(_clean(doc), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    paths["md"].write_text(markdown_table(result) + "\n", encoding="utf-8")
    plot_accuracy(result, paths["png"])
    return paths


def plot_accuracy(result: StudyResult, path) -> Path:
    """Error against wall time per pass, log axes: one panel per statistic
    (noise floor dashed, reference seeds in black) and one of the analytic
    errors; one marker per variant, coloured by knob."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter
    rows, ref = result.rows, result.reference
    knobs = list(result.settings["knobs"])
    colour = {k: f"C{i}" for i, k in enumerate(knobs)}
    panels = list(STATISTICS) + [("analytic", "analytic impacts, worse of bed-bed and bed-wall:\n"
                                             "restitution (o), contact duration (x)")]
    ncol = 4
    nrow = math.ceil(len(panels) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.6 * nrow), dpi=110, squeeze=False)
    errs = [r.get(f"{n}_error" if n != "profile_rms" else n) for r in rows for n, _ in STATISTICS]
    errs += [r[a] for r in rows for a in ANALYTIC]
    positive = [e for e in errs if e is not None and math.isfinite(e) and e > 0]
    tiny = min(positive) / 10 if positive else 1e-12

    def y(v):
        return max(v, tiny) if v is not None and math.isfinite(v) else math.nan

    for ax, (name, title) in zip(axes.flat, panels):
        for r in rows:
            x = r["wall_per_pass"]
            if name == "analytic":
                c = "k" if r["role"] == "reference" else colour[r["knob"]]
                e = max(r["impact_restitution_error"], r["wall_impact_restitution_error"])
                d = max(r["impact_duration_error"], r["wall_impact_duration_error"])
                ax.plot([x], [y(e)], "o", color=c, ms=6, mfc="none")
                ax.plot([x], [y(d)], "x", color=c, ms=6)
                continue
            v = r[name] if name == "profile_rms" else r[f"{name}_error"]
            if r["role"] == "reference":
                ax.plot([x], [y(v)], "s", color="k", ms=5)
            else:
                ax.plot([x], [y(v)], "o", color=colour[r["knob"]], ms=7)
                ax.annotate(f"{r['value']}", (x, y(v)), textcoords="offset points", xytext=(4, 3), fontsize=7)
        if name != "analytic":
            floor = ref[name]["floor"]
            if math.isfinite(floor) and floor > 0:
                ax.axhline(floor, ls="--", color="0.4", lw=1)
                ax.axhline(WITHIN_NOISE_FACTOR * floor, ls=":", color="0.6", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("wall time per pass [s]", fontsize=8)
        ax.set_ylabel("|difference|" if name != "analytic" else "relative error", fontsize=8)
        ax.grid(alpha=0.3, which="both")
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    handles = [plt.Line2D([], [], marker="s", color="k", ls="", label="reference seeds")]
    handles += [plt.Line2D([], [], marker="o", color=colour[k], ls="", label=k) for k in knobs]
    handles += [plt.Line2D([], [], ls="--", color="0.4", label="noise floor (seed spread)"),
                plt.Line2D([], [], ls=":", color="0.6", label=f"{WITHIN_NOISE_FACTOR:g}x noise floor")]
    fig.legend(handles=handles, loc="lower right", fontsize=8, frameon=False)
    fig.suptitle(f"accuracy vs cost: base {result.settings['base']}, {result.settings['passes']} passes "
                 f"(values at the floor of the axis are exact zeros)", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------- command line
def _parse_value(text: str):
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return float(text)
    except ValueError:
        return text.strip()


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="bladeseg study accuracy",
        description="What accuracy costs in time: vary one knob at a time away from a reference (the "
                    "most accurate setting), run each variant, and report accuracy against the reference "
                    "(seed-to-seed spread as the noise floor) and against analytic impacts versus wall "
                    "time, as a table (printed; CSV, JSON, markdown) and a plot (PNG).",
        epilog="Knobs (reference first; --quick values in brackets): "
               + "; ".join(f"{k.name} ({k.key}): {', '.join(_label_value(v) for v in k.values)} "
                           f"[{', '.join(_label_value(v) for v in k.quick_values)}]" for k in KNOBS.values())
               + ". Expected wall time on 2 CPU threads, nothing cached: --quick about 1.5 minutes; "
                 "the default (demo, all knobs, 3 passes) about 20 minutes.")
    ap.add_argument("--quick", action="store_true",
                    help="base scene tiny, 2 passes, quick knob values (seconds per run)")
    ap.add_argument("--base", default=None,
                    help="base preset (default demo; --quick: tiny with a 1.2 mm skin and L_x = 2.6 d_L)")
    ap.add_argument("--out", default="outputs/accuracy", help="output directory (default outputs/accuracy)")
    ap.add_argument("--knobs", default=None,
                    help=f"comma-separated subset of {','.join(KNOBS)} (default: all; --quick: "
                         f"{','.join(QUICK_KNOBS)})")
    ap.add_argument("--values", action="append", default=[], metavar="KNOB=V1,V2,...",
                    help="replace a knob's values (first: the reference's); repeatable")
    ap.add_argument("--passes", type=int, default=None, help="passes per run (default 3; --quick 2)")
    ap.add_argument("--seeds", type=int, default=2, help="reference seeds, >= 2 (default 2)")
    ap.add_argument("--threads", type=int, default=None, help="CPU threads (default: Taichi's)")
    ap.add_argument("--arch", default="cpu", help="Taichi backend (default cpu)")
    return ap


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``bladeseg study accuracy [options]`` (a leading ``accuracy`` is
    optional); ``worker SCENE.toml OUT [--threads N]`` runs one variant and
    prints its statistics as JSON (used for other precisions)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "worker":
        return _worker(argv[1:])
    if argv and argv[0] == "accuracy":
        argv = argv[1:]
    a = build_parser().parse_args(argv)
    values = {}
    for item in a.values:
        if "=" not in item:
            raise SystemExit(f"--values expects KNOB=V1,V2,..., got {item!r}")
        k, v = item.split("=", 1)
        values[k.strip()] = [_parse_value(x) for x in v.split(",") if x.strip()]
    knobs = [k.strip() for k in a.knobs.split(",") if k.strip()] if a.knobs else None
    from bladeseg import runtime
    if runtime.current() is None:
        runtime.init(arch=a.arch, precision="f64", threads=a.threads)
    try:
        accuracy_study(a.base, knobs, quick=a.quick, values=values,
                       passes=a.passes, seeds=a.seeds, out=a.out, threads=a.threads)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

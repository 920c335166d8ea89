"""What accuracy costs in time (spec section 4): ``bladeseg study accuracy``.

The study in modules: :mod:`~bladeseg.studies.knobs` (the plan),
:mod:`~bladeseg.studies.variant` (one run and its measurements),
:mod:`~bladeseg.studies.comparison` (errors against the reference, noise floor),
:mod:`~bladeseg.studies.report` and :mod:`~bladeseg.studies.plot` (the outputs);
this module runs them in order (:func:`accuracy_study`).

For one base scene, one knob at a time is moved away from a *reference* (every
studied knob at its most accurate value, the first of its list); every variant
is a real run (:meth:`bladeseg.sim.run.Run.create` then ``run()``) in its own
directory, and each is reported as accuracy against the reference and against
analytic results versus wall time::

    bladeseg study accuracy --quick                       # tiny scene, seconds
    bladeseg study accuracy --knobs tc_over_dt,precision  # demo scene, minutes
    bladeseg study accuracy --values tc_over_dt=100,50,25 --passes 5 --seeds 3

Knobs (:data:`~bladeseg.studies.knobs.KNOBS`; the first value of each list is the reference's)
----------------------------------------------------------------------
``tc_over_dt``      ``numerics.tc_over_dt``, steps per contact time
``contact_time``    ``contact.contact_time`` t_c, stiffer first, then softer
``precision``       ``numerics.precision`` f64, then f32 (run in a worker process,
                    ``python -m bladeseg.studies.variant worker``, because one
                    process holds one precision)
``width``           ``domain.width_over_dL`` L_x / d_L, wide first
``normal_clamp``    ``contact.normal_clamp`` False (the study's model), True
``kinematic_mass``  ``contact.kinematic_mass`` "infinite" (the spec's default),
                    "sphere"
``sleep``           ``effects.sleep`` off, then on (``[sleep]`` defaults);
                    ``on+speed3e-3+force_change0.2`` sets thresholds too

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
  :func:`bladeseg.studies.validate.impact`: relative errors of the restitution and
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
``accuracy.csv``    one row per run (:data:`~bladeseg.studies.comparison.CSV_COLUMNS`)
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
``--quick`` (base ``tiny`` with :data:`~bladeseg.studies.knobs.QUICK_BASE_OVERRIDES`, 679 particles,
2 passes; knobs tc_over_dt 40/20/10, contact_time 2/4 ms, normal_clamp,
kinematic_mass, precision: 8 runs): 83 s in all, nothing cached. The test
runs tc_over_dt and normal_clamp (5 runs) in about 50 s.

The default (base ``demo``, 3 passes, every knob with the values in
:data:`~bladeseg.studies.knobs.KNOBS`: 10 runs): about 20 minutes when nothing is cached, estimated
from a measured reference run (demo at t_c = 1 ms, dt = t_c/50,
L_x = 6 d_L: 7851 particles, 28 500 steps per pass; settling 18 s, 37 s per
pass, 92 s for 2 passes with the analytic impacts) times the five runs at the
reference's dt (the f32 one was about 2x slower than f64 in the quick study),
plus the cheaper variants. It has not been timed end to end.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Optional, Sequence

from bladeseg import config as S
from bladeseg.studies.comparison import (ANALYTIC, COST, CSV_COLUMNS, STATISTICS, WITHIN_NOISE_FACTOR,
                                         compare_to_reference)
from bladeseg.studies.knobs import (KNOBS, QUICK_BASE, QUICK_BASE_OVERRIDES, QUICK_KNOBS, Knob, choose_values,
                                    plan_runs, reference_settings, scene_for)
from bladeseg.studies.plot import plot_accuracy
from bladeseg.studies.report import StudyResult, markdown_table, write_outputs
from bladeseg.studies.variant import impact_accuracy, measure_run, run_state, run_variant

__all__ = ["Knob", "KNOBS", "QUICK_KNOBS", "QUICK_BASE", "QUICK_BASE_OVERRIDES", "STATISTICS", "ANALYTIC", "COST",
           "CSV_COLUMNS", "WITHIN_NOISE_FACTOR", "StudyResult", "accuracy_study", "measure_run", "impact_accuracy",
           "run_variant", "scene_for", "write_outputs", "plot_accuracy", "markdown_table"]


def accuracy_study(base=None, knobs: Optional[Sequence[str]] = None, *, quick: bool = False,
                   values: Optional[dict] = None, passes: Optional[int] = None, seeds: int = 2,
                   out="outputs/accuracy", threads: Optional[int] = None, log=print,
                   write: bool = True, only: Optional[Sequence[str]] = None,
                   executor=None) -> StudyResult:
    """Run the study and (``write``) write its outputs into ``out``.

    ``base``: a Scene or a preset name (default ``demo``; ``quick``: ``tiny``
    with :data:`QUICK_BASE_OVERRIDES`); ``knobs``: names in :data:`KNOBS`
    (default: all; ``quick``: :data:`QUICK_KNOBS`); ``values``: knob name ->
    list of values replacing the defaults (the first is the reference's);
    ``quick`` uses each knob's ``quick_values`` and 2 passes; ``passes``
    (default 3, quick 2); ``seeds``: reference seeds (>= 2); ``threads``: CPU
    threads of a runtime started here and of f32 subprocesses (default: those
    of the running runtime).

    Resumable: running the same study again measures the variants already
    finished in ``out/runs`` as they are and continues interrupted ones from
    their checkpoints (:func:`bladeseg.studies.variant.run_state`). ``only``:
    run just these labels (``reference-seed0``, ``tc_over_dt-25``, ...; the
    planned labels are printed first), e.g. one share of the study per
    machine; the comparison and the files are written once every planned
    run is finished (a later run without ``only`` measures them all).
    Before anything runs, the estimated cost of what is left is printed.
    ``executor``: a sweep executor (:mod:`bladeseg.sweep.executors`, e.g.
    ``LocalExecutor(workers=2)``, or the Dask one) runs the runs left, each
    as its own ``bladeseg run`` process, before they are measured here;
    without one they run one after another in this process."""
    from bladeseg import runtime
    t_start = time.perf_counter()
    if seeds < 2:
        raise ValueError("the reference needs at least 2 seeds for its noise floor")
    if base is None:
        base = QUICK_BASE if quick else "demo"
    base_scene = S.preset(base) if isinstance(base, str) else base
    if quick and isinstance(base, str) and base == QUICK_BASE:
        base_scene = base_scene.with_overrides(QUICK_BASE_OVERRIDES)
    chosen = choose_values(knobs, values, quick)
    passes = int(passes if passes is not None else (2 if quick else 3))
    if passes < 1:
        raise ValueError("passes must be >= 1")
    rt = runtime.current() or runtime.init(arch=base_scene.numerics.arch, precision="f64", threads=threads)
    ref_settings = reference_settings(chosen)
    if "numerics.precision" not in ref_settings:
        ref_settings["numerics.precision"] = rt.precision
    out = Path(out)
    runs_dir = out / "runs"
    plan = plan_runs(chosen, ref_settings, base_scene.seed, seeds)
    scenes = [scene_for(base_scene, item["settings"], item["seed"], item["label"], passes, rt.arch)
              for item in plan]
    labels = [item["label"] for item in plan]
    unknown = sorted(set(only or ()) - set(labels))
    if unknown:
        raise ValueError(f"--only: no planned run is labelled {', '.join(unknown)}; the plan: {', '.join(labels)}")
    chosen_runs = [i for i, label in enumerate(labels) if only is None or label in only]
    states = {i: run_state(scenes[i], runs_dir / labels[i]) for i in chosen_runs}
    if log:
        log(estimate_line([scenes[i] for i in chosen_runs if states[i] != "done"], passes,
                          sum(states[i] == "done" for i in chosen_runs)))
    if executor is not None:
        todo = [i for i in chosen_runs if states[i] != "done"]
        run_elsewhere(executor, [scenes[i] for i in todo], [labels[i] for i in todo], out, passes, log)
    rows = []
    for i, item in enumerate(plan):
        scene = scenes[i]
        if i not in chosen_runs:
            if run_state(scene, runs_dir / item["label"]) != "done":
                continue  # another share's: measured by the run that finds it finished
        if log:
            note = {"done": " (finished: measured as it is)", "interrupted": " (continues from its checkpoint)"}
            log(f"[{i + 1}/{len(plan)}] {item['label']}: {S.estimate_counts(scene).total} particles, "
                f"{passes} passes of {scene.pass_time:.3g} s, dt = {scene.dt:.3g} s"
                f"{note.get(states.get(i, 'done'), '')}")
        stats = run_variant(scene, runs_dir / item["label"], threads=threads)
        row = {k: item[k] for k in ("label", "role", "knob", "value", "seed")}
        row.update(stats)
        row["run_dir"] = str(runs_dir / item["label"])
        rows.append(row)
        if log:
            log(f"    {row['wall_per_pass']:.3g} s/pass, Y_CM rise {row['ycm_rise_per_pass']:+.4f}/pass, "
                f"phi {row['packing_fraction']:.4f} ({stats.get('total_wall_seconds', math.nan):.1f} s)")
    if len(rows) < len(plan):
        if log:
            log(f"{len(rows)} of {len(plan)} planned runs are finished; the comparison and its files come once "
                f"all are (run the same command without --only)")
        return StudyResult(rows, {}, {"base": base_scene.name, "passes": passes, "partial": True}, out,
                           time.perf_counter() - t_start, {})
    reference = compare_to_reference(rows)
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


def estimate_line(scenes, passes: int, finished: int) -> str:
    """The study's cost before it starts: particle-steps of the runs left
    (settling counted as the blade-start time's steps) and the wall time at
    the rate measured on 2 CPU cores (:func:`bladeseg.config.resources.estimated_rate`)."""
    from bladeseg.build import estimate_counts
    from bladeseg.config.resources import duration, estimated_rate
    steps = seconds = 0.0
    for sc in scenes:
        n = estimate_counts(sc).total
        prep = sc.preparation
        settle = prep.blade_start_time if prep.start == "time" else prep.max_settle_time
        cost = n * (passes * sc.steps_per_pass + settle / sc.dt)
        steps += cost
        seconds += cost / estimated_rate(n)
    done = f"; {finished} finished already" if finished else ""
    return (f"{len(scenes)} runs to do{done}: {steps:.3g} particle-steps, about {duration(seconds)} at the rate "
            f"measured on 2 CPU cores (settling at most its full time; a cached bed skips it)")


def run_elsewhere(executor, scenes, labels, out: Path, passes: int, log=print) -> None:
    """Run ``scenes`` into ``out/runs/<label>`` through a sweep executor, each
    as a ``bladeseg run`` (or ``resume``) process of its own; the scenes are
    written to ``out/scenes/``. A run that fails is reported here and run again
    in this process by the measuring loop (which then says why, if it fails again)."""
    if not scenes:
        return
    scene_dir = out / "scenes"
    scene_dir.mkdir(parents=True, exist_ok=True)
    specs = []
    for sc, label in zip(scenes, labels):
        sc.to_toml(scene_dir / f"{label}.toml")
        specs.append({"id": label, "sweep_dir": str(out), "dir": f"runs/{label}", "scene": f"scenes/{label}.toml",
                      "passes": passes, "precision": sc.numerics.precision, "arch": sc.numerics.arch})
    if log:
        log(f"{len(specs)} runs on {executor.describe()}")

    def started(spec):
        if log:
            log(f"    started {spec['id']}")

    def finished(result):
        if log:
            what = result["state"] if result["state"] == "done" else f"{result['state']}: {result.get('error', '')}"
            log(f"    {result['id']}: {what} ({result.get('wall_seconds', 0.0):.1f} s)")

    executor.run(specs, started, finished)

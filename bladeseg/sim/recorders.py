"""Flow recorders: writers that measure the flow around the blade during a
run (spec section 3) into ``flow/`` (the in-pass base, the velocity field and
the mean speed here; trajectories and displacement in
:mod:`~bladeseg.sim.recorders_tracers`; bump and layer in
:mod:`~bladeseg.sim.recorders_series`) (formats: :mod:`bladeseg.io.flow`; the
computations: :mod:`bladeseg.analysis.flow` and :mod:`bladeseg.analysis.surface`).

==================  ==============================================  ====================================
writer (``name``)   output                                          fires
==================  ==============================================  ====================================
``velocity_field``  ``flow/velocity_field.npz``                     every ``record.sample_interval``
                                                                    through ``record.velocity_field_passes``
``mean_speed``      ``flow/mean_speed.csv``                         every ``record.sample_interval``, all
                                                                    passes (``record.mean_speed``)
``trajectories``    ``flow/trajectories_passNNNN.npz``              every ``record.trajectory_interval``
                                                                    through ``record.trajectory_passes``
``displacement``    ``flow/displacement.csv``                       pass starts and ends
                                                                    (``record.displacement``)
``bump``            ``flow/bump.npz``, ``flow/bump.csv``            every record (``record.bump``)
``layer``           ``flow/layer.npz``, ``flow/layer.csv``          ``record.layer_passes``
==================  ==============================================  ====================================

Recorders that sample within a pass take their first sample at the pass
start (the previous pass's record), then every ``k`` steps from the pass
start (:class:`PassSampling`, a schedule computed from the step number, so
it needs no saved state), and the last at the pass end (except the time
averages, :attr:`PassRecorder.sample_at_end`). What they have
accumulated so far is in :meth:`state`, so a checkpoint taken mid-pass (every
``run.checkpoint_every_minutes``) resumes them bit for bit; they are attached
before the checkpoint writer so a checkpoint at a sampling step already holds
that sample. :meth:`rollback` rewrites their files as they were at the
checkpoint.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from bladeseg import analysis as A
from bladeseg.io import flow as F
from bladeseg.sim.measure import blade_z_of, observed
from bladeseg.sim.triggers import Trigger
from bladeseg.sim.writer import Writer

__all__ = ["PassSampling", "SampleCache", "PassRecorder", "CsvRows", "flow_scalars", "interval_steps",
           "VelocityFieldRecorder", "MeanSpeedRecorder", "MEAN_SPEED_WINDOW_DEPTHS"]

MEAN_SPEED_WINDOW_DEPTHS = 3.1
"""Streamwise window of the mean speed, in units of h, centred on the blade (spec section 3)."""
WINDOW_SECONDS = 0.1
"""Time windows of the blade-frame velocity field [s] (spec section 3)."""


def flow_scalars(scene) -> dict:
    """The scalars every flow ``.npz`` holds (:data:`bladeseg.io.flow.SCALARS`)."""
    return {"h_b": scene.h_b, "v_b": scene.blade.speed, "h": scene.h, "L_z": scene.L_z,
            "d_S": scene.bed.d_small, "d_mean": scene.d_mean}


def interval_steps(seconds: float, dt: float) -> int:
    return max(1, int(round(seconds / dt)))


class PassSampling(Trigger):
    """Fires at the records that start or end a chosen pass, and at the steps
    ``pass_start + j * every_steps`` (``j >= 1``) strictly inside a chosen
    pass. ``passes``: the chosen passes (None: every pass from 1 on). The
    run's blade start and steps per pass come from :meth:`configure`
    (the recorder calls it when attached)."""

    def __init__(self, passes: Optional[Sequence[int]], every_steps: Optional[int]):
        self.passes = None if passes is None else frozenset(int(p) for p in passes)
        self.every = None if every_steps is None else max(1, int(every_steps))
        self.start, self.steps_per_pass = None, None

    def configure(self, blade_start_step: int, steps_per_pass: int):
        self.start, self.steps_per_pass = int(blade_start_step), int(steps_per_pass)

    def chosen(self, n: int) -> bool:
        return n >= 1 and (self.passes is None or n in self.passes)

    def _where(self, step):
        k = step - self.start
        return k // self.steps_per_pass + 1, k % self.steps_per_pass

    def __call__(self, moment):
        if moment.kind == "pass":
            return self.chosen(moment.pass_number) or self.chosen(moment.pass_number + 1)
        if moment.kind != "step" or self.every is None or self.start is None or moment.step <= self.start:
            return False
        n, offset = self._where(moment.step)
        return self.chosen(n) and offset > 0 and offset % self.every == 0

    def next_step(self, moment):
        if self.every is None or self.start is None or self.every >= self.steps_per_pass:
            return None
        n, offset = self._where(max(moment.step, self.start))
        if moment.step < self.start:
            n, offset = 1, -1
        if self.chosen(n):
            nxt = (offset // self.every + 1) * self.every
            if nxt < self.steps_per_pass:
                return self.start + (n - 1) * self.steps_per_pass + nxt
        later = [p for p in self.passes if p > n] if self.passes is not None else [n + 1]
        if not later:
            return None
        return self.start + (min(later) - 1) * self.steps_per_pass + self.every

    def __repr__(self):
        which = "all" if self.passes is None else sorted(self.passes)
        return f"PassSampling({which}, every {self.every} steps)"


class SampleCache:
    """One copy of the engine's particles per step, as measurements see them
    (:func:`bladeseg.sim.measure.observed`), shared by the recorders."""

    def __init__(self, scene):
        self.scene = scene
        self.step, self.particles = None, None

    def get(self, run, moment, record):
        if record is not None:
            if self.step != ("record", moment.step):
                self.step, self.particles = ("record", moment.step), observed(self.scene, record.particles)
            return self.particles
        if self.step != moment.step:
            self.step, self.particles = moment.step, observed(self.scene, run.engine.particles())
        return self.particles


class PassRecorder(Writer):
    """A recorder sampling within chosen passes: :meth:`begin` at the pass
    start, :meth:`sample` at each sampling step (and at the start and end),
    :meth:`end` at the pass end."""
    sample_at_end = True
    """Sample the pass-end state too (trajectories and displacement need it).
    Time averages do not: the pass-end state is the next pass's first sample,
    so the mean speed would count it twice, and the velocity field's 0.1 s
    windows would gain a one-sample window at the end of every pass."""
    needs_particles = True
    """Hand :meth:`begin` and :meth:`sample` the particles and the blade's
    position (a host copy of the engine); a recorder that reads the engine
    itself sets False and gets None for both."""

    def __init__(self, scene, passes, every_steps, cache: Optional[SampleCache] = None):
        super().__init__(PassSampling(passes, every_steps))
        self.scene = scene
        self.cache = cache or SampleCache(scene)
        self.current: Optional[int] = None  # the pass being sampled

    def attach(self, run):
        self.trigger.configure(run.blade_start_step, run.steps_per_pass)

    def pass_start_step(self, run, n):
        return run.blade_start_step + (n - 1) * run.steps_per_pass

    def write(self, run, moment, record):
        p, blade_z = None, None
        if self.needs_particles:
            p = self.cache.get(run, moment, record)
            blade_z = blade_z_of(p, self.scene.L_z)
        if moment.kind == "pass":
            n = moment.pass_number
            if self.current == n and self.trigger.chosen(n):
                if self.sample_at_end:
                    self.sample(run, moment, p, blade_z)
                self.end(run, n)
                self.current = None
            if self.trigger.chosen(n + 1):
                self.current = n + 1
                self.begin(run, n + 1, p, blade_z)
                self.sample(run, moment, p, blade_z)
        elif self.current is not None:
            self.sample(run, moment, p, blade_z)

    def begin(self, run, n, particles, blade_z):
        """A chosen pass starts (``particles`` at its start)."""

    def sample(self, run, moment, particles, blade_z):  # pragma: no cover - abstract
        raise NotImplementedError

    def end(self, run, n):  # pragma: no cover - abstract
        raise NotImplementedError


class VelocityFieldRecorder(PassRecorder):
    """Blade-frame mean velocity field (:class:`bladeseg.analysis.BladeFrameVelocityField`):
    cells ``d_S x d_S`` in (z relative to the blade, height above the wall
    top up to ``2 h``), 0.1 s windows from each pass start (samples from the
    pass start to the last sampling step before its end), windows averaged
    over all the chosen passes recorded so far; ``flow/velocity_field.npz``
    is rewritten at the end of each chosen pass."""
    name = "velocity_field"
    sample_at_end = False

    def __init__(self, scene, passes, sample_interval=None, cache=None):
        interval = scene.record.sample_interval if sample_interval is None else sample_interval
        super().__init__(scene, passes, interval_steps(interval, scene.dt), cache)
        y_max = min(scene.ly - scene.wall_top, 2.0 * scene.h)
        self.field = A.BladeFrameVelocityField(scene.L_z, y_max, cell=scene.bed.d_small, window=WINDOW_SECONDS,
                                               y_wall_top=scene.wall_top)
        self.passes_done: list[int] = []

    def sample(self, run, moment, p, blade_z):
        self.field.add(p.position, p.velocity, p.kind, blade_z, run.engine.time)

    def end(self, run, n):
        self.field.end_segment()
        self.passes_done.append(n)
        self.save(run.out_dir)

    def arrays(self) -> dict:
        r = self.field.result()
        z = 0.5 * (r.z_edges[:-1] + r.z_edges[1:])
        y = 0.5 * (r.y_edges[:-1] + r.y_edges[1:])
        count = r.counts.T.copy()
        v = np.where((count > 0)[..., None], np.transpose(r.velocity, (1, 0, 2)), np.nan)
        return {"z_rel": z, "y": y, "v_x": v[..., 0], "v_y": v[..., 1], "v_z": v[..., 2], "count": count,
                "windows": np.int64(self.field.windows), "windows_per_cell": r.windows.T.copy(),
                "passes": np.array(self.passes_done, dtype=np.int64), "window_seconds": np.float64(WINDOW_SECONDS)}

    def save(self, run_dir):
        F.write_npz(run_dir, F.VELOCITY_FIELD, self.arrays(), flow_scalars(self.scene))

    def state(self):
        return {"field": self.field.state(), "passes_done": list(self.passes_done), "current": self.current}

    def load_state(self, state):
        if "field" in state:
            self.field.load_state(state["field"])
            self.passes_done = [int(p) for p in state["passes_done"]]
            self.current = state["current"]

    def rollback(self, run_dir, checkpoint):
        path = F.flow_dir(run_dir) / F.VELOCITY_FIELD
        self.load_state(checkpoint.state)
        if self.passes_done:
            self.save(run_dir)
            return []
        if path.exists():
            path.unlink()
            return ["removed flow/velocity_field.npz written after the checkpoint"]
        return []


class CsvRows:
    """Per-pass rows of one flow CSV, reloaded up to the checkpoint on rollback."""

    def __init__(self, name, columns):
        self.name, self.columns, self.rows = name, columns, []

    def add(self, run_dir, rows):
        self.rows.extend(rows)
        F.write_csv(run_dir, self.name, self.columns, self.rows)

    def rollback(self, run_dir, passes_done) -> list:
        path = F.flow_dir(run_dir) / self.name
        if not path.exists():
            self.rows = []
            return []
        rows = F.read_csv_rows(path)
        self.rows = [r for r in rows if r["pass"] <= passes_done]
        F.write_csv(run_dir, self.name, self.columns, self.rows)
        dropped = len(rows) - len(self.rows)
        return [f"dropped {dropped} rows of flow/{self.name} after pass {passes_done}"] if dropped else []


class MeanSpeedRecorder(PassRecorder):
    """Mean ``|v| / v_b`` of the bed particles within ``3.1 h`` of the blade
    (centred), all depths, averaged over the samples of each pass
    (:class:`bladeseg.analysis.MeanSpeedAccumulator`): the pass start and every
    sampling step before its end (the end state opens the next pass, so each
    state counts once); one row of ``flow/mean_speed.csv`` per pass."""
    name = "mean_speed"
    sample_at_end = False

    def __init__(self, scene, passes=None, sample_interval=None, cache=None):
        interval = scene.record.sample_interval if sample_interval is None else sample_interval
        super().__init__(scene, passes, interval_steps(interval, scene.dt), cache)
        self.acc = A.MeanSpeedAccumulator(scene.L_z, scene.h, scene.blade.speed, MEAN_SPEED_WINDOW_DEPTHS)
        self.table = CsvRows(F.MEAN_SPEED, F.MEAN_SPEED_COLUMNS)

    def begin(self, run, n, p, blade_z):
        self.acc.reset()

    def sample(self, run, moment, p, blade_z):
        self.acc.add(p.position, p.velocity, p.kind, blade_z)

    def end(self, run, n):
        half = 0.5 * MEAN_SPEED_WINDOW_DEPTHS * self.scene.h
        self.table.add(run.out_dir, [{"pass": n, "mean_speed_over_vb": self.acc.value(), "z_rel_min": -half,
                                      "z_rel_max": half, "samples": self.acc.n_samples}])
        self.acc.reset()

    def state(self):
        return {"acc": self.acc.state(), "current": self.current}

    def load_state(self, state):
        if "acc" in state:
            self.acc.load_state(state["acc"])
            self.current = state["current"]

    def rollback(self, run_dir, checkpoint):
        return self.table.rollback(run_dir, checkpoint.passes_done)

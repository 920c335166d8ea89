"""The sleep effect's recorder: how much of the bed is awake
(``flow/awake.csv``, one row per pass), on whenever ``effects.sleep`` is.

Sampled at the pass start and every ``record.sample_interval`` before its
end (a time average, like the mean speed: the end state opens the next
pass). Each sample is one count on the device (no copy of the particles).
"""
from __future__ import annotations

from bladeseg.io import flow as F
from bladeseg.sim.recorders import CsvRows, PassRecorder, interval_steps

__all__ = ["AwakeRecorder"]


class AwakeRecorder(PassRecorder):
    """Per pass: mean, smallest and largest fraction of the free particles awake."""
    name = "awake"
    sample_at_end = False
    needs_particles = False

    def __init__(self, scene, sample_interval=None):
        interval = scene.record.sample_interval if sample_interval is None else sample_interval
        super().__init__(scene, None, interval_steps(interval, scene.dt))
        self.table = CsvRows(F.AWAKE, F.AWAKE_COLUMNS)
        self.samples = []

    def begin(self, run, n, particles, blade_z):
        self.samples = []

    def sample(self, run, moment, particles, blade_z):
        self.samples.append(run.engine.awake_count() / max(1, run.engine.n_free))

    def end(self, run, n):
        self.table.add(run.out_dir, [{
            "pass": n, "awake_fraction_mean": sum(self.samples) / len(self.samples),
            "awake_fraction_min": min(self.samples), "awake_fraction_max": max(self.samples),
            "samples": len(self.samples)}])
        self.samples = []

    def state(self):
        return {"current": self.current, "samples": list(self.samples)}

    def load_state(self, state):
        if "samples" in state:
            self.current, self.samples = state["current"], list(state["samples"])

    def rollback(self, run_dir, checkpoint):
        return self.table.rollback(run_dir, checkpoint.passes_done)

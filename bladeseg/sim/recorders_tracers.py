"""Tracer recorders: trajectories through chosen passes and the net vertical
displacement over every pass of the particles starting in the tracer bands
(``record.trajectory_bands``, ``record.trajectory_window``). Schedule, state
and rollback as for every in-pass recorder (:mod:`bladeseg.sim.recorders`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from bladeseg import analysis as A
from bladeseg.io import flow as F
from bladeseg.sim.recorders import CsvRows, PassRecorder, flow_scalars, interval_steps

__all__ = ["TrajectoryRecorder", "DisplacementRecorder"]


def _tracer_window(scene):
    lo, hi = scene.record.trajectory_window
    return lo * scene.h, hi * scene.h


class TracerRecorder(PassRecorder):
    """What the tracer recorders share: the bands, the selection at a pass
    start (:func:`bladeseg.analysis.band_tracers`) and its checkpoint state."""

    def __init__(self, scene, passes, every_steps, cache):
        super().__init__(scene, passes, every_steps, cache)
        self.bands = np.array(scene.record.trajectory_bands, dtype=np.float64).reshape(-1, 2)
        self.particle = self.species = self.band = np.zeros(0, dtype=np.int64)

    def select(self, p, blade_z):
        sc = self.scene
        self.particle, self.species, self.band = A.band_tracers(
            p.position, p.kind, sc.wall_top, sc.h, self.bands, _tracer_window(sc), blade_z, sc.L_z)

    def tracer_state(self) -> dict:
        return {"current": self.current, "particle": self.particle.tolist(), "species": self.species.tolist(),
                "band": self.band.tolist()}

    def load_tracers(self, state) -> bool:
        """Restore the selection; False for a state saved before any selection."""
        if "particle" not in state:
            return False
        self.current = state["current"]
        for k in ("particle", "species", "band"):
            setattr(self, k, np.array(state[k], dtype=np.int64))
        return True


class TrajectoryRecorder(TracerRecorder):
    """Tracers of each species starting in ``record.trajectory_bands`` (``y0/h``)
    and ``record.trajectory_window`` ahead of the blade (units of h), selected
    at the pass start and sampled every ``record.trajectory_interval`` through
    the pass; z unwrapped across the periodic boundary
    (:func:`bladeseg.analysis.unwrap_periodic`). One
    ``flow/trajectories_passNNNN.npz`` per chosen pass."""
    name = "trajectories"

    def __init__(self, scene, passes, interval=None, cache=None):
        interval = scene.record.trajectory_interval if interval is None else interval
        super().__init__(scene, passes, interval_steps(interval, scene.dt), cache)
        self._clear()

    def _clear(self):
        self.particle = self.species = self.band = np.zeros(0, dtype=np.int64)
        self.t, self.z, self.y = [], [], []
        self.t0 = None

    def begin(self, run, n, p, blade_z):
        self.select(p, blade_z)
        self.t, self.z, self.y = [], [], []
        self.t0 = run.engine.time

    def sample(self, run, moment, p, blade_z):
        self.t.append(run.engine.time - self.t0)
        self.z.append(p.position[self.particle, 2].tolist())
        self.y.append(p.position[self.particle, 1].tolist())

    def end(self, run, n):
        shape = (len(self.t), len(self.particle))  # explicit: no tracer at all gives (n_t, 0)
        z = A.unwrap_periodic(np.array(self.z, dtype=np.float64).reshape(shape), self.scene.L_z)
        y = np.array(self.y, dtype=np.float64).reshape(shape)
        F.write_npz(run.out_dir, F.trajectory_name(n), {
            "t": np.array(self.t, dtype=np.float64), "z": z, "y": y, "particle": self.particle,
            "species": self.species, "band": self.band, "bands": self.bands,
            "z0": z[0] if len(z) else np.zeros(0), "y0": y[0] if len(y) else np.zeros(0)},
            flow_scalars(self.scene))
        self._clear()

    def state(self):
        return {**self.tracer_state(), "t": self.t, "z": self.z, "y": self.y, "t0": self.t0}

    def load_state(self, state):
        if not self.load_tracers(state):
            return
        self.t, self.z, self.y, self.t0 = list(state["t"]), list(state["z"]), list(state["y"]), state["t0"]

    def rollback(self, run_dir, checkpoint):
        d = F.flow_dir(run_dir)
        dropped = 0
        if d.is_dir():
            for f in sorted(d.glob("trajectories_pass*.npz")):
                n = F.trajectory_pass(f)
                if n is not None and n > checkpoint.passes_done:
                    f.unlink()
                    dropped += 1
        return [f"removed {dropped} trajectory files after pass {checkpoint.passes_done}"] if dropped else []


class DisplacementRecorder(TracerRecorder):
    """Net vertical displacement over each pass of the tracers that start it in
    ``record.trajectory_bands`` and ``record.trajectory_window`` (as
    :class:`TrajectoryRecorder` picks them): per species and band, the number
    of tracers, the mean and standard deviation of ``(y_end - y0) / h_b``;
    rows of ``flow/displacement.csv``. Samples only at pass starts and ends."""
    name = "displacement"

    def __init__(self, scene, passes=None, cache=None):
        super().__init__(scene, passes, None, cache)
        self.table = CsvRows(F.DISPLACEMENT, F.DISPLACEMENT_COLUMNS)
        self.y0 = np.zeros(0)
        self.y_end = None

    def begin(self, run, n, p, blade_z):
        self.select(p, blade_z)
        self.y0 = p.position[self.particle, 1].copy()

    def sample(self, run, moment, p, blade_z):
        self.y_end = p.position[self.particle, 1].copy()

    def end(self, run, n):
        dy = (self.y_end - self.y0) / self.scene.h_b
        rows = []
        for b, (lo, hi) in enumerate(self.bands):
            for code in (0, 1):
                sel = (self.band == b) & (self.species == code)
                k = int(sel.sum())
                rows.append({"pass": n, "species": code, "band": b, "band_lo": float(lo), "band_hi": float(hi),
                             "n_tracers": k, "mean_dy_over_hb": float(dy[sel].mean()) if k else float("nan"),
                             "std_dy_over_hb": float(dy[sel].std()) if k else float("nan")})
        self.table.add(run.out_dir, rows)

    def state(self):
        return {**self.tracer_state(), "y0": self.y0.tolist()}

    def load_state(self, state):
        if not self.load_tracers(state):
            return
        self.y0 = np.array(state["y0"], dtype=np.float64)

    def rollback(self, run_dir: Path, checkpoint):
        return self.table.rollback(run_dir, checkpoint.passes_done)

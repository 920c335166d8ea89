"""Flow recorders of records (pass ends, N = 0 included): the bump in the blade
frame and the streamwise pattern of the large-rich top layer. Each keeps the
series of its records and rewrites its ``.npz`` and ``.csv`` under ``flow/``
(:mod:`bladeseg.io.flow`); a rollback reloads the records up to the
checkpoint from the ``.npz``. In-pass recorders: :mod:`bladeseg.sim.recorders`.
"""
from __future__ import annotations

import math

import numpy as np

from bladeseg import analysis as A
from bladeseg.io import flow as F
from bladeseg.sim.measure import observed, run_window
from bladeseg.sim.recorders import flow_scalars
from bladeseg.sim.triggers import AtPasses, EveryPasses
from bladeseg.sim.writer import Writer

__all__ = ["BumpRecorder", "LayerRecorder", "RadialRecorder", "RADIAL_BIN"]


class _SeriesRecorder(Writer):
    """Records one entry per fired record; ``PER_RECORD`` are the npz arrays
    stacked along the records, ``fixed`` the ones shared by all of them."""
    NPZ = CSV = ""
    COLUMNS: tuple = ()
    PER_RECORD: tuple = ()

    def __init__(self, scene, trigger):
        super().__init__(trigger)
        self.scene = scene
        self.entries: list[dict] = []

    def fixed(self) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    def measure(self, run, record) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    def write(self, run, moment, record):
        entry = self.measure(run, record)
        entry["pass"] = record.pass_number
        self.entries.append(entry)
        self.save(run.out_dir)

    def arrays(self) -> dict:
        out = dict(self.fixed())
        out["passes"] = np.array([e["pass"] for e in self.entries], dtype=np.int64)
        for k in self.PER_RECORD:
            out[k] = np.array([e[k] for e in self.entries], dtype=np.float64)
        return out

    def save(self, run_dir):
        F.write_npz(run_dir, self.NPZ, self.arrays(), flow_scalars(self.scene))
        F.write_csv(run_dir, self.CSV, self.COLUMNS, self.entries)

    def rollback(self, run_dir, checkpoint):
        saved = F.load_npz(F.flow_dir(run_dir) / self.NPZ)
        table = {r["pass"]: r for r in F.read_csv_rows(F.flow_dir(run_dir) / self.CSV)}
        self.entries = []
        if saved is None:
            return []
        keep = saved["passes"] <= checkpoint.passes_done
        for i in np.flatnonzero(keep):
            n = int(saved["passes"][i])
            entry = {k: saved[k][i] for k in self.PER_RECORD}
            entry.update({k: v for k, v in table.get(n, {}).items() if k in self.COLUMNS})
            entry["pass"] = n
            self.entries.append(entry)
        self.save(run_dir)
        dropped = int((~keep).sum())
        return [f"dropped {dropped} records of flow/{self.NPZ} after pass {checkpoint.passes_done}"] if dropped else []


class BumpRecorder(_SeriesRecorder):
    """The free surface of every record in the blade frame: the surface
    profile of the record (``profiles.npz``'s ``surface_height``) read at
    fixed distances from the blade (:func:`bladeseg.analysis.blade_frame_profile`),
    its undisturbed level (median), and the bump: the highest bin of the
    record's profile within ``L_z/8`` behind to ``L_z/4`` ahead of the blade
    above the level, and where it is (:func:`bladeseg.analysis.blade_bump`,
    the same value as ``metrics.csv``'s ``bump_height``)."""
    name = "bump"
    NPZ, CSV, COLUMNS = F.BUMP_NPZ, F.BUMP_CSV, F.BUMP_COLUMNS
    PER_RECORD = ("height", "level", "blade_z")

    def __init__(self, scene, trigger=None):
        super().__init__(scene, trigger or EveryPasses(1))
        self.z_rel = A.blade_frame_grid(scene.L_z, scene.bed.d_small)

    def fixed(self):
        return {"z_rel": self.z_rel}

    def measure(self, run, record):
        prof, L_z = record.profile, self.scene.L_z
        height = A.blade_frame_profile(prof["z_centres"], prof["surface_height"], prof["blade_z"], L_z, self.z_rel)
        level = A.undisturbed_level(prof["surface_height"])
        bump, where = A.blade_bump(prof["z_centres"], prof["surface_height"], prof["blade_z"], L_z, level)
        return {"height": height, "level": level, "blade_z": prof["blade_z"], "bump_height": bump,
                "bump_z_rel": where}


class LayerRecorder(_SeriesRecorder):
    """Thickness of the large-rich top layer along z at chosen records
    (:func:`bladeseg.analysis.streamwise_layer_thickness`, lab-frame columns
    ``d_L`` wide, slabs ``d_S`` high), and over the columns whose centre lies
    outside the run's blade window (:func:`bladeseg.sim.measure.run_window`:
    the bump and the blade's own footprint left out) its mean, and its
    dominant wavelength and amplitude along z
    (:func:`bladeseg.analysis.dominant_wavelength`, the periodic box's
    wavelengths fitted to those columns; NaN without a peak)."""
    name = "layer"
    NPZ, CSV, COLUMNS = F.LAYER_NPZ, F.LAYER_CSV, F.LAYER_COLUMNS
    PER_RECORD = ("thickness", "blade_z")

    def __init__(self, scene, passes, trigger=None):
        super().__init__(scene, trigger or AtPasses(passes))
        n = max(1, int(round(scene.L_z / scene.bed.d_large)))
        self.z = (np.arange(n) + 0.5) * (scene.L_z / n)

    def fixed(self):
        return {"z": self.z}

    def outside_window(self, blade_z) -> np.ndarray:
        """Columns whose centre lies outside the run's blade window (all without a blade)."""
        window = run_window(self.scene, blade_z)
        return np.ones(len(self.z), dtype=bool) if window is None else ~window.contains(self.z)

    def measure(self, run, record):
        sc = self.scene
        p = observed(sc, record.particles)
        _, thickness = A.streamwise_layer_thickness(p.position, p.radius, p.kind, sc.wall_top, sc.L_z,
                                                    z_bin=sc.L_z / len(self.z), bin_height=sc.bed.d_small)
        keep = self.outside_window(record.row["blade_z"])
        wavelength, amplitude = A.dominant_wavelength(thickness, sc.L_z, keep)
        return {"thickness": thickness, "blade_z": record.row["blade_z"],
                "mean_thickness": float(np.mean(thickness[keep])),
                "wavelength": wavelength if math.isfinite(wavelength) else float("nan"), "amplitude": amplitude}


RADIAL_BIN = 4e-3
"""Width of the bins across the annulus's channel [m] (the study's 4 mm slabs)."""


class RadialRecorder(_SeriesRecorder):
    """The annulus only: the concentration of large particles across the
    channel at every record, outside the run's blade window
    (:func:`bladeseg.analysis.radial_concentration` in ``RADIAL_BIN`` bins from
    the inner wall), and the radial index ``(x_L - x_S) / width``: > 0 when the
    large particles gather outwards. The annulus may segregate radially too;
    this measures it."""
    name = "radial"
    NPZ, CSV, COLUMNS = F.RADIAL_NPZ, F.RADIAL_CSV, F.RADIAL_COLUMNS
    PER_RECORD = ("c_large",)

    def __init__(self, scene, trigger=None):
        super().__init__(scene, trigger or EveryPasses(1))
        self.n_bins = int(math.ceil(scene.L_x / RADIAL_BIN))
        self.x = (np.arange(self.n_bins) + 0.5) * RADIAL_BIN

    def fixed(self):
        return {"x_centres": self.x, "width": np.float64(self.scene.L_x)}

    def measure(self, run, record):
        sc = self.scene
        p = observed(sc, record.particles)
        window = run_window(sc, record.row["blade_z"])
        mask = None if window is None else window.outside(p.position)
        _, c, _, index = A.radial_concentration(p.position, p.radius, p.kind, sc.L_x, RADIAL_BIN, mask)
        c_fixed = np.full(self.n_bins, np.nan)
        k = min(self.n_bins, len(c))
        c_fixed[:k] = c[:k]
        return {"c_large": c_fixed, "radial_index": index}

"""``profiles.npz``: the per-record profiles of a run.

``pass (n,)``; ``y_centres (n_y,)`` [m above the wall top] of the c_L(y)
slabs, ``c_large (n, n_y)`` (NaN where empty) and ``solid_volume (n, n_y)``
[m^3] outside the blade region; ``z_centres (n_z,)`` and ``surface_height
(n, n_z)`` [m above the wall top], the free surface along z; ``blade_z``,
``region_z_min``, ``region_z_max`` ``(n,)`` [m]; ``concentration_bin_height``,
``surface_bin_width`` [m].
"""
from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np

from bladeseg.errors import RunError
from bladeseg.io.atomic import atomic_savez
from bladeseg.io.npzfile import read_npz, require_shape

__all__ = ["PROFILES_FILE", "ProfileSeries", "read_profiles"]

PROFILES_FILE = "profiles.npz"
REQUIRED = ("pass", "y_centres", "c_large", "solid_volume", "z_centres", "surface_height", "blade_z",
            "region_z_min", "region_z_max")
PER_RECORD = ("pass", "c_large", "solid_volume", "surface_height", "z_centres", "blade_z", "region_z_min",
              "region_z_max")


PROFILES_REMEDY = ("restore it from a backup or rerun the run with --overwrite (the run writes it; the "
                   "figures that need it are skipped meanwhile)")


def read_profiles(run_dir: Union[str, Path]) -> dict:
    """``profiles.npz`` as a dict of arrays (layout in the module docstring);
    :class:`~bladeseg.errors.DamagedFileError` naming the file if it is not
    an archive of these arrays with consistent shapes."""
    path = Path(run_dir) / PROFILES_FILE
    arrays = read_npz(path, PROFILES_REMEDY, required=REQUIRED)
    n = require_shape(path, arrays, "pass", (None,), PROFILES_REMEDY).shape[0]
    n_y = require_shape(path, arrays, "y_centres", (None,), PROFILES_REMEDY).shape[0]
    n_z = require_shape(path, arrays, "z_centres", (None,), PROFILES_REMEDY).shape[0]
    for key in ("c_large", "solid_volume"):
        require_shape(path, arrays, key, (n, n_y), PROFILES_REMEDY)
    require_shape(path, arrays, "surface_height", (n, n_z), PROFILES_REMEDY)
    for key in ("blade_z", "region_z_min", "region_z_max"):
        require_shape(path, arrays, key, (n,), PROFILES_REMEDY)
    return arrays


class ProfileSeries:
    """The profiles of every record so far, on fixed bins: ``n_y`` slabs of
    ``bin_height`` and ``n_z`` surface columns across ``L_z``."""

    def __init__(self, n_y: int, bin_height: float, n_z: int, L_z: float):
        self.n_y, self.bin_height, self.n_z, self.L_z = int(n_y), float(bin_height), int(n_z), float(L_z)
        self.records = {k: [] for k in PER_RECORD}

    def __len__(self):
        return len(self.records["pass"])

    def append(self, profile: dict):
        for key in PER_RECORD:
            self.records[key].append(profile[key])

    def arrays(self) -> dict:
        r = self.records
        return {
            "pass": np.array(r["pass"], dtype=np.int64),
            "y_centres": (np.arange(self.n_y) + 0.5) * self.bin_height,
            "c_large": np.array(r["c_large"], dtype=np.float64).reshape(-1, self.n_y),
            "solid_volume": np.array(r["solid_volume"], dtype=np.float64).reshape(-1, self.n_y),
            "z_centres": (np.arange(self.n_z) + 0.5) * (self.L_z / self.n_z),
            "surface_height": np.array(r["surface_height"], dtype=np.float64).reshape(-1, self.n_z),
            "blade_z": np.array(r["blade_z"], dtype=np.float64),
            "region_z_min": np.array(r["region_z_min"], dtype=np.float64),
            "region_z_max": np.array(r["region_z_max"], dtype=np.float64),
            "concentration_bin_height": np.float64(self.bin_height),
            "surface_bin_width": np.float64(self.L_z / self.n_z),
        }

    def save(self, run_dir: Union[str, Path]) -> Path:
        return atomic_savez(Path(run_dir) / PROFILES_FILE, self.arrays())

    def load_until(self, run_dir: Union[str, Path], last_pass: int, expected: int) -> int:
        """Reload the records up to ``last_pass`` from ``profiles.npz`` (a resume);
        returns how many later records were dropped. ``expected``: the number
        of records the checkpoint has (a mismatch is an error)."""
        path = Path(run_dir) / PROFILES_FILE
        self.records = {k: [] for k in PER_RECORD}
        if not path.exists():
            return 0
        z = read_profiles(run_dir)
        keep = z["pass"] <= last_pass
        if int(keep.sum()) != expected:
            raise RunError(f"{path} holds {int(keep.sum())} records up to pass {last_pass}, "
                           f"metrics.csv {expected}")
        z_centres = z["z_centres"]
        for i in np.flatnonzero(keep):
            self.append({"pass": int(z["pass"][i]), "c_large": z["c_large"][i],
                         "solid_volume": z["solid_volume"][i], "surface_height": z["surface_height"][i],
                         "z_centres": z_centres, "blade_z": float(z["blade_z"][i]),
                         "region_z_min": float(z["region_z_min"][i]),
                         "region_z_max": float(z["region_z_max"][i])})
        return int((~keep).sum())

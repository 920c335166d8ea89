"""A run directory as tables for notebooks: the metrics as a pandas
``DataFrame``, the profiles and the flow recorders' files as xarray
``Dataset``s with named dimensions and units (``attrs["units"]`` of every
variable and coordinate). Optional extras: ``pip install -e '.[tables]'``
(pandas, xarray); without them a :class:`~bladeseg.errors.UsageError` says so.

``Run.metrics_frame()``, ``Run.profiles_dataset()`` and ``Run.flow_dataset()``
call these on the run's directory.
"""
from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np

from bladeseg.errors import UsageError
from bladeseg.io import flow as F
from bladeseg.io.metrics import METRICS, read_metrics
from bladeseg.io.profiles import read_profiles

__all__ = ["EXTRA", "metrics_frame", "profiles_dataset", "flow_dataset", "RunTables"]

EXTRA = "pip install -e '.[tables]'"
PathLike = Union[str, Path]


def _need(module: str):
    try:
        return __import__(module)
    except ImportError:
        raise UsageError(f"tables need {module} (the 'tables' extra): {EXTRA}") from None


def metrics_frame(run_dir: PathLike):
    """``metrics.csv`` as a pandas DataFrame indexed by ``pass``;
    ``frame.attrs["units"]`` maps each column to its unit and
    ``frame.attrs["meaning"]`` to its meaning (:data:`bladeseg.io.metrics.METRICS`)."""
    pd = _need("pandas")
    rows = read_metrics(run_dir)
    frame = pd.DataFrame(rows, columns=[m.name for m in METRICS] if not rows else None)
    frame = frame.set_index("pass", drop=False)
    frame.index.name = "N"
    frame.attrs["units"] = {m.name: m.unit for m in METRICS}
    frame.attrs["meaning"] = {m.name: m.meaning for m in METRICS}
    return frame


def _var(dims, data, units, long_name):
    return dims, np.asarray(data), {"units": units, "long_name": long_name}


def profiles_dataset(run_dir: PathLike):
    """``profiles.npz`` as an xarray Dataset: ``c_large (pass, y)``,
    ``solid_volume (pass, y)``, ``surface_height (pass, z)``, ``blade_z``,
    ``region_z_min``, ``region_z_max (pass)``; coordinates ``pass``, ``y``
    (slab centres above the wall top), ``z`` (surface bins, lab frame)."""
    xr = _need("xarray")
    p = read_profiles(run_dir)
    ds = xr.Dataset(
        {"c_large": _var(("pass", "y"), p["c_large"], "1", "volume fraction of large particles outside the "
                                                          "blade region"),
         "solid_volume": _var(("pass", "y"), p["solid_volume"], "m^3", "solid volume per slab outside the "
                                                                         "blade region"),
         "surface_height": _var(("pass", "z"), p["surface_height"], "m", "free surface above the wall top"),
         "blade_z": _var(("pass",), p["blade_z"], "m", "blade centre z"),
         "region_z_min": _var(("pass",), p["region_z_min"], "m", "blade region start"),
         "region_z_max": _var(("pass",), p["region_z_max"], "m", "blade region end")},
        coords={"pass": _var(("pass",), p["pass"], "1", "pass number N"),
                "y": _var(("y",), p["y_centres"], "m", "slab centre above the wall top"),
                "z": _var(("z",), p["z_centres"], "m", "surface bin centre (lab frame)")})
    ds.attrs.update(concentration_bin_height=float(p["concentration_bin_height"]),
                    surface_bin_width=float(p["surface_bin_width"]), source=str(Path(run_dir) / "profiles.npz"))
    return ds


def _scalars(d) -> dict:
    return {k: float(d[k]) for k in F.SCALARS if k in d}


def flow_dataset(run_dir: PathLike):
    """The files under ``flow/`` as one xarray Dataset (variables of the
    recorders that ran; none is required), prefixed by recorder:

    * ``velocity_v_x``, ``velocity_v_y``, ``velocity_v_z``, ``velocity_count`` on
      ``(y_cell, z_rel_cell)``;
    * ``bump_height_profile (bump_pass, z_rel_surface)``, ``bump_level``,
      ``bump_height``, ``bump_z_rel (bump_pass)``;
    * ``layer_thickness (layer_pass, z_layer)``, ``layer_mean_thickness``,
      ``layer_wavelength``, ``layer_amplitude (layer_pass)``;
    * ``mean_speed_over_vb (speed_pass)``;
    * ``displacement_mean_dy_over_hb``, ``displacement_std_dy_over_hb``,
      ``displacement_n_tracers`` on ``(displacement_pass, species, band)``.

    Trajectories stay per pass (:func:`bladeseg.io.flow.read_trajectories`):
    their tracers differ from pass to pass. ``attrs`` hold h_b, v_b, h, L_z,
    d_S, d_mean."""
    xr = _need("xarray")
    data, coords, attrs = {}, {}, {}
    v = F.read_velocity_field(run_dir)
    if v is not None:
        attrs.update(_scalars(v))
        coords["z_rel_cell"] = _var(("z_rel_cell",), v["z_rel"], "m", "cell centre relative to the blade")
        coords["y_cell"] = _var(("y_cell",), v["y"], "m", "cell centre above the wall top")
        for c in ("x", "y", "z"):
            data[f"velocity_v_{c}"] = _var(("y_cell", "z_rel_cell"), v[f"v_{c}"], "m/s",
                                           f"lab-frame mean v_{c}, blade frame cells")
        data["velocity_count"] = _var(("y_cell", "z_rel_cell"), v["count"], "1", "particle samples per cell")
        attrs.update(velocity_windows=int(v["windows"]), velocity_passes=[int(p) for p in v["passes"]],
                     velocity_window_seconds=float(v["window_seconds"]))
    b = F.read_bump(run_dir)
    if b is not None:
        attrs.update(_scalars(b))
        coords["bump_pass"] = _var(("bump_pass",), b["passes"], "1", "pass number N")
        coords["z_rel_surface"] = _var(("z_rel_surface",), b["z_rel"], "m", "distance from the blade")
        data["bump_height_profile"] = _var(("bump_pass", "z_rel_surface"), b["height"], "m",
                                           "free surface above the wall top, blade frame")
        data["bump_level"] = _var(("bump_pass",), b["level"], "m", "undisturbed surface level")
        data["bump_height"] = _var(("bump_pass",), b["bump_height"], "m", "bump height above the level")
        data["bump_z_rel"] = _var(("bump_pass",), b["bump_z_rel"], "m", "bump top relative to the blade")
    lay = F.read_layer(run_dir)
    if lay is not None:
        attrs.update(_scalars(lay))
        coords["layer_pass"] = _var(("layer_pass",), lay["passes"], "1", "pass number N")
        coords["z_layer"] = _var(("z_layer",), lay["z"], "m", "column centre (lab frame)")
        data["layer_thickness"] = _var(("layer_pass", "z_layer"), lay["thickness"], "m",
                                       "large-rich top layer thickness")
        for k, unit, what in (("mean_thickness", "m", "mean thickness"), ("wavelength", "m", "dominant wavelength"),
                              ("amplitude", "m", "amplitude of the dominant mode")):
            data[f"layer_{k}"] = _var(("layer_pass",), lay[k], unit, what)
    ms = F.read_mean_speed(run_dir)
    if ms is not None:
        coords["speed_pass"] = _var(("speed_pass",), ms["pass"], "1", "pass number N")
        data["mean_speed_over_vb"] = _var(("speed_pass",), ms["mean_speed_over_vb"], "1",
                                          "mean |v|/v_b within 3.1 h of the blade")
    d = F.read_displacement(run_dir)
    if d is not None and len(d["pass"]):
        passes, bands = np.unique(d["pass"]), np.unique(d["band"])
        shape = (len(passes), 2, len(bands))
        cubes = {k: np.full(shape, np.nan) for k in ("mean_dy_over_hb", "std_dy_over_hb", "n_tracers")}
        ip, ib = np.searchsorted(passes, d["pass"]), np.searchsorted(bands, d["band"])
        for k, cube in cubes.items():
            cube[ip, d["species"], ib] = d[k]
        coords["displacement_pass"] = _var(("displacement_pass",), passes, "1", "pass number N")
        coords["species"] = _var(("species",), [0, 1], "1", "0 small, 1 large")
        coords["band"] = _var(("band",), bands, "1", "tracer band index")
        lo = np.array([d["band_lo"][np.flatnonzero(d["band"] == b)[0]] for b in bands])
        hi = np.array([d["band_hi"][np.flatnonzero(d["band"] == b)[0]] for b in bands])
        coords["band_lo"] = _var(("band",), lo, "1", "band start y0/h")
        coords["band_hi"] = _var(("band",), hi, "1", "band end y0/h")
        for k, unit, what in (("mean_dy_over_hb", "1", "mean net vertical displacement over the pass / h_b"),
                              ("std_dy_over_hb", "1", "its standard deviation / h_b"),
                              ("n_tracers", "1", "tracers")):
            data[f"displacement_{k}"] = _var(("displacement_pass", "species", "band"), cubes[k], unit, what)
    attrs["source"] = str(F.flow_dir(run_dir))
    return xr.Dataset(data, coords=coords, attrs=attrs)


class RunTables:
    """The table methods of :class:`bladeseg.sim.run.Run` (on its ``out_dir``)."""
    out_dir: Path

    def metrics_frame(self):
        """metrics.csv as a pandas DataFrame (:func:`metrics_frame`)."""
        return metrics_frame(self.out_dir)

    def profiles_dataset(self):
        """profiles.npz as an xarray Dataset (:func:`profiles_dataset`)."""
        return profiles_dataset(self.out_dir)

    def flow_dataset(self):
        """The flow/ files as an xarray Dataset (:func:`flow_dataset`)."""
        return flow_dataset(self.out_dir)

"""Motion around the blade: the blade-frame mean velocity field, the mean
speed near the blade, tracer selection, periodic unwrapping and trajectories.
The accumulators keep their state as JSON-safe lists (``state`` /
``load_state``) so a run can checkpoint them mid-pass.

Conventions: :mod:`bladeseg.analysis.selection`. No Taichi here.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from bladeseg import kinds as K
from bladeseg.analysis.selection import as_positions, bed_mask, relative_to_blade


class BladeFrameField(NamedTuple):
    """Mean velocity field around the blade. ``velocity`` (nz, ny, 3) [m/s],
    lab frame, NaN where no window saw a particle; ``counts`` (nz, ny):
    particle samples per cell; ``windows`` (nz, ny): windows contributing."""
    z_edges: np.ndarray
    y_edges: np.ndarray
    velocity: np.ndarray
    counts: np.ndarray
    windows: np.ndarray


class BladeFrameVelocityField:
    """Accumulates the mean bed-particle velocity in the blade frame.

    Cells are ``cell`` [m] (default d_S = 4 mm) in z relative to the blade
    (wrapped to [-L_z/2, L_z/2), ``round(L_z/cell)`` cells tiling L_z) and in
    height above the wall top (0 to ``y_max``), spanning the full width.
    Samples are grouped in time windows ``window`` [s] long (from the first
    sample's time); within a window each cell's velocity is the mean over its
    particle samples (number-weighted), every sample binned relative to the
    blade position at that sample, which shifts the window to the moving
    blade. :meth:`result` averages the windows' cell means with equal
    weight (the open, possibly partial, last window included).
    Velocities stay in the lab frame.
    """

    def __init__(self, L_z, y_max, cell=4e-3, window=0.1, y_wall_top=0.0):
        if not (L_z > 0 and y_max > 0 and cell > 0 and window > 0):
            raise ValueError("L_z, y_max, cell and window must be positive")
        self.L_z, self.window, self.y_wall_top = float(L_z), float(window), float(y_wall_top)
        self.n_z = max(1, int(round(L_z / cell)))
        self.dz = self.L_z / self.n_z
        self.n_y = max(1, int(math.ceil(y_max / cell - 1e-9)))
        self.dy = float(cell)
        self.z_edges = -0.5 * self.L_z + self.dz * np.arange(self.n_z + 1)
        self.y_edges = self.dy * np.arange(self.n_y + 1)
        n_cells = self.n_z * self.n_y
        self._mean_sum = np.zeros((n_cells, 3))
        self._n_windows = np.zeros(n_cells, dtype=np.int64)
        self._counts = np.zeros(n_cells, dtype=np.int64)
        self._win_sum = np.zeros((n_cells, 3))
        self._win_count = np.zeros(n_cells, dtype=np.int64)
        self._t0 = None
        self._window_index = None
        self.windows_closed = 0

    def _close_window(self):
        seen = self._win_count > 0
        self._mean_sum[seen] += self._win_sum[seen] / self._win_count[seen, None]
        self._n_windows[seen] += 1
        if seen.any():
            self.windows_closed += 1
        self._win_sum[:] = 0.0
        self._win_count[:] = 0

    def end_segment(self):
        """Close the open window and restart the window clock at the next
        sample (e.g. at the end of a pass, so every pass's windows start at its
        own start and none straddles two passes)."""
        self._close_window()
        self._t0 = None
        self._window_index = None

    @property
    def windows(self) -> int:
        """Windows holding samples so far (the open one included)."""
        return self.windows_closed + int(bool((self._win_count > 0).any()))

    _ARRAYS = ("_mean_sum", "_n_windows", "_counts", "_win_sum", "_win_count")

    def state(self) -> dict:
        """The accumulators as JSON-safe lists (floats round-trip exactly), for checkpoints."""
        out = {k: getattr(self, k).tolist() for k in self._ARRAYS}
        out.update(t0=self._t0, window_index=self._window_index, windows_closed=self.windows_closed)
        return out

    def load_state(self, state: dict) -> None:
        """Restore :meth:`state` (same grid)."""
        for k in self._ARRAYS:
            current = getattr(self, k)
            value = np.asarray(state[k], dtype=current.dtype)
            if value.shape != current.shape:
                raise ValueError(f"saved velocity-field state has shape {value.shape} for {k}, expected "
                                 f"{current.shape}")
            setattr(self, k, value)
        self._t0, self._window_index = state["t0"], state["window_index"]
        self.windows_closed = int(state["windows_closed"])

    def add(self, position, velocity, kind, blade_z, t):
        """Add one snapshot: ``position`` (n,3) [m], ``velocity`` (n,3) [m/s],
        ``kind`` (n,), blade position ``blade_z`` [m] and time ``t`` [s]
        (non-decreasing)."""
        position = as_positions(position)
        velocity = np.asarray(velocity, dtype=np.float64)
        if self._t0 is None:
            self._t0 = float(t)
        w = int(math.floor((t - self._t0) / self.window + 1e-9))
        if self._window_index is not None and w < self._window_index:
            raise ValueError(f"time went backwards: t = {t} falls before the current window")
        if self._window_index is not None and w != self._window_index:
            self._close_window()
        self._window_index = w
        keep = bed_mask(kind)
        z_rel = relative_to_blade(position[keep, 2], blade_z, self.L_z) + 0.5 * self.L_z
        iz = np.minimum((z_rel / self.dz).astype(np.int64), self.n_z - 1)
        height = position[keep, 1] - self.y_wall_top
        iy = np.floor(height / self.dy).astype(np.int64)
        inside = (iy >= 0) & (iy < self.n_y)
        cell = iz[inside] * self.n_y + iy[inside]
        v = velocity[keep][inside]
        n_cells = self.n_z * self.n_y
        for c in range(3):
            self._win_sum[:, c] += np.bincount(cell, weights=v[:, c], minlength=n_cells)
        added = np.bincount(cell, minlength=n_cells)
        self._win_count += added
        self._counts += added

    def result(self) -> BladeFrameField:
        """``(z_edges, y_edges, velocity (nz, ny, 3), counts (nz, ny), windows (nz, ny))``."""
        mean_sum, n_windows = self._mean_sum.copy(), self._n_windows.copy()
        seen = self._win_count > 0
        mean_sum[seen] += self._win_sum[seen] / self._win_count[seen, None]
        n_windows[seen] += 1
        with np.errstate(invalid="ignore", divide="ignore"):
            velocity = np.where(n_windows[:, None] > 0, mean_sum / np.maximum(n_windows, 1)[:, None], np.nan)
        shape = (self.n_z, self.n_y)
        return BladeFrameField(self.z_edges.copy(), self.y_edges.copy(), velocity.reshape(*shape, 3),
                               self._counts.reshape(shape).copy(), n_windows.reshape(shape))


# --------------------------------------------------------------------------- mean speed

def mean_speed(position, velocity, kind, blade_z, L_z, h, v_b, window_depths=3.1) -> float:
    """Mean ``|v| / v_b`` of the bed particles whose centre lies within a
    streamwise window ``window_depths * h`` [m] long centred on the blade
    (periodic), at all depths (number-weighted). NaN if the window is empty."""
    position = as_positions(position)
    velocity = np.asarray(velocity, dtype=np.float64)
    keep = bed_mask(kind) & (np.abs(relative_to_blade(position[:, 2], blade_z, L_z)) <= 0.5 * window_depths * h)
    if not keep.any():
        return math.nan
    return float(np.mean(np.linalg.norm(velocity[keep], axis=1)) / v_b)


class MeanSpeedAccumulator:
    """Time average of :func:`mean_speed` over snapshots (e.g. one pass); each
    snapshot weighs the same."""

    def __init__(self, L_z, h, v_b, window_depths=3.1):
        self.L_z, self.h, self.v_b, self.window_depths = L_z, h, v_b, window_depths
        self._values = []

    def add(self, position, velocity, kind, blade_z):
        value = mean_speed(position, velocity, kind, blade_z, self.L_z, self.h, self.v_b, self.window_depths)
        if np.isfinite(value):
            self._values.append(value)

    @property
    def n_samples(self) -> int:
        return len(self._values)

    def value(self) -> float:
        return float(np.mean(self._values)) if self._values else math.nan

    def reset(self) -> None:
        self._values = []

    def state(self) -> dict:
        return {"values": list(self._values)}

    def load_state(self, state: dict) -> None:
        self._values = [float(v) for v in state.get("values", [])]


# --------------------------------------------------------------------------- trajectories

def select_tracers(position, kind, y_wall_top, h, band, z_window, blade_z, L_z, species) -> np.ndarray:
    """Indices of ``species`` ("small", "large" or its code) particles with
    ``band[0] <= (y - y_wall_top)/h <= band[1]`` and streamwise distance
    from the blade (periodic, positive ahead) in ``[z_window[0], z_window[1]]``
    [m]."""
    position = as_positions(position)
    code = K.code(species)
    if code not in (K.SMALL, K.LARGE):
        raise ValueError(f"tracers are bed particles; got species {species!r}")
    y_rel = (position[:, 1] - y_wall_top) / h
    z_rel = relative_to_blade(position[:, 2], blade_z, L_z)
    chosen = ((np.asarray(kind) == code) & (y_rel >= band[0]) & (y_rel <= band[1])
              & (z_rel >= z_window[0]) & (z_rel <= z_window[1]))
    return np.nonzero(chosen)[0]


def band_tracers(position, kind, y_wall_top, h, bands, z_window, blade_z, L_z):
    """Tracers of both species in every band: ``(particle, species, band)``
    arrays (ordered by band, then species small then large, then index), as
    :func:`select_tracers` picks them."""
    chosen = [(idx, code, b) for b, band in enumerate(bands) for code in (K.SMALL, K.LARGE)
              for idx in [select_tracers(position, kind, y_wall_top, h, band, z_window, blade_z, L_z, code)]]
    particle = np.concatenate([c[0] for c in chosen]).astype(np.int64) if chosen else np.zeros(0, np.int64)
    species = np.concatenate([np.full(len(c[0]), c[1]) for c in chosen]).astype(np.int64) if chosen else particle
    band = np.concatenate([np.full(len(c[0]), c[2]) for c in chosen]).astype(np.int64) if chosen else particle
    return particle, species, band


def unwrap_periodic(z, L_z) -> np.ndarray:
    """Periodic coordinates sampled in time, ``z (T, ...)`` [m], unwrapped
    along axis 0: each sample-to-sample move is taken as its minimum image
    (valid while a particle moves less than ``L_z/2`` between samples). The
    first sample is kept as it is."""
    z = np.asarray(z, dtype=np.float64)
    if len(z) == 0:
        return z.copy()
    step = np.diff(z, axis=0)
    step -= L_z * np.round(step / L_z)
    return np.concatenate([z[:1], z[:1] + np.cumsum(step, axis=0)])


def trajectory_displacements(positions_over_time, idx, L_z, h_b):
    """Displacements from the first frame, normalised by the blade height.

    ``positions_over_time`` (T, n, 3) [m]; ``idx`` particle indices. z is
    unwrapped across the periodic boundary by taking each frame-to-frame
    move as the minimum image (valid while particles move less than L_z/2
    between frames). Returns ``((z - z0)/h_b, (y - y0)/h_b)``, each (T, len(idx)).
    """
    p = np.asarray(positions_over_time, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"positions_over_time must have shape (T, n, 3), got {p.shape}")
    p = p[:, np.asarray(idx, dtype=np.int64), :]
    z = unwrap_periodic(p[:, :, 2], L_z)
    dz = z - z[:1]
    dy = p[:, :, 1] - p[0, :, 1]
    return dz / h_b, dy / h_b

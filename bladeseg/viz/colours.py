"""How frames colour things: sphere colours by species, colour maps for speed
and vertical displacement, the background, text and marker colours."""
from __future__ import annotations

import numpy as np

from bladeseg import kinds as K

__all__ = ["SPECIES_RGB", "BACKGROUND_RGB", "AMBIENT", "TEXT_RGB", "MARKER_RGB", "COLOR_BY",
           "DEFAULT_COLORMAPS", "colormap_named", "particle_colours"]

#: Sphere colours by kind code (RGB in [0, 1]), as in the study: large blue,
#: small gold; the kinematic blade red and the bottom wall grey.
SPECIES_RGB = {
    K.SMALL: (0.96, 0.72, 0.10),
    K.LARGE: (0.13, 0.35, 0.85),
    K.WALL: (0.55, 0.55, 0.55),
    K.BLADE: (0.86, 0.08, 0.08),
}
BACKGROUND_RGB = (1.0, 1.0, 1.0)
#: Share of ambient light: a sphere's centre shows its exact colour and its
#: rim darkens to this fraction of it (the rest comes from a light at the eye).
AMBIENT = 0.5
TEXT_RGB = (25, 25, 25)
MARKER_RGB = (180, 20, 20)

COLOR_BY = ("species", "speed", "displacement")
DEFAULT_COLORMAPS = {"speed": "viridis", "displacement": "coolwarm"}


def colormap_named(name):
    """The matplotlib colour map of that name."""
    import matplotlib
    return matplotlib.colormaps[name]


def particle_colours(kind, color_by="species", velocity=None, displacement=None,
                     color_range=None, colormap=None):
    """(n, 3) RGB in [0, 1] and the legend that explains it.

    Kinematic spheres (wall, blade) keep their species colours in every mode,
    so the blade stays visible in speed and displacement maps.
    ``displacement``: (n,) vertical displacement or (n, 3) (its y is used).
    ``color_range``: (low, high) of the map; None picks it from the data
    (speed: 0 to the 99th percentile; displacement: symmetric, 99th
    percentile of |dy|). Fix it for movies so colours mean the same each frame.
    """
    kind = np.asarray(kind, dtype=np.int32)
    palette = np.array([SPECIES_RGB[c] for c in range(K.N_KINDS)])
    colours = palette[kind]
    if color_by == "species":
        present = [c for c in (K.LARGE, K.SMALL, K.BLADE, K.WALL) if np.any(kind == c)]
        return colours, dict(kind="species", entries=[(K.NAMES[c], SPECIES_RGB[c]) for c in present])
    bed = kind < K.FIRST_KINEMATIC
    if color_by == "speed":
        if velocity is None:
            raise ValueError("color_by='speed' needs velocity (n, 3)")
        values = np.linalg.norm(np.asarray(velocity, dtype=np.float64).reshape(-1, 3), axis=1)
        default = (0.0, float(np.percentile(values[bed], 99)) if bed.any() else 1.0)
        title, unit, factor = "speed", "m/s", 1.0
    elif color_by == "displacement":
        if displacement is None:
            raise ValueError("color_by='displacement' needs displacement ((n,) vertical or (n, 3))")
        d = np.asarray(displacement, dtype=np.float64)
        values = d[:, 1] if d.ndim == 2 else d.reshape(-1)
        top = float(np.percentile(np.abs(values[bed]), 99)) if bed.any() else 1.0
        default = (-top, top)
        title, unit, factor = "vertical displacement", "mm", 1e3
    else:
        raise ValueError(f"unknown color_by {color_by!r}; one of {COLOR_BY}")
    if len(values) != len(kind):
        raise ValueError(f"{color_by} values have {len(values)} entries for {len(kind)} particles")
    low, high = default if color_range is None else map(float, color_range)
    if not high > low:
        high = low + 1e-12
    cmap = colormap_named(colormap or DEFAULT_COLORMAPS[color_by])
    mapped = cmap(np.clip((values - low) / (high - low), 0.0, 1.0))[:, :3]
    colours = np.where(bed[:, None], mapped, colours)
    return colours, dict(kind="colorbar", title=title, cmap=cmap,
                         low=f"{low * factor:.3g}", high=f"{high * factor:.3g} {unit}")

"""Image flags: how many box lengths each particle has wrapped by in the
periodic x and z (y is bounded), counted by the step kernel when the engine's
``images`` switch is on (:class:`bladeseg.effects.Effects`; a scene turns it
on with ``run.dump_every``). The unwrapped position is
``position + image * (L_x, L_y, L_z)``, continuous from step to step.

The counter is part of the engine's state (``state.image`` in
:meth:`~bladeseg.engine.Engine.state_dict`), so a resumed run continues its
count exactly.
"""
from __future__ import annotations

import numpy as np

__all__ = ["image_flags", "reset_image_flags"]


def _require(engine):
    if not engine.state.images:
        raise ValueError("this engine counts no periodic wraps: build it with Effects(images=True)")


def image_flags(engine) -> np.ndarray:
    """``(n, 3)`` int64 image flags in original (tag) order (the y column is 0)."""
    _require(engine)
    s = engine.state
    return s.image.to_numpy()[np.argsort(s.tag.to_numpy())].astype(np.int64)


def reset_image_flags(engine) -> None:
    """Count wraps from the current step on (every flag 0)."""
    _require(engine)
    engine.state.image.fill(0)

"""The DEM engine: Taichi fields that own the particle state, the neighbour
rows and the step; the kernels it launches live in :mod:`bladeseg.kernels`."""
from bladeseg.engine.core import Engine
from bladeseg.errors import CapacityError, InvalidStateError

__all__ = ["Engine", "InvalidStateError", "CapacityError"]

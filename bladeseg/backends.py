"""Backend and precision names, in a module that does not import Taichi (the
scene checks and the command line need them before any runtime starts)."""
ARCHES = ("cpu", "cuda", "vulkan", "metal", "gpu")
"""Taichi backends bladeseg can start (``gpu``: Taichi picks one)."""
PRECISIONS = ("f64", "f32")
"""Floating-point precision of velocities, forces and history (positions are always f64)."""

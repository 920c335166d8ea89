"""Named status bits of the step kernel (after JAX-MD's
``partition.PartitionErrorCode``): the kernel ORs them into ``s.status``; the
host reads the word back and turns it into :class:`StepStatus` flags, whose
``str`` names the bits that are set.

This module does not import Taichi: the kernels use the plain ``int`` values
below (compile-time constants), the host the flag type.
"""
import enum


class StepStatus(enum.IntFlag):
    """What a step reported. ``NEEDS_REBUILD``: some particle moved more than
    half the skin since the last neighbour rebuild. ``INVALID_STATE``: a NaN or
    infinity, or a particle outside ``0 <= y <= ly`` (``s.bad_index`` names the
    lowest such particle)."""
    OK = 0
    NEEDS_REBUILD = 1
    INVALID_STATE = 2

    def describe(self) -> str:
        """The names of the bits that are set (``"OK"`` for none)."""
        names = [bit.name for bit in type(self) if bit.value and bit in self]
        return "|".join(names) if names else "OK"


NEEDS_REBUILD = int(StepStatus.NEEDS_REBUILD)
INVALID_STATE = int(StepStatus.INVALID_STATE)

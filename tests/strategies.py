"""Hypothesis settings and strategies the property-based tests share.

Every property test runs under the ``bladeseg`` profile: no deadline (the
first example of a module pays for the Taichi compilation), no example
database (nothing is written into the working tree), derandomised (a run of
the suite sees the same examples every time, so a failure reproduces) and
without shrinking (a failure reports the example it found at once; shrinking
an example through the engine can take minutes). ``BLADESEG_HYPOTHESIS=explore``
draws fresh random examples, five times as many, and shrinks what fails, for
a longer search by hand::

    BLADESEG_HYPOTHESIS=explore python3 -m pytest -q tests/engine/contact_property_test.py
"""
import os

import numpy as np
from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st

settings.register_profile("bladeseg", deadline=None, database=None, derandomize=True, print_blob=True,
                          phases=(Phase.explicit, Phase.reuse, Phase.generate),
                          suppress_health_check=(HealthCheck.too_slow, HealthCheck.function_scoped_fixture))
settings.register_profile("explore", parent=settings.get_profile("bladeseg"), derandomize=False,
                          phases=tuple(Phase))
settings.load_profile("explore" if os.environ.get("BLADESEG_HYPOTHESIS") == "explore" else "bladeseg")

EXPLORE = 5 if os.environ.get("BLADESEG_HYPOTHESIS") == "explore" else 1


def examples(n: int) -> int:
    """``n`` examples, or five times as many when exploring."""
    return n * EXPLORE


def unit_vectors():
    """Unit 3-vectors, roughly uniform over the sphere (from a cube, rejecting
    the corners' excess and the near-zero vectors that have no direction)."""
    cube = st.tuples(*[st.floats(-1.0, 1.0)] * 3).map(np.array)
    return cube.filter(lambda v: 0.1 < np.linalg.norm(v) <= 1.0).map(lambda v: v / np.linalg.norm(v))


def vectors(bound: float):
    """3-vectors with components in [-bound, bound]."""
    return st.tuples(*[st.floats(-bound, bound)] * 3).map(np.array)


def rotations():
    """Proper rotation matrices, from unit quaternions."""
    quaternion = st.tuples(*[st.floats(-1.0, 1.0)] * 4).map(np.array).filter(
        lambda q: 0.1 < np.linalg.norm(q) <= 1.0)

    def matrix(q):
        w, x, y, z = q / np.linalg.norm(q)
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return quaternion.map(matrix)

"""Synthetic beds shared by the analysis tests."""
import numpy as np
import pytest

from bladeseg import kinds as K

Y_WALL = 0.013  # the tests' wall-top height [m]


def build_cubic_lattice(r, nx, nz, n_layers, a=None, y0=Y_WALL, kind=K.SMALL):
    """Simple cubic lattice of spheres of radius ``r`` [m], ``nx`` x ``nz`` columns
    of ``n_layers`` touching spheres standing on ``y0`` (spacing ``a``, default 2r)."""
    a = 2 * r if a is None else a
    ix, iz, iy = np.meshgrid(np.arange(nx), np.arange(nz), np.arange(n_layers), indexing="ij")
    p = np.stack([(ix.ravel() + 0.5) * a, y0 + r + iy.ravel() * 2 * r, (iz.ravel() + 0.5) * a], axis=1)
    return p, np.full(len(p), r), np.full(len(p), kind, dtype=np.int32)


@pytest.fixture
def cubic_lattice():
    """:func:`build_cubic_lattice`."""
    return build_cubic_lattice

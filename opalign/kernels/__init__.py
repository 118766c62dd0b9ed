"""Compiled geometry kernels: Numba + numpy only (no torch, no open3d: a test pins this; a
nearest-point grid is built once by scipy's distance transform, imported when one is built).

Point clouds are float32 C-contiguous ``(B, N, 3)`` batches (the wrappers convert and check,
raising :class:`opalign.errors.ShapeError`), except in :mod:`.cells` and :mod:`.moments`,
which take one float64 ``(N, 3)`` cloud of a whole scan; kernels return indices and distances,
never gradients: :mod:`opalign.ops` gathers and differentiates in torch.

Threads: the parallel kernels use Numba's threads (``numba.set_num_threads``). On cores shared
with other busy processes OpenMP's spin-waiting makes them many times slower: the command line
sets ``OMP_WAIT_POLICY=PASSIVE`` (:func:`opalign.runtime.quiet_runtime`), and a script may too,
before torch or numba loads the OpenMP runtime.
"""

from .anchors import select_anchor
from .grid import NearestGrid
from .group import anchor_permutation, cayley_table, icosahedral_rotations, inverse_table
from .joints import (
    chordal_mean,
    joint_alignment,
    part_aligned_cloud,
    prismatic_translation,
    rodrigues,
    rotation_between,
    rotation_exp,
    rotation_log,
    slerp,
)
from .knn import knn
from .nn import farthest_point_sample, nearest_neighbour

__all__ = [
    "NearestGrid",
    "anchor_permutation",
    "cayley_table",
    "chordal_mean",
    "farthest_point_sample",
    "icosahedral_rotations",
    "inverse_table",
    "joint_alignment",
    "knn",
    "nearest_neighbour",
    "part_aligned_cloud",
    "prismatic_translation",
    "rodrigues",
    "rotation_between",
    "rotation_exp",
    "rotation_log",
    "select_anchor",
    "slerp",
]

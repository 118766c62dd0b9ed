"""Exact nearest reference point for many queries, by a uniform cell grid (Numba, float64).

Giving each of a full scan's 40-80 thousand points the label of its nearest sampled point is
the one step of predict whose cost grows with the scan. The reference points (a sample of about
a thousand) are bucketed into cubic cells, about one per point where they cover a surface; a
query visits the cells in rings of growing Chebyshev radius r around its own and stops once the
best distance found is below (r + inset) h, h the cell side and inset h the query's distance to
its own cell's nearest face: every point of ring r + 1 or beyond is at least that far. A query
of the scan lies within a sample spacing of its nearest sample, so it mostly stops after its own
cell or the first ring; one far outside the grid is answered by a plain scan. The answer is
exact (ties go to the smaller reference index), unlike the articulation search's
:class:`opalign.kernels.NearestGrid`, whose lookups are approximate.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..errors import ShapeError
from . import _checks

__all__ = ["nearest_reference"]


@njit(cache=True)
def _bucket(points, origin, inv_cell, dims):
    """(order, start): reference rows sorted by cell, and each cell's first position in order
    (start[c]..start[c + 1]); cells numbered (i * dims[1] + j) * dims[2] + k."""
    m = points.shape[0]
    cell = np.empty(m, dtype=np.int64)
    for p in range(m):
        i = min(int((points[p, 0] - origin[0]) * inv_cell), dims[0] - 1)
        j = min(int((points[p, 1] - origin[1]) * inv_cell), dims[1] - 1)
        k = min(int((points[p, 2] - origin[2]) * inv_cell), dims[2] - 1)
        cell[p] = (i * dims[1] + j) * dims[2] + k
    order = np.argsort(cell, kind="mergesort")
    start = np.zeros(dims[0] * dims[1] * dims[2] + 1, dtype=np.int64)
    for p in range(m):
        start[cell[p] + 1] += 1
    for c in range(start.shape[0] - 1):
        start[c + 1] += start[c]
    return order, start


#: A query farther than this many cells from the grid is answered by a plain scan of the
#: reference points: rings that far out would each cross the whole grid (and its cell index
#: could pass an int64).
_FAR_CELLS = 64.0
# No row yet: larger than any, so that the first point, even at an overflowed (infinite)
# distance, is taken.
_NONE = np.int64(1) << 62


@njit(cache=True)
def _scan_all(qx, qy, qz, by_cell, order):
    """The nearest reference row of one query by brute force, ties to the smaller row."""
    best_d, best_j = np.inf, _NONE
    for s in range(by_cell.shape[0]):
        dx, dy, dz = by_cell[s, 0] - qx, by_cell[s, 1] - qy, by_cell[s, 2] - qz
        d = dx * dx + dy * dy + dz * dz
        if d < best_d or (d == best_d and order[s] < best_j):
            best_d, best_j = d, order[s]
    return best_j


@njit(parallel=True, cache=True)
def _nearest(queries, by_cell, order, start, origin, cell, d0, d1, d2):
    """by_cell (M, 3): the reference points in cell order, order their rows, start the cells'
    first positions (:func:`_bucket`); d0, d1, d2 the grid's cells per axis."""
    n = queries.shape[0]
    inv_cell = 1.0 / cell
    out = np.empty(n, dtype=np.int64)
    for q in prange(n):
        qx, qy, qz = queries[q, 0], queries[q, 1], queries[q, 2]
        fi, fj, fk = (qx - origin[0]) * inv_cell, (qy - origin[1]) * inv_cell, (qz - origin[2]) * inv_cell
        if max(-fi, fi - d0, -fj, fj - d1, -fk, fk - d2) > _FAR_CELLS:
            out[q] = _scan_all(qx, qy, qz, by_cell, order)
            continue
        ci, cj, ck = int(np.floor(fi)), int(np.floor(fj)), int(np.floor(fk))
        # After ring r every unvisited point is at least (r + inset) h away, inset the query's
        # distance to its own cell's nearest face, in cells.
        inset = min(fi - ci, ci + 1 - fi, fj - cj, cj + 1 - fj, fk - ck, ck + 1 - fk)
        # The rings before the first hold no cell of the grid, and none is left beyond the last.
        first = max(0, -ci, ci - d0 + 1, -cj, cj - d1 + 1, -ck, ck - d2 + 1)
        last = max(abs(ci), abs(ci - d0 + 1), abs(cj), abs(cj - d1 + 1), abs(ck), abs(ck - d2 + 1))
        best_d, best_j = np.inf, _NONE
        for r in range(first, last + 1):
            for i in range(max(ci - r, 0), min(ci + r, d0 - 1) + 1):
                for j in range(max(cj - r, 0), min(cj + r, d1 - 1) + 1):
                    on_ring = abs(i - ci) == r or abs(j - cj) == r
                    k0, k1 = max(ck - r, 0), min(ck + r, d2 - 1)
                    # Inside the ring's cube along i and j (so r >= 1), only its two faces along k
                    # are new.
                    for k in range(k0, k1 + 1) if on_ring else range(ck - r, k1 + 1, 2 * r):
                        if k < 0:
                            continue
                        c = (i * d1 + j) * d2 + k
                        for s in range(start[c], start[c + 1]):
                            dx, dy, dz = by_cell[s, 0] - qx, by_cell[s, 1] - qy, by_cell[s, 2] - qz
                            d = dx * dx + dy * dy + dz * dz
                            if d < best_d or (d == best_d and order[s] < best_j):
                                best_d, best_j = d, order[s]
            # Strictly nearer: an unvisited point at exactly that distance may hold a smaller row.
            if best_j != _NONE and best_d < ((r + inset) * cell) ** 2:
                break
        out[q] = best_j
    return out


def nearest_reference(queries, points) -> np.ndarray:
    """(N,) int64: the row of ``points`` (M, 3), M >= 1, nearest to each of ``queries`` (N, 3),
    ties to the smaller row; both converted to float64, every coordinate finite.

    The cells are sized for points on surfaces (:func:`_cell_side`); any cloud gets exact
    answers, only slower where that guess is far off.
    """
    queries = _checks.float_array("queries", queries, np.float64)
    points = _checks.float_array("points", points, np.float64)
    if queries.ndim != 2 or queries.shape[1] != 3:
        raise ShapeError("queries", "(N, 3)", queries.shape)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 1:
        raise ShapeError("points", "(M, 3) with M >= 1", points.shape)
    low, high = points.min(axis=0), points.max(axis=0)
    extent = high - low
    cell = _cell_side(extent, points.shape[0])
    dims = np.floor(extent / cell).astype(np.int64) + 1
    order, start = _bucket(points, low, 1.0 / cell, dims)
    return _nearest(queries, np.ascontiguousarray(points[order]), order, start, low, cell, *(int(d) for d in dims))


def _cell_side(extent: np.ndarray, m: int) -> float:
    """The cell side for m reference points whose bounding box has sides ``extent`` (3,): about
    one point per occupied cell where they cover a surface as large as the box's two longest
    sides span (a scan's sample does), widened until the grid holds at most 64 m cells."""
    longest, middle = np.sort(extent)[::-1][:2]
    if longest == 0.0:
        return 1.0
    cell = float(np.sqrt(longest * max(middle, longest / 20.0) / m))
    while np.prod(np.floor(extent / cell) + 1) > 64 * m:
        cell *= 1.25
    return cell

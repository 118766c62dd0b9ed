"""Nearest template point by grid lookup, and the articulation search's costs (Numba, float32).

A nearest-point grid (:class:`NearestGrid`) covers a template cloud's bounding box (plus a
margin) with cubic cells of side ``cell``; ``nearest[i, j, k]`` is the index of a template point
near the centre of cell (i, j, k). A query is clamped into the
grid and answered by its cell's point, in constant time: for a query inside the grid whose true
nearest template point is at distance d*, the answer lies at a distance d with
d* <= d <= d* + 2 sqrt(3) cell (cell centre to query, and each cell's point to its centre, at
most half a diagonal each, twice). The articulation search evaluates thousands of candidate
motions of one part per cloud, which a brute-force or tree search could not do within a
prediction's budget.

Cost of a candidate k (rotation R_k, offset o_k) of the query rows q_i:
``sum_i 1 - exp(-min(floor_i, |R_k q_i + o_k - y_ik|^2) / tau^2)``, y_ik the grid's answer for
the moved row and floor_i the squared distance of row i to the other parts (the row goes to
whichever part explains it better); a truncated chamfer term, as the object-level DCD is.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..errors import BadInputError, ShapeError
from . import _checks


@njit(cache=True, fastmath=True)
def _lookup(px, py, pz, origin, inv_cell, nearest):
    """Grid answer (template row index) for one point, clamped into the grid."""
    nx, ny, nz = nearest.shape
    i = min(max(int(np.floor((px - origin[0]) * inv_cell)), 0), nx - 1)
    j = min(max(int(np.floor((py - origin[1]) * inv_cell)), 0), ny - 1)
    k = min(max(int(np.floor((pz - origin[2]) * inv_cell)), 0), nz - 1)
    return nearest[i, j, k]


@njit(parallel=True, cache=True, fastmath=True)
def _grid_nearest(queries, origin, inv_cell, nearest, points):
    n = queries.shape[0]
    idx = np.empty(n, dtype=np.int64)
    sqdist = np.empty(n, dtype=np.float32)
    for i in prange(n):
        px, py, pz = queries[i, 0], queries[i, 1], queries[i, 2]
        j = _lookup(px, py, pz, origin, inv_cell, nearest)
        dx, dy, dz = points[j, 0] - px, points[j, 1] - py, points[j, 2] - pz
        idx[i] = j
        sqdist[i] = dx * dx + dy * dy + dz * dz
    return idx, sqdist


@njit(parallel=True, cache=True, fastmath=True)
def _motion_costs(queries, floor, rotations, offsets, origin, inv_cell, nearest, points, inv_tau2):
    n = queries.shape[0]
    out = np.empty(rotations.shape[0], dtype=np.float64)
    for k in prange(rotations.shape[0]):
        r = rotations[k]
        o = offsets[k]
        total = 0.0
        for i in range(n):
            qx, qy, qz = queries[i, 0], queries[i, 1], queries[i, 2]
            px = r[0, 0] * qx + r[0, 1] * qy + r[0, 2] * qz + o[0]
            py = r[1, 0] * qx + r[1, 1] * qy + r[1, 2] * qz + o[1]
            pz = r[2, 0] * qx + r[2, 1] * qy + r[2, 2] * qz + o[2]
            j = _lookup(px, py, pz, origin, inv_cell, nearest)
            dx, dy, dz = points[j, 0] - px, points[j, 1] - py, points[j, 2] - pz
            d2 = min(dx * dx + dy * dy + dz * dz, floor[i])
            total += 1.0 - np.exp(-d2 * inv_tau2)
        out[k] = total
    return out


@njit(parallel=True, cache=True, fastmath=True)
def _pair_costs(floor, d_a, d_b, inv_tau2):
    n = floor.shape[0]
    # 1 - exp(-min(f, a, b) / tau^2) = 1 - max(exp(-f / tau^2), ...): the exponentials once each.
    e_f = np.exp(-floor.astype(np.float64) * inv_tau2)
    e_a = np.exp(-d_a.astype(np.float64) * inv_tau2)
    e_b = np.exp(-d_b.astype(np.float64) * inv_tau2)
    out = np.empty((d_a.shape[0], d_b.shape[0]), dtype=np.float64)
    for a in prange(d_a.shape[0]):
        for b in range(d_b.shape[0]):
            total = 0.0
            for i in range(n):
                total += 1.0 - max(e_f[i], e_a[a, i], e_b[b, i])
            out[a, b] = total
    return out


def pair_costs(floor, sqdist_a, sqdist_b, tau: float) -> np.ndarray:
    """(A, B) float64: the truncated chamfer cost (module docstring) of each pair of a candidate
    of one part and a candidate of another, every query row going to whichever explains it best:
    ``sum_i 1 - exp(-min(floor_i, sqdist_a[a, i], sqdist_b[b, i]) / tau^2)``. floor (n,) squared
    distances to the other parts (inf: none); sqdist_a (A, n), sqdist_b (B, n) each candidate's
    squared distances, all non-negative; tau > 0."""
    floor = _checks.squared_distances("floor", floor, (None,))
    n = floor.shape[0]
    arrays = [_checks.squared_distances(name, d, (None, n)) for name, d in (("sqdist_a", sqdist_a),
                                                                              ("sqdist_b", sqdist_b))]
    if not (np.isfinite(tau) and tau > 0):
        raise BadInputError(f"tau must be a positive length, not {tau}")
    return _pair_costs(floor, *arrays, np.float32(1.0 / (tau * tau)))


class NearestGrid:
    """A nearest-point grid over points (M, 3): cells of side ``cell`` over the points' box
    widened by ``margin`` on every side, each holding the point of the occupied cell nearest to
    it (an exact Euclidean distance transform of the occupied cells). Built and checked once,
    so that a query pays for its lookups only.
    """

    def __init__(self, points, cell: float, margin: float = 0.0):
        from scipy import ndimage

        self.points = _checks.points("points", points)
        if not (np.isfinite(cell) and cell > 0):
            raise BadInputError(f"cell must be a positive length, not {cell}")
        if not (np.isfinite(margin) and margin >= 0):
            raise BadInputError(f"margin must be a non-negative length, not {margin}")
        self.cell = float(cell)
        self.origin = (self.points.min(axis=0) - np.float32(margin)).astype(np.float32)
        shape = np.floor((self.points.max(axis=0) + margin - self.origin) / cell).astype(np.int64) + 1
        cells = np.minimum(np.floor((self.points - self.origin) / cell).astype(np.int64), shape - 1)
        owner = np.full(tuple(shape), -1, dtype=np.int32)
        owner[cells[:, 0], cells[:, 1], cells[:, 2]] = np.arange(len(self.points), dtype=np.int32)
        inds = ndimage.distance_transform_edt(owner < 0, return_distances=False, return_indices=True)
        self.nearest = np.ascontiguousarray(owner[inds[0], inds[1], inds[2]])
        self._inv_cell = np.float32(1.0 / self.cell)

    def query(self, queries) -> tuple[np.ndarray, np.ndarray]:
        """(idx (n,) int64, sqdist (n,) float32): each query's (n, 3) grid answer among the points
        and its squared distance to it."""
        queries = _checks.points("queries", queries)
        return _grid_nearest(queries, self.origin, self._inv_cell, self.nearest, self.points)

    def motion_costs(self, queries, floor, rotations, offsets, tau: float) -> np.ndarray:
        """(K,) float64: the truncated chamfer cost (module docstring) of each of K candidate
        motions. queries (n, 3); floor (n,) squared distances to the other parts (inf: none);
        rotations (K, 3, 3); offsets (K, 3); tau > 0 the cost's length scale."""
        queries = _checks.points("queries", queries)
        floor = _checks.squared_distances("floor", floor, (queries.shape[0],))
        rotations = _checks.float_array("rotations", rotations)
        offsets = _checks.float_array("offsets", offsets)
        if rotations.ndim != 3 or rotations.shape[1:] != (3, 3):
            raise ShapeError("rotations", "(K, 3, 3)", rotations.shape)
        if offsets.shape != (rotations.shape[0], 3):
            raise ShapeError("offsets", f"({rotations.shape[0]}, 3)", offsets.shape)
        if not (np.isfinite(tau) and tau > 0):
            raise BadInputError(f"tau must be a positive length, not {tau}")
        return _motion_costs(queries, floor, rotations, offsets, self.origin, self._inv_cell, self.nearest,
                             self.points, np.float32(1.0 / (tau * tau)))


__all__ = ["NearestGrid", "pair_costs"]

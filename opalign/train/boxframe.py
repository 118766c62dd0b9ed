"""The box frame: snap a predicted object frame onto the faces a box-shaped object shows.

A drawer's cabinet, a safe, an oven, a washer or a suitcase is bounded by flat faces at right
angles, each facing along an axis of the category's canonical frame. The network's frame of
such an object is often off by tens of degrees (docs/limitations.md); its visible faces are not:
their surface normals, estimated from each point's nearest neighbours, fix the canonical axes
up to the box's own turns (the 24 rotations of a cube, :mod:`opalign.train.views`, tell those
apart). :func:`align_to_faces` moves the frame to the nearest one that the normals support:
each flat point's normal is paired with the frame axis nearest to it (within
:data:`FACE_CONE_DEG`), and the rotation that best carries the paired axes onto the normals is
solved in closed form, then paired again, a few times.

A face seen alone leaves the turn about its own normal free; a weak pull towards the starting
frame (:data:`START_WEIGHT`) keeps that turn where the network put it. The calibration keeps the
box frame only where instance-grouped cross-validation says it lowers the rotation error
(:mod:`opalign.train.calibrate`): a scissors' blades have no faces at right angles.

Column vectors: R (3, 3) maps canonical to scan frame, x = R q + t.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError

__all__ = ["FACE_CONE_DEG", "FLATNESS_MAX", "NORMAL_NEIGHBOURS", "NORMAL_POINTS", "align_to_faces", "normal_rows",
           "surface_normals"]

#: Neighbours of each point whose covariance gives its normal (of a 1024-point cloud), and the
#: points whose normals are estimated (an even subset: the faces need no more).
NORMAL_NEIGHBOURS, NORMAL_POINTS = 16, 256
#: A point is on a face where its neighbourhood's smallest covariance eigenvalue is at most this
#: share of their sum (0 on a plane, 1/3 for isotropic scatter); edges, handles and noise are left out.
FLATNESS_MAX = 0.05
#: A normal pairs with the frame axis within this angle of it; others (a door opened part way,
#: a rounded edge) do not pull.
FACE_CONE_DEG = 30.0
#: Pairing rounds; the pairing is usually settled after two or three.
ROUNDS = 10
#: The starting frame's pull, as a share of the paired normals' count.
START_WEIGHT = 0.01


def normal_rows(n: int, num: int = NORMAL_POINTS) -> np.ndarray:
    """(min(n, num),) int64: the even subset of n points whose normals :func:`surface_normals`
    estimates, ascending."""
    return np.unique(np.linspace(0, n - 1, min(n, num)).astype(np.int64))


def surface_normals(points: np.ndarray, k: int = NORMAL_NEIGHBOURS, num: int = NORMAL_POINTS
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(normals (m, 3) float64 unit, unsigned; flatness (m,) float64 in [0, 1/3]) at an even
    subset of m = min(n, num) of the points (n, 3), n > k: each normal is the smallest-eigenvalue
    eigenvector of the covariance of the point and its k nearest neighbours among all the
    points, its flatness that eigenvalue over their sum."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] <= k:
        raise ShapeError("points", f"(n, 3) with n > {k}", points.shape)
    rows = normal_rows(len(points), num)
    # The point itself is its own nearest neighbour (distance 0), so k + 1.
    _, idx = cKDTree(points).query(points[rows], k + 1)
    hood = points[idx]
    hood -= hood.mean(axis=1, keepdims=True)
    values, vectors = np.linalg.eigh(np.swapaxes(hood, 1, 2) @ hood)
    flatness = values[:, 0] / np.maximum(values.sum(axis=1), 1e-300)
    return vectors[:, :, 0], np.clip(flatness, 0.0, 1.0 / 3.0)


def align_to_faces(R: np.ndarray, normals: np.ndarray, flatness: np.ndarray) -> np.ndarray:
    """(3, 3) float64: the frame nearest to R (3, 3) whose axes the flat points' normals
    (normals (n, 3) unit, flatness (n,), :func:`surface_normals`) lie along (module docstring);
    R itself where no normal pairs with an axis."""
    R = np.asarray(R, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)[np.asarray(flatness) <= FLATNESS_MAX]
    start = R
    cos_cone = np.cos(np.radians(FACE_CONE_DEG))
    paired = None
    for _ in range(ROUNDS):
        c = n @ R  # each normal in the frame's axes
        axis = np.argmax(np.abs(c), axis=1)
        along = c[np.arange(len(c)), axis]
        close = np.abs(along) >= cos_cone
        if not close.any():
            return R
        # Each normal's signed axis (0 unpaired); the same pairing again gives the same frame.
        pairing = np.where(close, (axis + 1) * np.sign(along), 0)
        if paired is not None and np.array_equal(pairing, paired):
            break
        paired = pairing
        targets = np.zeros((int(close.sum()), 3))
        targets[np.arange(len(targets)), axis[close]] = np.sign(along[close])
        # Maximise sum n_i . R e_i + w tr(R^T R_start): the orthogonal Procrustes solution.
        M = n[close].T @ targets + START_WEIGHT * len(targets) * start
        u, _, vt = np.linalg.svd(M)
        R = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    return R

"""The box frame: the object frame a box-shaped object's visible faces fix, up to the box's turns.

A drawer's cabinet, a safe, an oven, a washer or a suitcase is bounded by flat faces at right
angles, each facing along an axis of the category's canonical frame. The network's frame of
such an object is often off by tens of degrees (docs/dev/limitations-0.1.md); its visible faces are not:
their surface normals, estimated from each point's nearest neighbours, fix the canonical axes
up to the box's own turns (the 24 rotations of a cube, :mod:`opalign.inference.viewpoint`, tell those
apart). :func:`align_to_faces` finds that frame from the normals alone, the predicted frame only
saying where to start and which of the 24 turns to return:

- the up axis (canonical +y, SPEC section 1): starting from the predicted frame's, the axis
  that the flat points' normals lie along or across, each within a cone (:data:`UP_CONES_DEG`,
  narrowing): the top eigenvector of the along normals' scatter less the across normals';
- the turn about it: the across normals' directions about the up axis, taken modulo a quarter
  turn, gather where the box's side faces point, and the densest direction
  (:data:`YAW_WIDTH_DEG`) sets the other two axes.

Where a part's face is seen larger than the box's (a safe's door wide open), the densest
direction is the part's. :func:`face_frames` offers the frame of the next densest direction
too, and the view prior's turn classifier may choose among both frames' turns
(:mod:`opalign.inference.viewpoint`).

A part moving about the vertical (a safe's or a washer's door) leaves the up axis alone and
shows its faces at its own angle about it; where the box's faces are most of what is seen, the
densest direction is the box's. The earlier way, pairing each normal with the frame axis
nearest to it within 30 degrees and solving for the frame, was pulled by such a door and could
not move a frame more than 30 degrees off: on 50 of the shipped safe's test scans, its frame was
10.6 degrees from every turn of the true one in the median, this frame 4.3 (though 30 % of them
stay more than 20 degrees off, docs/dev/limitations-0.1.md). Where no face lies along or across the up
axis, it stays the predicted frame's, and where none lies across it, the turn about it too. The
calibration keeps the box frame only where instance-grouped cross-validation says it lowers the
rotation error (:mod:`opalign.calibrate`): a scissors' blades have no faces at right
angles.

Column vectors: R (3, 3) maps canonical to scan frame, x = R q + t.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ShapeError

__all__ = ["FLATNESS_MAX", "NORMAL_NEIGHBOURS", "NORMAL_POINTS", "SIDE_SEPARATION_DEG", "TURNS", "UP_CONES_DEG",
           "YAW_WIDTH_DEG", "align_to_faces", "face_frames", "normal_rows", "surface_normals"]

#: (24, 3, 3) float64: the rotations of the cube onto itself (the box's turns), the identity first.
TURNS = Rotation.create_group("O").as_matrix()
TURNS = TURNS[np.argsort(-np.trace(TURNS, axis1=1, axis2=2), kind="stable")]
#: Neighbours of each point whose covariance gives its normal (of a 1024-point cloud), and the
#: points whose normals are estimated (an even subset: the faces need no more).
NORMAL_NEIGHBOURS, NORMAL_POINTS = 16, 256
#: A point is on a face where its neighbourhood's smallest covariance eigenvalue is at most this
#: share of their sum (0 on a plane, 1/3 for isotropic scatter); edges, handles and noise are left out.
FLATNESS_MAX = 0.05
#: The cones (degrees) within which a normal lies along or across the up axis, one per round of
#: its refinement: wide first, to reach the faces from a predicted frame tens of degrees off,
#: then narrow, so a door or a bevel partly turned does not pull.
UP_CONES_DEG = (40.0, 20.0, 15.0, 15.0, 15.0)
#: The width (degrees) of the kernel over the side faces' directions about the up axis: about
#: how far the normals of one face scatter.
YAW_WIDTH_DEG = 6.0
#: The directions about the up axis the density is evaluated at (a quarter turn's, modulo which
#: the side faces repeat, in steps of 0.25 degrees).
YAW_STEPS = 360
#: The next densest side direction is the densest peak of the density at least this far (degrees,
#: modulo a quarter turn) from the densest: nearer, it is the same face's scatter.
SIDE_SEPARATION_DEG = 10.0
#: The predicted up axis's pull in the refinement, as a share of the normals' count: it settles
#: the up axis where the faces leave it free (one face seen alone).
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


def _up_axis(normals: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(3,) float64 unit: the up axis the flat normals (m, 3) support, refined from ``up`` (3,)
    unit (module docstring), on ``up``'s side."""
    for cone in np.radians(UP_CONES_DEG):
        c = normals @ up
        along, across = normals[np.abs(c) >= np.cos(cone)], normals[np.abs(c) <= np.sin(cone)]
        scatter = along.T @ along - across.T @ across + START_WEIGHT * len(normals) * np.outer(up, up)
        axis = np.linalg.eigh(scatter)[1][:, -1]
        up = axis if axis @ up >= 0 else -axis
    return up


def _side_directions(normals: np.ndarray, up: np.ndarray, x: np.ndarray, count: int) -> list[np.ndarray]:
    """[(3,) float64 unit, across ``up`` (3,) unit]: the densest direction of the flat normals
    (m, 3) across the up axis, modulo a quarter turn about it, then, where ``count`` is 2 and
    there is one, the next densest (:data:`SIDE_SEPARATION_DEG`); [``x``] ((3,) unit across
    ``up``) where no normal lies across it."""
    across = normals[np.abs(normals @ up) <= np.sin(np.radians(UP_CONES_DEG[-1]))]
    if len(across) == 0:
        return [x]
    y = np.cross(up, x)
    # Four times the angle about the up axis: a box's four sides fall on one direction.
    angles = 4.0 * np.arctan2(across @ y, across @ x)
    grid = np.arange(YAW_STEPS) * (2.0 * np.pi / YAW_STEPS)
    kappa = 1.0 / np.radians(4.0 * YAW_WIDTH_DEG) ** 2
    density = np.exp(kappa * (np.cos(grid[:, None] - angles[None, :]) - 1.0)).sum(axis=1)
    peaks = np.flatnonzero((density >= np.roll(density, 1)) & (density >= np.roll(density, -1)))
    peaks = peaks[np.argsort(-density[peaks], kind="stable")]
    # Separations as angles about the up axis (a quarter of the grid's), modulo a quarter turn.
    apart = np.abs((grid[peaks] - grid[peaks[0]] + np.pi) % (2.0 * np.pi) - np.pi) / 4.0
    chosen = [peaks[0]] + ([] if count < 2 else list(peaks[apart >= np.radians(SIDE_SEPARATION_DEG)][:1]))
    return [np.cos(grid[k] / 4.0) * x + np.sin(grid[k] / 4.0) * y for k in chosen]


def face_frames(R: np.ndarray, normals: np.ndarray, flatness: np.ndarray, count: int = 1) -> list[np.ndarray]:
    """[(3, 3) float64]: of the frames whose axes the flat points' normals (normals (n, 3)
    unit, flatness (n,), :func:`surface_normals`) lie along (module docstring), the one nearest
    to R (3, 3), a proper rotation; with ``count`` 2, then that of the next densest side
    direction, where there is one; [R] itself where no flat normal lies along or across its up
    axis (canonical +y)."""
    R = np.asarray(R, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)[np.asarray(flatness) <= FLATNESS_MAX]
    c = np.abs(n @ R[:, 1])
    if not ((c >= np.cos(np.radians(UP_CONES_DEG[0]))) | (c <= np.sin(np.radians(UP_CONES_DEG[0])))).any():
        return [R]
    up = _up_axis(n, R[:, 1])
    x = R[:, 0] - (R[:, 0] @ up) * up  # the predicted frame's x, across the up axis
    frames = []
    for side in _side_directions(n, up, x / np.linalg.norm(x), count):
        turned = np.stack([side, up, np.cross(side, up)], axis=1) @ TURNS
        frames.append(turned[int(np.argmax(np.einsum("kij,ij->k", turned, R)))])
    return frames


def align_to_faces(R: np.ndarray, normals: np.ndarray, flatness: np.ndarray) -> np.ndarray:
    """(3, 3) float64: the first of :func:`face_frames`, that of the densest side direction."""
    return face_frames(R, normals, flatness)[0]

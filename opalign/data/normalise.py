"""The network frame, deterministic point sampling, and labels back on every input point.

The network frame (DESIGN.md, data flow) is the scan frame centred on the points' mean and
scaled so that the mean distance to that centre is 0.5: ``x = s x_n + c`` for a point ``x`` in
the scan frame (metres) and ``x_n`` in the network frame. Canonical points scale the same way,
``q = s q_n``, so a pose ``x_n = R q_n + t_n`` in the network frame is ``x = R q + (s t_n + c)``
in the scan frame: rotations and joint directions are unchanged, translations and pivots map
like points, prismatic states (metres) scale by ``s`` and revolute states (radians) do not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..categories import JOINT_TYPES, PRISMATIC
from ..errors import BadInputError, ShapeError
from ..kernels.cells import nearest_reference

__all__ = ["Normalisation", "sample_indices", "propagate_labels"]

#: Mean distance of the normalised points to their centre (DESIGN.md; the paper's code too).
MEAN_RADIUS = 0.5

# Rows handled at once by the chunked loops below: bounded memory for clouds of any size.
_CHUNK = 1 << 18

# numpy's Generator.hypergeometric takes populations below 10**9 only.
_MAX_SAMPLE_POPULATION = 10**9 - 1


def _check_points(points: np.ndarray, name: str) -> np.ndarray:
    points = np.asarray(points)
    if points.ndim < 1 or points.shape[-1] != 3:
        raise ShapeError(name, "(..., 3)", points.shape)
    return points


@dataclass(frozen=True, eq=False)
class Normalisation:
    """The similarity ``x = scale * x_n + center`` from the network frame to the scan frame.

    center (3,) float64, scan frame, metres (read-only); scale float > 0, metres per unit.
    """

    center: np.ndarray
    scale: float

    def __post_init__(self):
        center = np.array(self.center, dtype=np.float64).reshape(3)
        center.setflags(write=False)
        scale = float(self.scale)
        if not (np.isfinite(center).all() and np.isfinite(scale) and scale > 0):
            raise BadInputError(f"normalisation needs a finite centre and a scale > 0, got {scale}")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "scale", scale)

    @classmethod
    def from_points(cls, points: np.ndarray) -> "Normalisation":
        """Centre = mean of ``points`` (N, 3); scale = mean distance to it / 0.5.

        A :class:`BadInputError` when the points are empty, non-finite or all coincide.
        """
        points = _check_points(points, "points")
        if points.ndim != 2 or points.shape[0] == 0:
            raise ShapeError("points", "(N, 3) with N >= 1", points.shape)
        center = np.zeros(3)
        for start in range(0, points.shape[0], _CHUNK):
            center += points[start : start + _CHUNK].sum(axis=0, dtype=np.float64)
        center /= points.shape[0]
        radius = 0.0
        for start in range(0, points.shape[0], _CHUNK):
            radius += np.linalg.norm(points[start : start + _CHUNK] - center, axis=1).sum()
        radius /= points.shape[0]
        if not (np.isfinite(radius) and radius > 0):
            raise BadInputError(
                f"cannot normalise points whose mean distance to their centre is {radius}"
            )
        return cls(center, radius / MEAN_RADIUS)

    def to_norm(self, points: np.ndarray) -> np.ndarray:
        """Scan-frame points (..., 3) -> network frame (..., 3) float64; inverse of
        :meth:`points_from_norm`."""
        return (_check_points(points, "points") - self.center) / self.scale

    def points_from_norm(self, points_norm: np.ndarray) -> np.ndarray:
        """Network-frame points (..., 3) -> scan frame (..., 3) float64, metres."""
        return _check_points(points_norm, "points_norm") * self.scale + self.center

    def pose_from_norm(
        self, R_norm: np.ndarray, t_norm: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """A pose (..., 3, 3), (..., 3) in the network frame -> the same pose in the scan frame.

        ``x_n = R q_n + t_n`` becomes ``x = R q + (s t_n + c)``: the rotation is unchanged.
        Returns float64 copies.
        """
        R = np.array(R_norm, dtype=np.float64)
        if R.shape[-2:] != (3, 3):
            raise ShapeError("R_norm", "(..., 3, 3)", R.shape)
        return R, self.points_from_norm(t_norm)

    def pose_to_norm(self, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`pose_from_norm`: scan-frame pose -> network-frame pose (float64)."""
        R_norm = np.array(R, dtype=np.float64)
        if R_norm.shape[-2:] != (3, 3):
            raise ShapeError("R", "(..., 3, 3)", R_norm.shape)
        return R_norm, self.to_norm(t)

    def pivot_from_norm(self, pivot_norm: np.ndarray) -> np.ndarray:
        """A joint pivot (..., 3) in the network frame -> scan frame; it maps like a point."""
        return self.points_from_norm(pivot_norm)

    def pivot_to_norm(self, pivot: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`pivot_from_norm`."""
        return self.to_norm(pivot)

    def state_from_norm(self, state_norm, joint_type: str):
        """A joint state (float or array of one joint type) in network units -> radians / metres."""
        return np.multiply(state_norm, self._state_factor(joint_type))

    def state_to_norm(self, state, joint_type: str):
        """Inverse of :meth:`state_from_norm`."""
        return np.divide(state, self._state_factor(joint_type))

    def _state_factor(self, joint_type: str) -> float:
        if joint_type not in JOINT_TYPES:
            raise BadInputError(
                f"unknown joint type {joint_type!r}; known: {', '.join(JOINT_TYPES)}"
            )
        return self.scale if joint_type == PRISMATIC else 1.0


def sample_indices(n_points: int, n: int, seed: int = 0) -> np.ndarray:
    """Indices (n,) int64 of ``n`` points chosen among ``n_points``, the same for the same seed.

    ``n_points >= n``: a uniform sample without replacement, in ascending order (so the sample
    keeps the input's order). ``n_points < n``: every index ``0 .. n_points - 1`` once, in order,
    then ``n - n_points`` seeded draws with replacement. Memory is O(n) whatever ``n_points``.
    """
    n_points, n = int(n_points), int(n)
    if n < 0 or n_points < 0:
        raise BadInputError(f"cannot sample {n} of {n_points} points")
    if n_points == 0 and n > 0:
        raise BadInputError(f"cannot sample {n} points from an empty cloud")
    if n_points > _MAX_SAMPLE_POPULATION:
        raise BadInputError(
            f"cannot sample from {n_points} points (at most {_MAX_SAMPLE_POPULATION})"
        )
    rng = np.random.default_rng(seed)
    if n_points < n:
        extras = rng.integers(0, n_points, size=n - n_points, dtype=np.int64)
        return np.concatenate([np.arange(n_points, dtype=np.int64), extras])
    # Chunk by chunk, the count kept from a chunk is hypergeometric given what is left to
    # choose; this gives an exactly uniform sample without ever holding arange(n_points).
    picked = []
    left_to_pick, left_in_population = n, n_points
    for start in range(0, n_points, _CHUNK):
        size = min(_CHUNK, n_points - start)
        take = (
            int(rng.hypergeometric(size, left_in_population - size, left_to_pick))
            if left_to_pick
            else 0
        )
        if take:
            picked.append(start + np.sort(rng.choice(size, take, replace=False)).astype(np.int64))
        left_to_pick -= take
        left_in_population -= size
    return np.concatenate(picked) if picked else np.zeros(0, dtype=np.int64)


def propagate_labels(
    points_sampled: np.ndarray, labels_sampled: np.ndarray, points_all: np.ndarray, rows: np.ndarray | None = None
) -> np.ndarray:
    """The label of each of ``points_all`` (N, 3): that of its nearest sampled point.

    points_sampled (S, 3) float, labels_sampled (S,) int, points_all (N, 3) float, one frame.
    rows (S,) int or None: each sampled point's row in points_all, which then takes its label
    directly (its nearest sampled point is itself), so that only the other points are queried.
    Returns (N,) int64. The query runs in chunks, so N may be millions.
    """
    points_sampled = np.asarray(points_sampled)
    labels_sampled = np.asarray(labels_sampled)
    points_all = np.asarray(points_all)
    if points_sampled.ndim != 2 or points_sampled.shape[1] != 3 or points_sampled.shape[0] == 0:
        raise ShapeError("points_sampled", "(S, 3) with S >= 1", points_sampled.shape)
    if labels_sampled.shape != (points_sampled.shape[0],):
        raise ShapeError("labels_sampled", f"({points_sampled.shape[0]},)", labels_sampled.shape)
    if labels_sampled.dtype.kind not in "iu":
        raise BadInputError(f"labels_sampled must be integers, got dtype {labels_sampled.dtype}")
    if points_all.ndim != 2 or points_all.shape[1] != 3:
        raise ShapeError("points_all", "(N, 3)", points_all.shape)
    points_sampled = np.asarray(points_sampled, dtype=np.float64)
    if not np.isfinite(points_sampled).all():
        raise BadInputError("points_sampled has NaN or infinite coordinates")
    labels_sampled = labels_sampled.astype(np.int64, copy=False)
    labels = np.empty(points_all.shape[0], dtype=np.int64)
    queried = np.ones(points_all.shape[0], dtype=bool)
    if rows is not None:
        rows = np.asarray(rows)
        if rows.shape != labels_sampled.shape or rows.dtype.kind not in "iu" or (
                len(rows) and (rows.min() < 0 or rows.max() >= len(labels))):
            raise ShapeError("rows", f"({len(labels_sampled)},) rows of points_all", rows.shape)
        labels[rows] = labels_sampled
        queried[rows] = False
    for start in range(0, points_all.shape[0], _CHUNK):
        chunk = np.asarray(points_all[start : start + _CHUNK], dtype=np.float64)
        if not np.isfinite(chunk).all():
            raise BadInputError("points_all has NaN or infinite coordinates")
        ask = queried[start : start + chunk.shape[0]]
        if ask.any():
            nearest = nearest_reference(chunk if ask.all() else chunk[ask], points_sampled)
            labels[start : start + chunk.shape[0]][ask] = labels_sampled[nearest]
    return labels

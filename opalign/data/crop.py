"""Cut the object out of a whole scene: remove the large planes, cluster the rest, keep one cluster.

Camera frame (OpenCV: x right, y down, z forward), metres. The object is found in three steps:

1. Planes. Open3D's RANSAC ``segment_plane`` finds the largest plane, again and again, until
   one holds fewer than ``min_plane_share`` of the scene's points. A plane whose inliers span
   at least ``min_plane_span`` of the scene's width in the image (the spread of x / z), or
   hold at least ``background_share`` of its points, is background, a table, the floor or a
   wall, and is removed (at most ``max_planes``). Its
   band grows beyond 1 m with the square of the depth, as depth noise does. A narrower plane
   is a face of the object (a laptop's base, a safe's door): it stays in the scene, and the
   search goes on among the other points.
2. Clusters. Open3D's ``cluster_dbscan`` groups what is left (``eps`` metres, ``min_points``);
   clusters of fewer than ``min_cluster_points`` points are noise.
3. One cluster. ``centre``: the one whose centroid lies nearest the optical axis, in angle (the
   image centre, where a camera is aimed at the object); ``largest``: the most points;
   ``nearest``: the centroid nearest the camera. Every other cluster that comes within
   ``merge_distance`` of the kept points joins them, in turn: occlusion cuts an object's parts
   apart (an open drawer before its cabinet).

A box (``CropConfig.box``) instead keeps the points inside an axis-aligned camera-frame box.

The defaults were chosen on generated validation scenes with a table, a floor and a wall
(``generate_scans(..., split="val", background=True)``), never on test scenes.

- ``plane_distance`` 5 mm, about twice the sensor noise at 1 m: at 1 cm, the table's plane
  also took the base of a laptop lying on it.
- ``min_plane_share`` 5 %: every table and wall held more.
- ``min_plane_span`` 0.9: nearly every plane of the background spanned 0.89 to 1.0 of the
  scene's width, every face of an object 0.23 to 0.80 (the generator frames an object in at
  most 70 % of the image width).
- ``background_share`` 0.3: the faces of objects held at most 23 % of a scene's points; the one
  table that spanned less (0.87 of the width) held 42 %.
- ``eps`` 3 cm, ``min_points`` 6 (of voxels, :func:`_clusters`): an object's parts stay
  together across a hinge, and the leftovers of the planes stay apart.
- ``merge_distance`` 15 cm: 9 of 10 pieces that an occlusion cut off lay within 12 cm of the
  object, and no cluster of the background came within 80 cm of it.

What fails: an object lying flat within ``plane_distance`` of its table (scissors, folded
eyeglasses) goes with the table; an object spanning 90 % of the image width is taken for
background; another object within ``merge_distance`` joins the kept one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import BadInputError
from .scan import Scan

__all__ = ["CLUSTER_RULES", "CropConfig", "CropResult", "crop_points", "crop_scan", "parse_crop"]

CLUSTER_RULES = ("centre", "largest", "nearest")


@dataclass(frozen=True)
class CropConfig:
    """How :func:`crop_points` finds the object (module docstring).

    plane_distance      metres from a plane within which a point belongs to it; beyond 1 m from
                        the camera, a removed plane's band grows as (z / 1 m) ** 2
    min_plane_share     fewest points a plane holds, as a share of the scene's points
    min_plane_span      share of the scene's width in the image (x / z) a background plane spans
    background_share    share of the scene's points that makes a plane background whatever its span
    max_planes          most planes removed
    ransac_iterations   RANSAC draws per plane
    ransac_points       points RANSAC draws from (a seeded sample; every point is then tested)
    eps                 DBSCAN neighbourhood radius, metres
    min_points          DBSCAN: neighbours that make a point a core point
    min_cluster_points  fewest points of a cluster that may be kept
    merge_distance      metres: a cluster this near the kept points joins them
    cluster             which cluster to keep: one of CLUSTER_RULES
    box                 (xmin, ymin, zmin, xmax, ymax, zmax) camera-frame metres, or None; when
                        given, the box alone decides and the other fields are unused
    seed                seed of Open3D's RANSAC draws
    """

    plane_distance: float = 0.005
    min_plane_share: float = 0.05
    min_plane_span: float = 0.9
    background_share: float = 0.3
    max_planes: int = 4
    ransac_iterations: int = 1000
    ransac_points: int = 20000
    eps: float = 0.03
    min_points: int = 6
    min_cluster_points: int = 100
    merge_distance: float = 0.15
    cluster: str = "centre"
    box: tuple[float, float, float, float, float, float] | None = None
    seed: int = 0

    def __post_init__(self):
        if self.cluster not in CLUSTER_RULES:
            raise BadInputError(f"crop cluster must be one of {', '.join(CLUSTER_RULES)}, got {self.cluster!r}")
        for name in ("plane_distance", "eps", "merge_distance"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise BadInputError(f"crop {name} must be > 0, got {value}")
        for name in ("min_plane_share", "min_plane_span", "background_share"):
            if not 0 < getattr(self, name) <= 1:
                raise BadInputError(f"crop {name} must be in (0, 1], got {getattr(self, name)}")
        for name, least in (("max_planes", 0), ("ransac_iterations", 1), ("ransac_points", 3), ("min_points", 1),
                            ("min_cluster_points", 1), ("seed", 0)):
            if getattr(self, name) < least:
                raise BadInputError(f"crop {name} must be >= {least}, got {getattr(self, name)}")
        if self.box is not None:
            box = tuple(float(v) for v in self.box)
            if len(box) != 6 or not all(map(math.isfinite, box)) or any(box[i] >= box[i + 3] for i in range(3)):
                raise BadInputError(f"crop box must be 6 finite numbers xmin,ymin,zmin,xmax,ymax,zmax with "
                                    f"each min below its max, got {self.box}")
            object.__setattr__(self, "box", box)


@dataclass
class CropResult:
    """What :func:`crop_points` kept, and why.

    kept            (M,) int64, ascending: the indices of the kept points among the input's
    num_scene       int, the input's points
    planes          (K, 4) float64: the removed planes a x + b y + c z + d = 0, in removal order
    plane_points    (K,) int64: the points each removed plane took
    num_clusters    int: clusters of at least min_cluster_points points (0 for a box)
    rule            str: "box", or the cluster rule that chose the kept cluster
    merged          int: the other clusters that joined it (merge_distance)
    """

    kept: np.ndarray
    num_scene: int
    planes: np.ndarray
    plane_points: np.ndarray
    num_clusters: int
    rule: str
    merged: int = 0

    def summary(self) -> dict:
        """The JSON-ready report that ``opalign predict`` adds to a prediction as ``crop``."""
        return {"scene_points": int(self.num_scene), "kept_points": int(self.kept.size),
                "planes_removed": int(len(self.plane_points)),
                "plane_points": [int(n) for n in self.plane_points],
                "clusters": int(self.num_clusters), "cluster": self.rule, "merged": int(self.merged)}


def parse_crop(text: str, cluster: str = "centre") -> CropConfig:
    """The CropConfig of a ``--crop`` value: ``auto``, or ``box:xmin,ymin,zmin,xmax,ymax,zmax``
    (camera frame, metres); ``cluster`` is the ``--crop-cluster`` rule of ``auto``."""
    if text == "auto":
        return CropConfig(cluster=cluster)
    if text.startswith("box:"):
        try:
            values = tuple(float(v) for v in text[4:].split(","))
        except ValueError:
            values = ()
        if len(values) != 6:
            raise BadInputError(f"--crop box takes 6 numbers xmin,ymin,zmin,xmax,ymax,zmax (metres), got {text!r}")
        return CropConfig(box=values)
    raise BadInputError(f"--crop must be auto or box:xmin,ymin,zmin,xmax,ymax,zmax, got {text!r}")


def crop_points(points: np.ndarray, config: CropConfig = CropConfig(), path: str | None = None) -> CropResult:
    """The object's points in a scene cloud (module docstring). points (N, 3) camera frame metres.

    Deterministic for a given config (Open3D's global random seed is set to ``config.seed``).
    BadInputError (naming ``path``) when nothing is left to keep.
    """
    points = np.asarray(points, dtype=np.float64)
    n = points.shape[0]
    no_planes = np.zeros((0, 4)), np.zeros(0, np.int64)
    if config.box is not None:
        low, high = np.asarray(config.box[:3]), np.asarray(config.box[3:])
        kept = np.flatnonzero(np.all((points >= low) & (points <= high), axis=1)).astype(np.int64)
        if kept.size == 0:
            raise BadInputError(f"the crop box {config.box} holds none of the {n} points", path)
        return CropResult(kept, n, *no_planes, 0, "box")

    removed, planes, plane_points = _background_planes(points, config)
    left = np.flatnonzero(~removed)
    if left.size == 0:
        raise BadInputError(f"every one of the {n} points lies on a removed plane: nothing is left to crop", path)
    labels = _clusters(points[left], config)
    sizes = np.bincount(labels[labels >= 0]) if (labels >= 0).any() else np.zeros(0, np.int64)
    candidates = np.flatnonzero(sizes >= config.min_cluster_points)
    if candidates.size == 0:
        raise BadInputError(f"no cluster of at least {config.min_cluster_points} points is left of the {n} "
                            f"points after removing {len(planes)} planes", path)
    chosen = candidates[np.argmin([_rule_key(points[left[labels == c]], config.cluster) for c in candidates])]
    kept, merged = _merged(points[left], labels, chosen, candidates, config.merge_distance)
    return CropResult(left[kept], n, np.array(planes).reshape(-1, 4), np.array(plane_points, np.int64),
                      int(candidates.size), config.cluster, merged)


def _background_planes(points: np.ndarray, config: CropConfig) -> tuple[np.ndarray, list, list]:
    """Step 1 of the module docstring: (removed (N,) bool, planes [(4,) float64], points each took).

    RANSAC runs on a seeded sample of ``ransac_points`` of the points not yet on a plane; the
    plane's points are then counted among all of them.
    """
    import open3d as o3d

    o3d.utility.random.seed(config.seed)
    rng = np.random.default_rng(config.seed)
    n = points.shape[0]
    across = points[:, 0] / points[:, 2]  # image x, up to the focal length (scans lie at z > 0)
    scene_span = _span(across)
    removed = np.zeros(n, bool)
    searched = np.arange(n, dtype=np.int64)  # the points no plane found so far holds
    planes, plane_points = [], []
    while len(planes) < config.max_planes and searched.size >= 3:
        sample = searched
        if searched.size > config.ransac_points:
            sample = searched[np.sort(rng.choice(searched.size, config.ransac_points, replace=False))]
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[sample]))
        model, _ = cloud.segment_plane(config.plane_distance, 3, config.ransac_iterations)
        model = np.asarray(model, dtype=np.float64)
        distance = np.abs(points[searched] @ model[:3] + model[3])
        inliers = distance <= config.plane_distance
        if np.count_nonzero(inliers) < config.min_plane_share * n:
            break
        # Depth noise grows with the square of the depth: so does the band a removed plane takes
        # beyond 1 m (the inliers alone decide whether it is background).
        on_plane = distance <= config.plane_distance * np.maximum(1.0, points[searched, 2] ** 2)
        if (_span(across[searched[inliers]]) >= config.min_plane_span * scene_span
                or np.count_nonzero(inliers) >= config.background_share * n):
            removed[searched[on_plane]] = True
            planes.append(model)
            plane_points.append(int(on_plane.sum()))
        searched = searched[~on_plane]
    return removed, planes, plane_points


def _clusters(points: np.ndarray, config: CropConfig) -> np.ndarray:
    """Step 2: (M,) int64 DBSCAN label of each point (M, 3), -1 for noise. DBSCAN runs on the
    centroids of voxels of eps / 3 (a tenth to a hundredth as many points on a camera's
    surfaces); each point takes its voxel's label, and ``min_points`` counts voxels."""
    import open3d as o3d

    keys = np.floor(points / (config.eps / 3.0)).astype(np.int64)
    _, voxel, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    voxel = voxel.reshape(-1)
    centroids = np.zeros((counts.size, 3))
    np.add.at(centroids, voxel, points)
    centroids /= counts[:, None]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(centroids))
    return np.asarray(cloud.cluster_dbscan(config.eps, config.min_points), dtype=np.int64)[voxel]


def crop_scan(scan: Scan, config: CropConfig = CropConfig()) -> tuple[Scan, CropResult]:
    """The scan reduced to the points :func:`crop_points` keeps (colours and pixel indices with
    them), and the crop's result; ``extras["crop"]`` holds :meth:`CropResult.summary`."""
    result = crop_points(scan.points, config, scan.path)
    kept = result.kept
    cropped = dataclasses.replace(
        scan,
        points=scan.points[kept],
        colors=None if scan.colors is None else scan.colors[kept],
        pixels=None if scan.pixels is None else scan.pixels[kept],
        gt=None if scan.gt is None else dataclasses.replace(scan.gt, labels=scan.gt.labels[kept]),
        extras={**scan.extras, "num_object_points": int(kept.size), "crop": result.summary()},
    )
    return cropped, result


def _merged(points: np.ndarray, labels: np.ndarray, chosen: int, candidates: np.ndarray,
            distance: float) -> tuple[np.ndarray, int]:
    """Step 3's merge: (indices (K,) int64 ascending of the kept points among ``points`` (M, 3),
    clusters merged). A candidate cluster joins while some point of it lies within ``distance``
    of a kept point."""
    from scipy.spatial import cKDTree

    kept = labels == chosen
    others = [c for c in candidates if c != chosen]
    merged = 0
    joined = True
    while joined and others:
        tree = cKDTree(points[kept])
        joined = False
        for c in list(others):
            gaps, _ = tree.query(points[labels == c], distance_upper_bound=distance)
            if np.isfinite(gaps).any():
                kept |= labels == c
                others.remove(c)
                merged += 1
                joined = True
    return np.flatnonzero(kept).astype(np.int64), merged


def _span(values: np.ndarray) -> float:
    """The spread of values (M,) between their 1st and 99th percentiles (robust to strays)."""
    finite = values[np.isfinite(values)]
    return float(np.subtract(*np.percentile(finite, [99, 1]))) if finite.size else 0.0


def _rule_key(cluster: np.ndarray, rule: str) -> float:
    """The number the rule minimises over clusters (M, 3): angle to the optical axis, minus the
    size, or distance to the camera, of the centroid."""
    if rule == "largest":
        return -float(cluster.shape[0])
    centroid = cluster.mean(axis=0)
    if rule == "nearest":
        return float(np.linalg.norm(centroid))
    return float(math.atan2(math.hypot(centroid[0], centroid[1]), centroid[2]))

"""Re-derive a generated scan's ground truth independently and compare it with what it records.

Evidence used: the observed points and their labels, the canonical part meshes rebuilt from the
instance id, the recorded joint states. Nothing is taken on trust from the recorded poses:

- surface: each part's canonical mesh moved by its recorded (R_p, t_p) must lie on the observed
  points of that part: the median point-to-mesh distance within the depth noise, and most
  points away from depth edges near the mesh (edge pixels may be "flying pixels" between two
  surfaces, as a real sensor gives; on thin parts nearly every pixel is an edge pixel);
- kinematics: the base pose composed with the joint motion by the recorded state (computed here
  with ``scipy.spatial.transform.Rotation``, not the generator's own formula) must give the
  recorded child pose, and the recorded pivot / direction must be the canonical joint axis
  carried by the parent's pose;
- rotations are proper (orthonormal, det +1); scales are the meshes' bounding-box extents;
- the recorded shape family, where there is one, is the rebuilt instance's;
- every part shows at least ``MIN_PART_POINTS`` object points; states lie in their ranges.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from ...categories import REVOLUTE, get_category
from ...errors import BadInputError
from ..scan import Scan
from .dataset import MIN_PART_POINTS
from .objects import ArticulatedObject, build_object
from .render import SensorParams

ROTATION_TOLERANCE = 1e-6  # orthonormality and det, float64 GT
POSE_TOLERANCE = (1e-5, 1e-5)  # kinematic agreement: radians, metres
SCALE_TOLERANCE = 1e-6  # metres
NEAR_FRACTION = 0.8  # of a part's interior points must lie within 5 sigma + 5 mm of its mesh
MIN_INTERIOR = 30  # fewer interior points than this: the near-fraction check is skipped
EDGE_JUMP = 0.02  # metres; a 4-neighbour this much farther, or missing, makes an edge pixel


@dataclass
class ValidationReport:
    """The outcome of :func:`validate` for one scan; ``ok`` when ``problems`` is empty.

    median_distance   (P,) metres, median distance of part p's points to its moved mesh
    tolerance         (P,) metres, the bound that median had to meet
    near_fraction     (P,) share of part p's interior points (away from depth edges) within
                      5 sigma + 5 mm of the mesh; NaN when it has fewer than MIN_INTERIOR
    visible           (P,) int, object points per part
    joint_errors      (J, 2) rotation (radians) and translation (metres) error of the child pose
                      rebuilt from the joint state against the recorded one
    """

    problems: list[str] = field(default_factory=list)
    median_distance: np.ndarray | None = None
    tolerance: np.ndarray | None = None
    near_fraction: np.ndarray | None = None
    visible: np.ndarray | None = None
    joint_errors: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return not self.problems


@dataclass
class _Truth:
    category: str
    points: np.ndarray  # (N, 3) object points, camera frame
    pixels: np.ndarray  # (N,) row-major pixel index of each point
    hw: tuple
    labels: np.ndarray  # (N,) part label, -1 outlier
    R: np.ndarray  # (P, 3, 3)
    t: np.ndarray  # (P, 3)
    scale: np.ndarray  # (P, 3)
    pivot: np.ndarray  # (J, 3)
    direction: np.ndarray  # (J, 3)
    state: np.ndarray  # (J,)
    types: tuple
    instance: int | None
    family: str | None


def _from_record(record: dict) -> _Truth:
    pc = np.asarray(record["pc"], np.float64)
    det = np.asarray(record["detection"]) != 0
    keep = np.any(pc != 0, axis=1) & det
    part = np.asarray(record["part"], np.float64)
    joint = np.asarray(record["joint"], np.float64)
    hw = tuple(int(x) for x in np.asarray(record["hw"]))
    return _Truth(
        str(np.asarray(record["category"])), pc[keep], np.flatnonzero(keep), hw,
        np.asarray(record["segmentation"])[keep].astype(np.int64) - 1,
        part[:, :9].reshape(-1, 3, 3), part[:, 9:12], part[:, 12:15], joint[:, :3], joint[:, 3:6],
        np.asarray(record["joint_state"], np.float64), tuple(str(s) for s in np.asarray(record["joint_type"])),
        int(record["instance"]) if "instance" in record else None,
        str(np.asarray(record["family"])) if "family" in record else None,
    )


def _from_scan(scan: Scan) -> _Truth:
    gt = scan.gt
    if gt is None or gt.joint_states is None:
        raise BadInputError("has no ground truth with joint states to validate", scan.path)
    if scan.pixels is None or scan.hw is None:
        raise BadInputError("is not an image scan (no pixel indices)", scan.path)
    inst = scan.extras.get("instance")
    return _Truth(
        scan.category, np.asarray(scan.points, np.float64), np.asarray(scan.pixels, np.int64),
        tuple(int(x) for x in scan.hw), np.asarray(gt.labels, np.int64), gt.part_rotations,
        gt.part_translations, gt.part_scales, gt.joint_pivots, gt.joint_directions, np.asarray(gt.joint_states),
        tuple(gt.joint_types) if gt.joint_types is not None else None, None if inst is None else int(inst),
        scan.extras.get("family"),
    )


def interior_points(points: np.ndarray, pixels: np.ndarray, hw) -> np.ndarray:
    """(N,) bool: object points whose four pixel neighbours are object points too, none more than
    EDGE_JUMP nearer or farther. points (N, 3) camera frame, pixels (N,) row-major indices in hw."""
    H, W = hw
    z = np.full(H * W, np.inf)
    z[pixels] = points[:, 2]
    img = z.reshape(H, W)
    v, u = np.divmod(pixels, W)
    ok = (v > 0) & (v < H - 1) & (u > 0) & (u < W - 1)
    vv, uu = np.clip(v, 1, H - 2), np.clip(u, 1, W - 2)
    for dv, du in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        ok &= np.abs(img[vv + dv, uu + du] - points[:, 2]) <= EDGE_JUMP  # a missing neighbour is inf
    return ok


def _mesh_distance(mesh, R, t, points) -> np.ndarray:
    import open3d as o3d
    import open3d.core as o3c

    scene = o3d.t.geometry.RaycastingScene()
    moved = mesh.vertices @ R.T + t
    scene.add_triangles(o3c.Tensor(moved.astype(np.float32)), o3c.Tensor(mesh.triangles.astype(np.uint32)))
    return scene.compute_distance(o3c.Tensor(points.astype(np.float32))).numpy().astype(np.float64)


def _rotation_angle(Ra, Rb) -> float:
    """Geodesic angle (radians) between two 3x3 matrices; defined even when one is improper."""
    return float(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1) / 2, -1.0, 1.0)))


def validate(scan: dict | Scan, obj: ArticulatedObject | None = None,
             sensor: SensorParams = SensorParams()) -> ValidationReport:
    """Check a generated scan's ground truth against evidence re-derived independently.

    scan  the dict of arrays :func:`generate_scan` returns (or ``np.load`` gives), or a
          :class:`Scan` read from such a file
    obj   the instance's canonical model; rebuilt from the scan's category and ``instance``
          when omitted (a Scan must then carry ``extras["instance"]``)
    """
    truth = _from_scan(scan) if isinstance(scan, Scan) else _from_record(scan)
    cat = get_category(truth.category)
    if obj is None:
        if truth.instance is None:
            raise BadInputError("the scan does not say its instance id: pass the object model")
        obj = build_object(cat.name, truth.instance)
    report = ValidationReport()
    problems = report.problems
    if truth.family is not None and truth.family != obj.family:
        problems.append(f"family {truth.family!r} differs from the instance's {obj.family!r}")
    P, J = cat.num_parts, cat.num_joints
    if truth.R.shape != (P, 3, 3) or truth.pivot.shape != (J, 3):
        problems.append(f"expected {P} parts and {J} joints, got {truth.R.shape[0]} and {truth.pivot.shape[0]}")
        return report

    for p in range(P):
        R = truth.R[p]
        if np.abs(R.T @ R - np.eye(3)).max() > ROTATION_TOLERANCE or abs(np.linalg.det(R) - 1) > ROTATION_TOLERANCE:
            problems.append(f"part {p}: rotation is not proper (det {np.linalg.det(R):.6f})")
    scales = np.stack([np.ptp(m.vertices, axis=0) for m in obj.parts])
    if np.abs(scales - truth.scale).max() > SCALE_TOLERANCE:
        problems.append("part scales differ from the canonical meshes' bounding boxes")

    visible = np.array([(truth.labels == p).sum() for p in range(P)])
    report.visible = visible
    for p in np.flatnonzero(visible < MIN_PART_POINTS):
        problems.append(f"part {p}: only {visible[p]} visible points (need {MIN_PART_POINTS})")

    med, tol, near = np.full(P, np.nan), np.full(P, np.nan), np.full(P, np.nan)
    interior = interior_points(truth.points, truth.pixels, truth.hw)
    for p in range(P):
        mine = truth.labels == p
        pts = truth.points[mine]
        if pts.shape[0] == 0:
            continue
        dist = _mesh_distance(obj.parts[p], truth.R[p], truth.t[p], pts)
        sigma = sensor.sigma(np.median(pts[:, 2]))
        med[p] = np.median(dist)
        tol[p] = 1.25 * sigma + 0.0005  # |N(0, sigma)| has median 0.67 sigma; grazing returns are noisier
        if med[p] > tol[p]:
            problems.append(f"part {p}: median distance of its points to its posed mesh {med[p] * 1e3:.2f} mm "
                            f"exceeds {tol[p] * 1e3:.2f} mm")
        inner = interior[mine]
        if inner.sum() >= MIN_INTERIOR:
            near[p] = np.mean(dist[inner] <= 5 * sigma + 0.005)
            if near[p] < NEAR_FRACTION:
                problems.append(f"part {p}: only {near[p]:.0%} of its interior points lie on its posed mesh")
    report.median_distance, report.tolerance, report.near_fraction = med, tol, near

    if truth.types is not None and tuple(truth.types) != cat.joint_types:
        problems.append(f"joint types {truth.types} differ from the category's {cat.joint_types}")
    errors = np.zeros((J, 2))
    for j, jm in enumerate(obj.joints):
        a, c, state = jm.parent, jm.child, float(truth.state[j])
        lo, hi = jm.state_range
        if not lo - 1e-9 <= state <= hi + 1e-9:
            problems.append(f"joint {j}: state {state:.4f} outside its range {lo:.4f}..{hi:.4f}")
        if jm.type == REVOLUTE:
            R_m = Rotation.from_rotvec(jm.direction * state).as_matrix()
            t_m = jm.pivot - R_m @ jm.pivot
        else:
            R_m, t_m = np.eye(3), jm.direction * state
        R_child = truth.R[a] @ R_m
        t_child = truth.R[a] @ t_m + truth.t[a]
        errors[j] = _rotation_angle(R_child, truth.R[c]), np.linalg.norm(t_child - truth.t[c])
        if errors[j, 0] > POSE_TOLERANCE[0] or errors[j, 1] > POSE_TOLERANCE[1]:
            problems.append(f"joint {j}: moving part {c} by the state from rest gives a pose "
                            f"{np.degrees(errors[j, 0]):.4f} deg / {errors[j, 1] * 1e3:.3f} mm off the recorded one")
        d_expected = truth.R[a] @ jm.direction
        d = truth.direction[j]
        if abs(np.linalg.norm(d) - 1) > 1e-6 or d @ d_expected < 1 - 1e-9:
            problems.append(f"joint {j}: direction is not the canonical axis carried by part {a}'s pose")
        on_axis = truth.R[a] @ jm.pivot + truth.t[a]
        offset = truth.pivot[j] - on_axis
        if np.linalg.norm(offset - (offset @ d_expected) * d_expected) > POSE_TOLERANCE[1]:
            problems.append(f"joint {j}: pivot does not lie on the joint axis")
    report.joint_errors = errors
    return report


def validate_file(path: str | os.PathLike, instance: int | None = None) -> ValidationReport:
    """:func:`validate` for a scan file written by the generator.

    The instance id comes from the file's plain ``instance`` key, or from ``instance`` when the
    file lacks it (the pickled form, which is read only through the restricted unpickler).
    """
    from ..io import read_scan

    scan = read_scan(path)
    if instance is None:
        with np.load(path, allow_pickle=False) as archive:
            if "instance" in archive.files:
                instance = int(archive["instance"])
    if instance is None:
        raise BadInputError("has no 'instance' key: pass the instance id", str(path))
    scan.extras["instance"] = int(instance)
    return validate(scan)

"""The classic baseline: a category template registered to the scan with Open3D ICP.

Frames: the scan frame (camera, metres) and the category's canonical rest frame (SPEC section 1).
Registration runs from the partial scan to the complete template (every scan point has a
counterpart on the template; the reverse is not true of a single view), as similarity
transforms ``q = s R x + u`` mapping scan points into template coordinates. A part's pose in
the SPEC sense (``x = R_p q + t_p``, q in the object's own canonical metres) is its inverse with
the template-to-object size ratio folded in: ``R_p = R^T``, ``t_p = -R^T u / s``.

``fit`` is the only place ground truth is read (the paper's ICP row uses segmentation labels to
build its template): training scans' part points are mapped back to the canonical rest frame
with their GT poses and pooled per part. Categories whose joint sits on either side (a safe's
door hinged left or right) give one template per joint layout ("mode"); ``predict`` tries each.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from ..categories import PRISMATIC
from ..data.normalise import propagate_labels, sample_indices
from ..data.scan import Scan
from ..errors import BadInputError, one_line
from ..files import atomic_output
from ..kernels.anchors import select_anchor
from ..kernels.group import icosahedral_rotations
from ..kernels.joints import nearest_rotation
from ..prediction import JointEstimate, PartPose, Prediction
from .base import Method, NotFittedError

FORMAT_VERSION = 1


@dataclass
class ICPConfig:
    """Every tunable of the baseline, with its meaning.

    template_points: points kept per part of each template.
    sample_points:   scan points used for registration (seeded sample).
    top_anchors:     anchor rotations, ranked by one-directional chamfer, refined by global ICP.
    coarse_dist / fine_dist: ICP correspondence radii as fractions of the scan's mean radius.
    refine_rounds:   segment-then-per-part-ICP rounds.
    state_quantiles: the template is assembled at these quantiles of the training joint states;
                     the global search tries each (an open laptop matches no closed template).
    seed:            sampling seed (predict is deterministic).
    """

    template_points: int = 1500
    sample_points: int = 1024
    top_anchors: int = 6
    coarse_dist: float = 0.4
    fine_dist: float = 0.12
    refine_rounds: int = 2
    state_quantiles: tuple[float, ...] = (0.15, 0.5, 0.85)
    seed: int = 0


def _o3d_cloud(points: np.ndarray):
    import open3d as o3d

    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, np.float64)))


def _icp(source: np.ndarray, target_cloud, init: np.ndarray, dist: float, scaling: bool, iters: int):
    """One Open3D point-to-point ICP; returns (4x4 similarity, fitness, inlier rmse)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    result = reg.registration_icp(
        _o3d_cloud(source),
        target_cloud,
        dist,
        init,
        reg.TransformationEstimationPointToPoint(with_scaling=scaling),
        reg.ICPConvergenceCriteria(max_iteration=iters),
    )
    return np.asarray(result.transformation), result.fitness, result.inlier_rmse


def _apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 3) points through a 4x4 similarity."""
    return points @ T[:3, :3].T + T[:3, 3]


def _joint_motion(joint_type: str, pivot: np.ndarray, direction: np.ndarray, state: float) -> np.ndarray:
    """4x4 rigid motion of a child part at ``state`` from rest, in canonical coordinates."""
    T = np.eye(4)
    if joint_type == PRISMATIC:
        T[:3, 3] = direction * state
    else:
        R = Rotation.from_rotvec(direction * state).as_matrix()
        T[:3, :3] = R
        T[:3, 3] = pivot - R @ pivot
    return T


def _split_similarity(T: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R, u) of a 4x4 similarity ``q = s R x + u``."""
    s = float(np.cbrt(np.linalg.det(T[:3, :3])))
    return s, T[:3, :3] / s, T[:3, 3]


@dataclass
class _Posed:
    """A template posed at one set of typical states, with what registration searches in it.

    motions: each part's 4x4 motion from rest; whole (K, 3) the posed parts together; centre
    (3,) and radius (mean distance to it) of ``whole``; cloud / tree: ``whole`` as an Open3D
    cloud and a KD-tree.
    """

    motions: list[np.ndarray]
    whole: np.ndarray
    centre: np.ndarray
    radius: float
    cloud: object
    tree: cKDTree


@dataclass
class _Mode:
    """One template: rest-frame part clouds and canonical joints (template metres).

    The search structures derived from them (posed templates, per-part KD-trees and Open3D
    clouds) are built on first use and kept, so each prediction does not rebuild them.
    """

    parts: list[np.ndarray]  # P x (K_p, 3)
    pivots: np.ndarray  # (J, 3)
    directions: np.ndarray  # (J, 3)
    states: np.ndarray  # (S, J) typical states (training quantiles) the template is posed at
    _posed: dict = field(default_factory=dict, init=False, repr=False)
    _part_index: tuple | None = field(default=None, init=False, repr=False)

    def posed(self, joints, which: int) -> _Posed:
        """The template posed at typical states ``which`` (parents before children, as in SPEC)."""
        if which not in self._posed:
            motions = [np.eye(4) for _ in self.parts]
            for j, spec in enumerate(joints):
                local = _joint_motion(spec.type, self.pivots[j], self.directions[j], self.states[which, j])
                motions[spec.child] = motions[spec.parent] @ local
            whole = np.concatenate([_apply(M, p) for M, p in zip(motions, self.parts)])
            centre = whole.mean(0)
            radius = float(np.mean(np.linalg.norm(whole - centre, axis=1)))
            self._posed[which] = _Posed(motions, whole, centre, radius, _o3d_cloud(whole), cKDTree(whole))
        return self._posed[which]

    def part_index(self) -> tuple[list[cKDTree], list]:
        """Per part: a KD-tree and an Open3D cloud of its rest-frame points."""
        if self._part_index is None:
            self._part_index = ([cKDTree(p) for p in self.parts], [_o3d_cloud(p) for p in self.parts])
        return self._part_index


class ICPMethod(Method):
    """Open3D ICP against a category template built from training scans' GT part clouds."""

    name = "icp"
    min_points = 32

    def __init__(self, category: str, config: ICPConfig | None = None):
        super().__init__(category)
        self.config = config or ICPConfig()

    # ------------------------------------------------------------------ fit
    def fit(self, scans: Sequence[Scan]) -> "ICPMethod":
        cat = self.category_spec
        records = []
        for scan in scans:
            gt = scan.gt
            if gt is None or gt.num_parts != cat.num_parts or gt.num_joints != cat.num_joints:
                raise BadInputError(f"a training scan for {cat.name!r} needs its ground truth", scan.path)
            records.append(self._canonical_record(scan))
        if not records:
            raise BadInputError("fit needs at least one training scan")
        self.modes_ = [self._build_mode(group) for group in self._group_by_layout(records)]
        return self

    def _canonical_record(self, scan: Scan) -> dict:
        """One scan's part points and joints in the canonical rest frame, size-normalised."""
        gt, cat = scan.gt, self.category_spec
        size = float(np.mean(np.linalg.norm(gt.part_scales, axis=1)))
        parts = []
        for p in range(cat.num_parts):
            x = scan.points[gt.labels == p]
            motion_inv = gt.part_rotations[p].T
            parts.append((x - gt.part_translations[p]) @ motion_inv.T / size)
        pivots, dirs = [], []
        for j, spec in enumerate(cat.joints):
            Rp, tp = gt.part_rotations[spec.parent], gt.part_translations[spec.parent]
            pivots.append(Rp.T @ (gt.joint_pivots[j] - tp) / size)
            dirs.append(Rp.T @ gt.joint_directions[j])
        states = np.array(
            [self._gt_state(gt, spec, j) / (size if spec.type == PRISMATIC else 1.0)
             for j, spec in enumerate(cat.joints)]
        )
        return {"parts": parts, "pivots": np.array(pivots), "dirs": np.array(dirs), "states": states,
                "size": size}

    @staticmethod
    def _gt_state(gt, spec, j) -> float:
        """The stored state, or (files without one) the one read off the parts' relative pose."""
        if gt.joint_states is not None:
            return float(gt.joint_states[j])
        R_parent = gt.part_rotations[spec.parent]
        d_canon = R_parent.T @ gt.joint_directions[j]
        if spec.type == PRISMATIC:
            return float(R_parent.T @ (gt.part_translations[spec.child] - gt.part_translations[spec.parent]) @ d_canon)
        R_rel = R_parent.T @ gt.part_rotations[spec.child]
        return float(Rotation.from_matrix(R_rel).as_rotvec() @ d_canon)

    def _group_by_layout(self, records: list[dict]) -> list[list[dict]]:
        """Group scans whose joints agree (direction within 30 deg, pivot within 0.25 size)."""
        groups: list[list[dict]] = []
        for rec in records:
            for group in groups:
                ref = group[0]
                same_dir = np.all(np.sum(ref["dirs"] * rec["dirs"], axis=1) > np.cos(np.radians(30)))
                same_pivot = np.all(np.linalg.norm(ref["pivots"] - rec["pivots"], axis=1) < 0.25)
                if same_dir and same_pivot:
                    group.append(rec)
                    break
            else:
                groups.append([rec])
        # A layout seen in under 5 % of the scans is noise, not a mode.
        keep = [g for g in groups if len(g) >= max(1, 0.05 * len(records))]
        return sorted(keep, key=len, reverse=True)

    def _build_mode(self, group: list[dict]) -> _Mode:
        cfg = self.config
        size = float(np.median([r["size"] for r in group]))
        parts = []
        for p in range(self.category_spec.num_parts):
            pooled = np.concatenate([r["parts"][p] for r in group]) * size
            if pooled.shape[0] == 0:
                raise BadInputError(f"no training points of part {p} ({self.category_spec.parts[p]})")
            parts.append(_thin(pooled, cfg.template_points, cfg.seed))
        dirs = np.sum([r["dirs"] for r in group], axis=0)
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        scale = np.array([size if s.type == PRISMATIC else 1.0 for s in self.category_spec.joints])
        return _Mode(
            parts=parts,
            pivots=np.median([r["pivots"] for r in group], axis=0) * size,
            directions=dirs,
            states=np.quantile([r["states"] for r in group], self.config.state_quantiles, axis=0) * scale,
        )

    # -------------------------------------------------------------- predict
    def predict(self, points: np.ndarray) -> Prediction:
        if not hasattr(self, "modes_"):
            raise NotFittedError(f"the icp method for {self.category!r} is neither fitted nor loaded")
        from ..data.io import validate_points

        validate_points(points, self.min_points)
        points = np.asarray(points, dtype=np.float64)
        t_start = time.perf_counter()
        timing = {}
        cfg = self.config
        sample = points[sample_indices(points.shape[0], cfg.sample_points, cfg.seed)]
        radius = float(np.mean(np.linalg.norm(sample - sample.mean(0), axis=1)))
        timing["sample"] = (time.perf_counter() - t_start) * 1e3

        best = None
        for mode in self.modes_:
            for which in range(mode.states.shape[0]):
                found = self._register(mode, which, sample, radius, timing)
                if best is None or found["score"] < best["score"]:
                    best = found
        t0 = time.perf_counter()
        sample_labels = best["labels"]
        labels = propagate_labels(sample, sample_labels, points)
        timing["segment"] = timing.get("segment", 0.0) + (time.perf_counter() - t0) * 1e3
        pred = self._to_prediction(best, labels)
        timing["total"] = (time.perf_counter() - t_start) * 1e3
        pred.timing_ms = timing
        return pred

    def _register(self, mode: _Mode, which: int, sample: np.ndarray, radius: float, timing: dict) -> dict:
        """Global similarity ICP from the best-ranked anchors, then per-part rigid ICP, against
        the template of ``mode`` posed at its typical states ``which``."""
        cfg, cat = self.config, self.category_spec
        t0 = time.perf_counter()
        template = mode.posed(cat.joints, which)
        centre_t, radius_t = template.centre, template.radius
        s0 = radius_t / radius
        centre_x = sample.mean(0)
        # Candidate q = s0 * R_a (x - centre_x) + centre_t for each of the 60 anchors, ranked by
        # the one-directional chamfer from the scan to the template.
        rots = icosahedral_rotations().astype(np.float32)
        x0 = ((sample - centre_x) * s0).astype(np.float32)[None]
        y0 = (template.whole - centre_t).astype(np.float32)[None]
        costs, _ = select_anchor(x0, y0, rots, None, exact=True)
        order = np.argsort(costs[0], kind="stable")[: cfg.top_anchors]
        coarse = sample[:: max(1, sample.shape[0] // 256)]
        best = None
        for a in order:
            init = np.eye(4)
            init[:3, :3] = s0 * rots[a]
            init[:3, 3] = centre_t - s0 * rots[a] @ centre_x
            T, _, _ = _icp(coarse, template.cloud, init, cfg.coarse_dist * radius_t, True, 30)
            score = _truncated_chamfer(_apply(T, coarse), template.tree, cfg.coarse_dist * radius_t)
            if best is None or score < best[0]:
                best = (score, T)
        timing["global"] = timing.get("global", 0.0) + (time.perf_counter() - t0) * 1e3

        # Per part: scan -> that part's rest frame is the global map followed by the inverse of
        # the part's motion at the template's typical state.
        t0 = time.perf_counter()
        T_parts = [np.linalg.inv(M) @ best[1] for M in template.motions]
        trees, part_clouds = mode.part_index()
        dist = cfg.fine_dist * radius_t
        for _ in range(cfg.refine_rounds):
            labels = _nearest_part(sample, T_parts, trees)
            for p in range(cat.num_parts):
                mine = sample[labels == p]
                if mine.shape[0] >= 8:
                    T_parts[p], _, _ = _icp(mine, part_clouds[p], T_parts[p], dist, False, 20)
        labels, residual = _nearest_part(sample, T_parts, trees, with_distance=True)
        score = float(np.mean(np.minimum(residual, cfg.coarse_dist * radius_t)))
        timing["refine"] = timing.get("refine", 0.0) + (time.perf_counter() - t0) * 1e3
        return {"score": score, "T_parts": T_parts, "labels": labels, "mode": mode}

    def _to_prediction(self, found: dict, labels: np.ndarray) -> Prediction:
        cat, mode = self.category_spec, found["mode"]
        parts, sizes = [], []
        for p, T in enumerate(found["T_parts"]):
            s, R, u = _split_similarity(T)
            parts.append(PartPose(p, cat.parts[p], nearest_rotation(R.T), -R.T @ u / s))
            sizes.append(s)
        joints = []
        for j, spec in enumerate(cat.joints):
            parent, child = parts[spec.parent], parts[spec.child]
            s = sizes[spec.parent]
            d_canon = mode.directions[j]
            direction = parent.rotation @ d_canon
            pivot = parent.rotation @ (mode.pivots[j] / s) + parent.translation
            if spec.type == PRISMATIC:
                rel = parent.rotation.T @ (child.translation - parent.translation)
                state = float(rel @ d_canon)
            else:
                R_rel = parent.rotation.T @ child.rotation
                state = float(Rotation.from_matrix(R_rel).as_rotvec() @ d_canon)
            joints.append(JointEstimate(spec.parent, spec.child, spec.type, pivot,
                                        direction / np.linalg.norm(direction), state))
        return Prediction(self.category, self.name, parts, joints, labels.astype(np.int64))

    # ------------------------------------------------------------ save/load
    def save(self, path: str) -> None:
        if not hasattr(self, "modes_"):
            raise NotFittedError("cannot save an icp method that was neither fitted nor loaded")
        arrays = {
            "format_version": np.array(FORMAT_VERSION),
            "method": np.array(self.name),
            "category": np.array(self.category),
            "num_modes": np.array(len(self.modes_)),
            "config": np.array(json.dumps(asdict(self.config))),
        }
        for m, mode in enumerate(self.modes_):
            for p, cloud in enumerate(mode.parts):
                arrays[f"mode{m}_part{p}"] = cloud
            arrays[f"mode{m}_pivots"] = mode.pivots
            arrays[f"mode{m}_directions"] = mode.directions
            arrays[f"mode{m}_states"] = mode.states
        with atomic_output(path) as fh:
            np.savez_compressed(fh, **arrays)

    @classmethod
    def load(cls, path: str) -> "ICPMethod":
        import zipfile

        try:
            with np.load(path, allow_pickle=False) as z:
                if str(z["method"]) != cls.name or int(z["format_version"]) != FORMAT_VERSION:
                    raise BadInputError(f"not an icp model of format {FORMAT_VERSION}", path)
                method = cls(str(z["category"]))
                config = json.loads(str(z["config"]))
                config["state_quantiles"] = tuple(config["state_quantiles"])
                method.config = ICPConfig(**config)
                cat = method.category_spec
                method.modes_ = [
                    _Mode(
                        parts=[z[f"mode{m}_part{p}"].astype(np.float64) for p in range(cat.num_parts)],
                        pivots=z[f"mode{m}_pivots"].reshape(cat.num_joints, 3),
                        directions=z[f"mode{m}_directions"].reshape(cat.num_joints, 3),
                        states=z[f"mode{m}_states"].reshape(-1, cat.num_joints),
                    )
                    for m in range(int(z["num_modes"]))
                ]
        except BadInputError as err:
            raise BadInputError(err.problem, path) from None
        except (OSError, KeyError, ValueError, TypeError, EOFError, zipfile.BadZipFile) as err:
            raise BadInputError(f"not a readable icp model ({type(err).__name__}: {one_line(err)})", path) from None
        if not method.modes_ or any(not np.all(np.isfinite(p)) for m in method.modes_ for p in m.parts):
            raise BadInputError("the icp model holds no usable template", path)
        return method


def _thin(points: np.ndarray, n: int, seed: int) -> np.ndarray:
    """At most ``n`` points spread over the cloud: voxel-averaged, then a seeded sample."""
    extent = float(np.max(np.ptp(points, axis=0)))
    cloud = _o3d_cloud(points).voxel_down_sample(max(extent / 60.0, 1e-6))
    thinned = np.asarray(cloud.points)
    if thinned.shape[0] > n:
        thinned = thinned[np.sort(sample_indices(thinned.shape[0], n, seed))]
    return thinned


def _nearest_part(x: np.ndarray, T_parts: list[np.ndarray], trees: list[cKDTree], with_distance=False):
    """(N,) label of the part template nearest to each scan point under that part's transform,
    and with ``with_distance`` the (N,) distance to it (template units)."""
    d = np.stack([tree.query(_apply(T, x))[0] for T, tree in zip(T_parts, trees)])
    labels = np.argmin(d, axis=0)
    if with_distance:
        return labels, d[labels, np.arange(x.shape[0])]
    return labels


def _truncated_chamfer(x: np.ndarray, tree: cKDTree, cap: float) -> float:
    return float(np.mean(np.minimum(tree.query(x)[0], cap)))


"""Part poses refined against the network's own reconstruction (a label-free predict step).

Frames. The network's estimate poses each part p of its reconstruction Y in the input frame,
``x = R_cam_part[p] y + t_cam_part[p]`` (normalised units). The network segments both the input
(``labels``) and Y (``recon_labels``). Each part's pose is refined by point-to-point ICP
(Open3D) of the input's part-p points onto Y's part-p points, started at the network's pose.
The input is a single view, so it is the input that moves onto the complete Y, never the
reverse.

An option of the calibration (``calibrate_net(..., part_icp=True)``), not a default stage. On
60 validation scans each it helped the laptop, the suitcase and the safe (one sample, the paper's
calibration: 17.7 -> 16.5, 18.2 -> 16.4, 46.1 -> 45.3 degrees). Over all nine categories of
the validation split, with the template's frame, it lost: 34.88 -> 35.48 degrees (the washer
42.8 -> 54.1). 30 iterations within 0.1 normalised units; 0.05 and 0.2 read within 0.3 degrees.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: ICP iterations per part.
PART_ICP_ITERATIONS = 30
#: Largest correspondence distance, normalised units (the scan's mean radius is 0.5).
PART_ICP_MAX_DISTANCE = 0.1
#: Fewest points of a part, in the input and in Y, that the refinement moves.
MIN_PART_POINTS = 20


def refine_part_poses(estimate, points_norm: np.ndarray, iterations: int = PART_ICP_ITERATIONS,
                      max_distance: float = PART_ICP_MAX_DISTANCE):
    """A copy of ``estimate`` (:class:`opalign.nn.PartLevelEstimate` with ``recon_labels``) whose
    part poses are refined by ICP (module docstring).

    points_norm (N, 3): the normalised input the estimate was made from. A part with fewer than
    :data:`MIN_PART_POINTS` points in the input or in Y keeps its pose; so does every part of
    an estimate without ``recon_labels``.
    """
    import open3d as o3d

    if estimate.recon_labels is None:
        return estimate
    reg = o3d.pipelines.registration
    R, t = np.array(estimate.R_cam_part, dtype=np.float64), np.array(estimate.t_cam_part, dtype=np.float64)
    points = np.asarray(points_norm, dtype=np.float64)
    recon = np.asarray(estimate.recon, dtype=np.float64)
    for p in range(R.shape[0]):
        source, target = points[estimate.labels == p], recon[estimate.recon_labels == p]
        if len(source) < MIN_PART_POINTS or len(target) < MIN_PART_POINTS:
            continue
        # The part's inverse pose takes the input into Y's frame; ICP refines that motion.
        start = np.eye(4)
        start[:3, :3], start[:3, 3] = R[p].T, -R[p].T @ t[p]
        found = reg.registration_icp(
            o3d.geometry.PointCloud(o3d.utility.Vector3dVector(source)),
            o3d.geometry.PointCloud(o3d.utility.Vector3dVector(target)), max_distance, start,
            reg.TransformationEstimationPointToPoint(), reg.ICPConvergenceCriteria(max_iteration=iterations),
        ).transformation
        R[p], t[p] = found[:3, :3].T, -found[:3, :3].T @ found[:3, 3]
    return dataclasses.replace(estimate, R_cam_part=R, t_cam_part=t)


__all__ = ["MIN_PART_POINTS", "PART_ICP_ITERATIONS", "PART_ICP_MAX_DISTANCE", "refine_part_poses"]

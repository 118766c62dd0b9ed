"""Part poses moved from the instance's reconstruction Y to the shared template Y_base.

Why. The network poses each part of its reconstruction Y, and Y is the template Y_base
deformed for the instance: stretched by a symmetric matrix, then offset (OP-Align sec. 3.2;
:class:`opalign.nn.heads.ReconHead`). A stretch along a slanted direction changes the angle
between two parts: a laptop's lid in Y opens wider or narrower from one instance to the next.
A calibration offset fitted once per part cannot follow that. The template is the same for
every instance, so part poses in its frame can.

How. Y's points are Y_base's, moved, in the same order. For each part p (the network's labels
of Y), the rigid motion (R_p, tau_p) that best maps the part's template points onto its Y
points (Kabsch) is composed into the part's pose: a template point q of part p lies at
``R_cam_part[p] (R_p q + tau_p) + t_cam_part[p]``. The object pose is left alone.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .part_icp import MIN_PART_POINTS


def rigid_fit(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), tau (3,)) minimising sum |R s + tau - t|^2 over matched rows of source and
    target (K, 3), K >= 3 (Kabsch; a proper rotation)."""
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    U, _, Vt = np.linalg.svd((target - mu_t).T @ (source - mu_s))
    flip = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ flip @ Vt
    return R, mu_t - R @ mu_s


def to_template_frame(estimate, template: np.ndarray):
    """A copy of ``estimate`` (:class:`opalign.nn.PartLevelEstimate` with ``recon_labels``)
    whose part poses map the template's frame, not Y's, to the input (module docstring).

    template (M, 3): Y_base, row-matched with ``estimate.recon``. A part with fewer than
    :data:`opalign.inference.part_icp.MIN_PART_POINTS` points of Y keeps its pose; so does every
    part of an estimate without ``recon_labels``.
    """
    if estimate.recon_labels is None:
        return estimate
    base = np.asarray(template, dtype=np.float64)
    recon = np.asarray(estimate.recon, dtype=np.float64)
    R, t = np.array(estimate.R_cam_part, dtype=np.float64), np.array(estimate.t_cam_part, dtype=np.float64)
    for p in range(R.shape[0]):
        rows = estimate.recon_labels == p
        if rows.sum() < MIN_PART_POINTS:
            continue
        R_p, tau_p = rigid_fit(base[rows], recon[rows])
        R[p], t[p] = R[p] @ R_p, R[p] @ tau_p + t[p]
    return dataclasses.replace(estimate, R_cam_part=R, t_cam_part=t)


__all__ = ["rigid_fit", "to_template_frame"]

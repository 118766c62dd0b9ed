"""Per-part offsets from the category's canonical frame to the network's reconstruction frame.

A self-supervised network learns its own reconstruction frame, consistent across instances but
unrelated to the category's canonical frame. The paper's calibration fixes the relation once, per
part (:mod:`opalign.calibrate.offsets` fits it); predict applies it here.

For instance i and part p, the network predicts ``x_norm = R_cam_rec r + t_norm`` for a point r
of the reconstruction part (normalised units), and the offset is
``r = R_rec_canon (q / s_i) + t_rec_canon`` for a canonical point q (metres). Hence
``R_cam_canon = R_cam_rec R_rec_canon`` and ``t_cam_canon = t_cam_rec + s_i R_cam_rec t_rec_canon``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from typing import TYPE_CHECKING

from ..errors import BadInputError, ShapeError
from ..eval.metrics import rotation_error_deg

if TYPE_CHECKING:
    from .observe import Observation


def network_frame_parts(cal_parts: PartOffsets, net_labels: np.ndarray, obs: Observation
                         ) -> tuple[np.ndarray, np.ndarray]:
    """(R (P, 3, 3), t (P, 3)) float64: canonical -> network frame poses, category order."""
    est = obs.estimate
    return apply_offsets(cal_parts, est.R_cam_part[net_labels], est.t_cam_part[net_labels])


def calibrated_parts(cal_parts: PartOffsets, net_labels: np.ndarray, obs: Observation
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(R (P, 3, 3), t (P, 3)) float64: canonical -> scan frame poses, category order."""
    return obs.norm.pose_from_norm(*network_frame_parts(cal_parts, net_labels, obs))


@dataclass
class PartOffsets:
    """Per-part offset from the canonical frame to the reconstruction frame of a learned method.

    R_rec_canon       (P, 3, 3) float64  canonical direction -> reconstruction frame
    t_rec_canon       (P, 3) float64     canonical origin in the reconstruction frame,
                                         normalised units (r = R_rec_canon q / s + t_rec_canon)
    inlier_fraction   (P,) float64       share of instances the RANSAC consensus kept, per part
    num_instances     int                training instances it was estimated from
    """

    R_rec_canon: np.ndarray
    t_rec_canon: np.ndarray
    inlier_fraction: np.ndarray
    num_instances: int

    @property
    def num_parts(self) -> int:
        return int(self.R_rec_canon.shape[0])

    def to_dict(self) -> dict:
        """Plain lists and numbers, for a checkpoint or JSON."""
        return {
            "R_rec_canon": np.asarray(self.R_rec_canon, dtype=np.float64).tolist(),
            "t_rec_canon": np.asarray(self.t_rec_canon, dtype=np.float64).tolist(),
            "inlier_fraction": np.asarray(self.inlier_fraction, dtype=np.float64).tolist(),
            "num_instances": int(self.num_instances),
        }

    @classmethod
    def from_dict(cls, obj: dict) -> "PartOffsets":
        """Inverse of :meth:`to_dict`; :class:`BadInputError` on a malformed object."""
        try:
            R = np.asarray(obj["R_rec_canon"], dtype=np.float64)
            t = np.asarray(obj["t_rec_canon"], dtype=np.float64)
            frac = np.asarray(obj["inlier_fraction"], dtype=np.float64)
            num = int(obj["num_instances"])
        except (KeyError, TypeError, ValueError) as err:
            raise BadInputError(f"not a calibration object ({err})") from None
        P = R.shape[0] if R.ndim == 3 else -1
        if R.shape != (P, 3, 3) or t.shape != (P, 3) or frac.shape != (P,):
            raise BadInputError(
                f"calibration arrays disagree: R_rec_canon {R.shape}, t_rec_canon {t.shape}, "
                f"inlier_fraction {frac.shape}; expected (P, 3, 3), (P, 3), (P,)"
            )
        return cls(R, t, frac, num)

    def __repr__(self) -> str:
        angles = rotation_error_deg(self.R_rec_canon, np.eye(3))
        parts = ", ".join(
            f"part {p}: rot {a:.1f} deg, t {np.round(t, 3).tolist()}, inliers {f:.0%}"
            for p, (a, t, f) in enumerate(zip(angles, self.t_rec_canon, self.inlier_fraction))
        )
        return f"PartOffsets(num_instances={self.num_instances}, {parts})"


def apply_offsets(
    calibration: PartOffsets,
    R_pred: np.ndarray,
    t_pred: np.ndarray,
    scale_pred: np.ndarray | float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Canonical -> camera part poses from predicted reconstruction -> camera part poses.

    R_pred (..., P, 3, 3), t_pred (..., P, 3) float; scale_pred (...) or a float or None (= 1),
    the normalisation factor of each scan as in :func:`fit_part_offsets`.
    Returns R (..., P, 3, 3) = R_pred R_rec_canon and
    t (..., P, 3) = t_pred + scale R_pred t_rec_canon, float64.
    """
    R_pred = np.asarray(R_pred, dtype=np.float64)
    t_pred = np.asarray(t_pred, dtype=np.float64)
    P = calibration.num_parts
    if R_pred.ndim < 3 or R_pred.shape[-3:] != (P, 3, 3):
        raise ShapeError("R_pred", f"(..., {P}, 3, 3)", R_pred.shape)
    if t_pred.shape != R_pred.shape[:-1]:
        raise ShapeError("t_pred", str(R_pred.shape[:-1]), t_pred.shape)
    scale = np.ones(R_pred.shape[:-3]) if scale_pred is None else np.asarray(scale_pred, float)
    try:
        scale = np.broadcast_to(scale, R_pred.shape[:-3])
    except ValueError:
        raise ShapeError("scale_pred", str(R_pred.shape[:-3]), scale.shape) from None
    R = R_pred @ calibration.R_rec_canon
    t_offset = np.einsum("...ij,...j->...i", R_pred, calibration.t_rec_canon)
    t = t_pred + scale[..., None, None] * t_offset
    return R, t

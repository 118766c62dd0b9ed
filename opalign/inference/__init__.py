"""Predict-time steps of the opalign method: they read no ground truth and fit nothing."""

from .part_icp import PART_ICP_ITERATIONS, PART_ICP_MAX_DISTANCE, refine_part_poses
from .template_frame import rigid_fit, to_template_frame

__all__ = ["PART_ICP_ITERATIONS", "PART_ICP_MAX_DISTANCE", "refine_part_poses", "rigid_fit", "to_template_frame"]

"""Predict-time code of the opalign method: it reads no ground truth and fits nothing.

In the order predict runs it: :mod:`.observe` (the seeded samples, their normalisation and
the network's run on them in one batch, with :mod:`.template_frame` and :mod:`.part_icp`), then
:mod:`.stages` (the named stages from the network's estimate to parts, joints and labels, with
the supervised stages' :mod:`.frame_modes`, :mod:`.face_snap`, :mod:`.viewpoint`,
:mod:`.search`, :mod:`.restarts` and :mod:`.state_lines`), then :mod:`.consensus` over samples.
:mod:`.calibration` is what a calibration fixed, and :mod:`.model_file` the model file that
holds it.
"""

from .part_icp import PART_ICP_ITERATIONS, PART_ICP_MAX_DISTANCE, refine_part_poses
from .template_frame import rigid_fit, to_template_frame

__all__ = ["PART_ICP_ITERATIONS", "PART_ICP_MAX_DISTANCE", "refine_part_poses", "rigid_fit", "to_template_frame"]

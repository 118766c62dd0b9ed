"""Calibration: the one door for ground truth.

A trained network predicts in its own learned frame, with its own part labels. A calibration maps
them to the category's conventions, fitted from a few labelled scans. Modules:
:mod:`.paper` (the paper's label permutation, part offsets and joint axes), :mod:`.offsets`
(the offsets' RANSAC), :mod:`.supervised` (the opt-in stages fitted on GT), :mod:`.template`,
:mod:`.modes` and :mod:`.states` (their fits), :mod:`.stages` (the stage sets and
:func:`calibrate_net`). Nothing outside this package reads ground truth.
"""

from .config import CalibrationConfig, calibration_config
from .stages import CALIBRATION_STAGES, calibrate_net, calibrate_stages, check_stages

__all__ = ["CALIBRATION_STAGES", "CalibrationConfig", "calibrate_net", "calibrate_stages", "calibration_config",
           "check_stages"]

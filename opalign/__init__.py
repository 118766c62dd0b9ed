"""opalign: category-level articulated object pose estimation from one single-view point cloud.

Frames and units (SPEC section 1): camera frame is OpenCV (x right, y down, z forward), metres
everywhere a user sees them; a part pose maps canonical rest-frame points to the camera,
``x = R q + t``; row-major point arrays apply ``X @ R.T + t``.
"""

__version__ = "0.3.0"

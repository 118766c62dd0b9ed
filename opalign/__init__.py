"""opalign: category-level articulated object pose estimation from one single-view point cloud.

Frames and units (SPEC section 1): camera frame is OpenCV (x right, y down, z forward), metres
everywhere a user sees them; a part pose maps canonical rest-frame points to the camera,
``x = R q + t``; row-major point arrays apply ``X @ R.T + t``.
"""

import os

__version__ = "0.2.0"

# Numba's kernels and torch share one OpenMP runtime, whose default spin-waiting makes parallel
# kernels 10-60x slower as soon as another busy process shares the cores (measured on 2 cores:
# 1024 x 1024 nearest neighbour 0.13 ms idle, 8-16 ms beside other jobs, 0.2-0.3 ms there with
# passive waiting). The runtime reads this once, when torch or numba first loads it; a user's
# own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

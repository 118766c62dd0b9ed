"""Sensor cues: two facts every single-view scan carries that are not labels.

Frames. A scan is in its camera's frame (OpenCV: x right, y down, z forward, the camera at the
origin). Two directions follow from that alone, whatever the object:

- ``up``: the camera's up axis, -y. A camera held roughly level points it near gravity's up
  (within its pitch and roll).
- ``view``: the unit vector from the object's points' centroid towards the camera (the
  origin). It tells which side of the object was seen.

Both rotate with the points: a rotation R of the scan turns them into R up and R view. So they
can enter an SO(3)-equivariant network as vector inputs without breaking its equivariance
(OP-Align does not use them; DESIGN.md names them as cues).
"""

from __future__ import annotations

import numpy as np

#: The camera's up axis in its own frame (OpenCV convention: y points down).
CAMERA_UP = np.array([0.0, -1.0, 0.0])

#: Below this distance (metres) from the camera the centroid gives no view direction: the
#: points were not written in a camera frame (a centred object file, say).
MIN_VIEW_DISTANCE = 1e-6


def sensor_cues(centroid_cam) -> np.ndarray:
    """(2, 3) float64: rows ``up`` and ``view`` (module docstring) of a scan whose points have
    the centroid ``centroid_cam`` (3,) in the camera frame, metres.

    ``view`` is all zeros where the centroid sits at the camera (:data:`MIN_VIEW_DISTANCE`):
    such a scan is not in a camera frame, and a zero cue constrains nothing.
    """
    centroid = np.asarray(centroid_cam, dtype=np.float64).reshape(3)
    distance = float(np.linalg.norm(centroid))
    view = -centroid / distance if distance > MIN_VIEW_DISTANCE else np.zeros(3)
    return np.stack([CAMERA_UP, view])


def sensor_frame(cues: np.ndarray) -> np.ndarray:
    """(3, 3) float64 rotation R_sensor_cam whose rows are x = y cross z, y = ``up``, and z =
    ``view`` made orthogonal to ``up``: the frame in which the camera's up is +y and the camera
    lies towards +z. cues (2, 3) as :func:`sensor_cues` returns them; a zero or vertical
    ``view`` falls back to the camera's -z (the camera looking straight ahead)."""
    up = np.asarray(cues[0], dtype=np.float64)
    up = up / np.linalg.norm(up)
    view = np.asarray(cues[1], dtype=np.float64)
    front = view - up * (view @ up)
    if np.linalg.norm(front) < 1e-6:
        front = np.array([0.0, 0.0, -1.0]) - up * (-up[2])
    front = front / np.linalg.norm(front)
    return np.stack([np.cross(up, front), up, front])


__all__ = ["CAMERA_UP", "MIN_VIEW_DISTANCE", "sensor_cues", "sensor_frame"]

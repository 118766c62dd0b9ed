"""Sensor cues: the camera's up and the direction to the camera, and the frame they span."""

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from opalign.data.cues import CAMERA_UP, sensor_cues, sensor_frame

finite = st.floats(-5, 5, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, 3, elements=finite))
def test_view_points_from_the_centroid_to_the_camera(centroid):
    cues = sensor_cues(centroid)
    np.testing.assert_array_equal(cues[0], CAMERA_UP)
    if np.linalg.norm(centroid) > 1e-6:
        np.testing.assert_allclose(cues[1], -centroid / np.linalg.norm(centroid))
    else:
        np.testing.assert_array_equal(cues[1], 0.0)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, 3, elements=finite))
@example(np.array([1.1920929e-07, 1.0, 0.0]))  # a view along the up axis, drawn once
def test_sensor_frame_is_a_rotation_sending_up_to_y_and_view_towards_z(centroid):
    cues = sensor_cues(centroid)
    R = sensor_frame(cues)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) > 0.999
    np.testing.assert_allclose(R @ CAMERA_UP, [0, 1, 0], atol=1e-9)
    view = R @ cues[1]
    # A view along the up axis has no horizontal part to turn towards +z (the fallback frame).
    horizontal = np.linalg.norm(cues[1] - CAMERA_UP * (cues[1] @ CAMERA_UP))
    if horizontal > 1e-6:
        assert abs(view[0]) < 1e-9 and view[2] >= -1e-9


def test_a_scan_in_front_of_a_level_camera():
    R = sensor_frame(sensor_cues([0.0, 0.0, 2.0]))
    np.testing.assert_allclose(R, np.diag([1.0, -1.0, -1.0]), atol=1e-12)

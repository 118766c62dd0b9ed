"""The label-free frame agreement signal against its definition."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.train.agreement import frame_agreement

CUES = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_a_common_frame_agrees_fully(seed):
    """Clouds turned by R_b with cues turned alike, brought back by a common frame: 1."""
    gen = np.random.default_rng(seed)
    turns = Rotation.random(8, random_state=gen).as_matrix()
    common = Rotation.random(random_state=gen).as_matrix()
    cues = np.einsum("bij,cj->bci", turns, CUES)
    R = common @ np.swapaxes(turns, 1, 2)
    got = frame_agreement(R, cues)
    assert abs(got["agree_up"] - 1) < 1e-9 and abs(got["agree_view"] - 1) < 1e-9


def test_flipped_frames_cancel_and_random_ones_are_low():
    cues = np.stack([CUES] * 2)
    flip = np.diag([-1.0, -1.0, 1.0])
    got = frame_agreement(np.stack([np.eye(3), flip]), cues)
    assert got["agree_up"] < 1e-12 and abs(got["agree_view"] - 1) < 1e-12
    gen = np.random.default_rng(0)
    R = Rotation.random(4000, random_state=gen).as_matrix()
    assert frame_agreement(R, np.stack([CUES] * 4000))["agree_up"] < 0.05


def test_zero_view_cues_are_left_out():
    cues = np.stack([CUES, [CUES[0], np.zeros(3)]])
    got = frame_agreement(np.stack([np.eye(3), np.diag([1.0, -1.0, -1.0])]), cues)
    assert abs(got["agree_view"] - 1) < 1e-12 and got["agree_up"] < 1e-12
    assert frame_agreement(np.eye(3)[None], None) == {}

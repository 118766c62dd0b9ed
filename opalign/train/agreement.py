"""A label-free signal of frame consistency: do the clouds agree where the camera was?

Every scan carries its sensor cues (:mod:`opalign.data.cues`): the camera's up axis and the
direction to the camera. The object-level motion takes them into the network's reconstruction
frame. Where that frame is one canonical frame for every instance, their images cluster: a
camera held level, on the side users face, lands at about the same place for every scan. Where
the frame flips between instances (a box turned about its axes), the images scatter.

The signal is the mean resultant length of the images, |mean_b R_b c_b|: 1 when all clouds agree,
about 0 for directions spread uniformly (about 1/sqrt(B) for B random ones). No ground truth
enters it: training prints it and the model's record keeps it.
"""

from __future__ import annotations

import numpy as np


def frame_agreement(R_canon_cam: np.ndarray, cues: np.ndarray | None) -> dict:
    """{"agree_up", "agree_view"}: the mean resultant lengths (module docstring) of the cues'
    images over a batch; {} without cues.

    R_canon_cam (B, 3, 3): the clouds' object-level rotations (input frame -> reconstruction
    frame); cues (B, 2, 3): their sensor cues in the input frame, rows up and view. A zero
    ``view`` cue (a scan not in a camera frame) is left out of its mean.
    """
    if cues is None:
        return {}
    out = {}
    for row, name in ((0, "agree_up"), (1, "agree_view")):
        cue = np.asarray(cues[:, row], dtype=np.float64)
        given = np.linalg.norm(cue, axis=-1) > 0
        if not given.any():
            continue
        images = np.einsum("bij,bj->bi", np.asarray(R_canon_cam, dtype=np.float64)[given], cue[given])
        images /= np.linalg.norm(images, axis=-1, keepdims=True)
        out[name] = float(np.linalg.norm(images.mean(axis=0)))
    return out


__all__ = ["frame_agreement"]

"""The first predict stages: the seeded sample of a scan, its normalisation, the network's run.

Frames: ``points`` are scan-frame metres; the network sees the sample normalised
(:class:`opalign.data.normalise.Normalisation`, ``x = s x_n + c``). Column vectors, x = R q + t.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np

from ..data.cues import sensor_cues
from ..data.normalise import Normalisation, sample_indices
from ..data.strays import sample_without_strays
from .face_snap import surface_normals
from .part_icp import refine_part_poses
from .template_frame import to_template_frame


@dataclass
class Observation:
    """The network's view of one cloud.

    rows (n,) int64: the sampled input points; sample (n, 3) float64 those points, scan frame;
    norm: the sample's normalisation; estimate: :class:`opalign.nn.PartLevelEstimate` of the
    normalised sample; timing_ms: "sample", "network" stages.
    """

    rows: np.ndarray
    sample: np.ndarray
    norm: Normalisation
    estimate: object
    timing_ms: dict

    @functools.cached_property
    def normals(self) -> tuple[np.ndarray, np.ndarray]:
        """The sample's :func:`opalign.inference.face_snap.surface_normals` (normals, flatness),
        computed once for the box frame and the turn classifier."""
        return surface_normals(self.sample)


def observe(net, points: np.ndarray, num_points: int, seed: int, drop_strays: bool = True,
            part_icp: bool = False, template_frame: bool = False) -> Observation:
    """Sample ``num_points`` of ``points`` (N, 3) (seeded; :func:`sample_indices`, or where
    ``drop_strays`` :func:`opalign.data.strays.sample_without_strays`), normalise the sample as
    training normalises its clouds, and run ``net.predict`` on it with the sample's sensor cues;
    where ``part_icp``, refine its part poses (:func:`opalign.inference.refine_part_poses`);
    where ``template_frame``, pose the parts from the template's frame
    (:func:`opalign.inference.to_template_frame`)."""
    start = time.perf_counter()
    rows = (sample_without_strays(points, num_points, seed) if drop_strays
            else sample_indices(len(points), num_points, seed))
    sample = np.asarray(points[rows], dtype=np.float64)
    norm = Normalisation.from_points(sample)
    points_norm = norm.to_norm(sample).astype(np.float32)
    sampled = time.perf_counter()
    estimate = net.predict(points_norm, cues=sensor_cues(norm.center))
    if part_icp:
        estimate = refine_part_poses(estimate, points_norm)
    if template_frame:
        estimate = to_template_frame(estimate, net.recon_head.template.detach().cpu().numpy())
    done = time.perf_counter()
    return Observation(rows, sample, norm, estimate,
                       {"sample": (sampled - start) * 1e3, "network": (done - sampled) * 1e3})

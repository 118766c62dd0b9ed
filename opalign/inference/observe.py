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
    """The :class:`Observation` of one seeded sample of ``points`` (N, 3); see :func:`observe_batch`."""
    return observe_batch(net, points, num_points, [seed], drop_strays, part_icp, template_frame)[0]


def observe_batch(net, points: np.ndarray, num_points: int, seeds, drop_strays: bool = True,
                  part_icp: bool = False, template_frame: bool = False) -> list[Observation]:
    """One :class:`Observation` per seed of ``seeds``: sample ``num_points`` of ``points`` (N, 3)
    (seeded; :func:`sample_indices`, or where ``drop_strays``
    :func:`opalign.data.strays.sample_without_strays`), normalise each sample as training
    normalises its clouds, and run the samples through ``net.predict_batch`` in one pass, with
    their sensor cues; where ``part_icp``, refine each estimate's part poses
    (:func:`opalign.inference.refine_part_poses`); where ``template_frame``, pose the parts from
    the template's frame (:func:`opalign.inference.to_template_frame`). Each observation's
    timing_ms holds its share of the batch's time."""
    start = time.perf_counter()
    samples = []
    for seed in seeds:
        rows = (sample_without_strays(points, num_points, seed) if drop_strays
                else sample_indices(len(points), num_points, seed))
        sample = np.asarray(points[rows], dtype=np.float64)
        norm = Normalisation.from_points(sample)
        samples.append((rows, sample, norm, norm.to_norm(sample).astype(np.float32)))
    sampled = time.perf_counter()
    estimates = net.predict_batch(np.stack([s[3] for s in samples]),
                                  cues=np.stack([sensor_cues(s[2].center) for s in samples]))
    template = net.recon_head.template.detach().cpu().numpy() if template_frame else None
    observations = []
    for (rows, sample, norm, points_norm), estimate in zip(samples, estimates):
        if part_icp:
            estimate = refine_part_poses(estimate, points_norm)
        if template_frame:
            estimate = to_template_frame(estimate, template)
        observations.append(Observation(rows, sample, norm, estimate, {}))
    done = time.perf_counter()
    for obs in observations:
        obs.timing_ms.update(sample=(sampled - start) * 1e3 / len(observations),
                             network=(done - sampled) * 1e3 / len(observations))
    return observations

"""Predict on one cloud: each sample's run through the stages, the consensus, every point's label.

A full scan holds more points than the network reads. Predict runs the stages on a few seeded
samples (:data:`opalign.inference.consensus.SAMPLES`, or one where the calibration's rule says
"one" or the scan is no larger than a sample), the network on all of them in one batch, keeps
one run by the consensus rule, and gives every input point the label of its nearest sampled
point.
"""

from __future__ import annotations

import contextlib
import time
from typing import NamedTuple

import numpy as np

from ..categories import Category
from ..data.normalise import propagate_labels
from ..prediction import JointEstimate, PartPose
from ..runtime import single_threaded
from .calibration import NetCalibration
from .consensus import SAMPLES, chosen_sample
from .observe import Observation, observe_batch
from .stages import assemble


class SampleRun(NamedTuple):
    """The stages run on one sample: its observation, parts, joints, the sample's labels (n,)
    int64, the articulation search's fit cost (None without a search), timing_ms of its stages
    ("sample", "network", "calibrate")."""

    obs: Observation
    parts: list[PartPose]
    joints: list[JointEstimate]
    labels: np.ndarray
    cost: float | None
    timing_ms: dict


def sample_runs(net, calibration: NetCalibration, category: Category, points: np.ndarray, num_points: int,
                seeds: range) -> list[SampleRun]:
    """The stages run on the sample of ``points`` (N, 3) float64 drawn with each of ``seeds``
    (one where the points are no more than a sample: every sample would hold them all)."""
    seeds = seeds[:1] if len(points) <= num_points else seeds
    # One cloud is too small work for two threads (opalign.runtime), for the network and for
    # the articulation search's kernels alike; a batch of samples is not, for the network.
    # A CUDA network is unaffected.
    with contextlib.nullcontext() if len(seeds) > 1 else single_threaded():
        observations = observe_batch(net, points, num_points, seeds, calibration.drop_strays,
                                     calibration.part_icp, calibration.template_frame)
    runs = []
    with single_threaded():
        for obs in observations:
            start = time.perf_counter()
            parts, joints, labels, cost = assemble(calibration, category, obs)
            runs.append(SampleRun(obs, parts, joints, labels, cost,
                                  {**obs.timing_ms, "calibrate": (time.perf_counter() - start) * 1e3}))
    return runs


def consensus_run(rule: str, runs: list[SampleRun]) -> SampleRun:
    """The run the consensus ``rule`` keeps (:func:`opalign.inference.consensus.chosen_sample`)."""
    return runs[chosen_sample(rule, np.stack([[p.rotation for p in run.parts] for run in runs]),
                              [run.cost for run in runs])]


def samples_for(rule: str) -> int:
    """How many samples the consensus ``rule`` reads."""
    return 1 if rule == "one" else SAMPLES


def point_labels(run: SampleRun, points: np.ndarray) -> tuple[np.ndarray, float]:
    """(every point's label (N,) int64: its nearest sampled point's; the milliseconds it took)."""
    start = time.perf_counter()
    labels = propagate_labels(run.obs.sample, run.labels, np.asarray(points, dtype=np.float64), run.obs.rows)
    return labels, (time.perf_counter() - start) * 1e3


__all__ = ["SampleRun", "consensus_run", "point_labels", "sample_runs", "samples_for"]

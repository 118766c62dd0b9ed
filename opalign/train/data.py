"""Training data: preloaded point pools, the per-step batches, and the calibration set kept apart.

Frames. A pool holds one scan's object points in the network frame of that scan (centred on
their mean, scaled to mean radius 0.5; :class:`opalign.data.normalise.Normalisation`), float32.
A batch cloud is ``num_points`` of a pool, rotated by a random rotation, jittered, then
normalised again (its own centre and mean radius), as ``predict`` normalises its sample.

Ground truth never reaches the training loop: :class:`TrainingSet` keeps it, untouched, in
``calibration`` (:class:`CalibrationScan` records), which only :mod:`opalign.calibrate`
reads.

Batches are a pure function of (seed, step): the clouds of step ``t`` come from a generator
seeded with ``(seed, t)``, so a resumed run draws what the uninterrupted one would have, and a
distributed run draws the same global batch, each process taking its slice.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, NamedTuple, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..categories import BUILTIN
from ..data.cues import sensor_cues, sensor_frame
from ..data.generate import generate_scan, generate_scans
from ..data.io import list_scans, read_scan, scan_from_arrays
from ..data.noise import add_stray_returns
from ..data.normalise import MEAN_RADIUS, Normalisation, sample_indices
from ..data.scan import Scan
from ..errors import BadInputError
from .config import TrainConfig

#: Fewest object points of a training scan: below, its pool would be mostly repeats.
MIN_SCAN_POINTS = 64


@dataclass
class CalibrationScan:
    """What the calibration keeps of one training scan: points (K, 3) float64, a seeded sample
    of its object points in the scan frame; rows (K,) int64 their indices among the scan's
    points; gt the scan's untouched ground truth (its labels index all the scan's points);
    instance: the object instance it shows, where the scan says (``Scan.extras["instance"]``),
    else None."""

    points: np.ndarray
    rows: np.ndarray
    gt: object
    path: str | None
    instance: int | None = None


@dataclass
class TrainingSet:
    """pools (S, K, 3) float32: each training scan's object points (a seeded sample of K),
    network frame. calibration: the scans with GT, reduced to their pools, that only the
    calibration step reads. source: where the scans came from, for the run's record. cues
    (S, 2, 3) float32: each pool's sensor cues (:func:`opalign.data.cues.sensor_cues`), in the
    pool's frame (the network frame is the scan frame centred and scaled, so unrotated)."""

    pools: np.ndarray
    calibration: list[CalibrationScan]
    source: str
    cues: np.ndarray | None = None


class ReducedScan(NamedTuple):
    """What training keeps of one scan: pool (K, 3) float32 network frame; record, the
    calibration's record or None; cues (2, 3) float32 the scan's sensor cues."""

    pool: np.ndarray
    record: CalibrationScan | None
    cues: np.ndarray


def reduce_scan(scan: Scan, index: int, config: TrainConfig) -> ReducedScan:
    """The :class:`ReducedScan` of training scan number ``index``; the scan itself can then
    be dropped (a rendered scan is megabytes). The record is kept for scans with GT numbered
    below ``config.calibration_scans``.

    A scan of another category, or with fewer than :data:`MIN_SCAN_POINTS` points, raises
    :class:`BadInputError` naming it (a smaller one is resampled with repeats to the pool
    size). The GT is kept as it is, not read.
    """
    if scan.category is not None and scan.category != config.category:
        raise BadInputError(f"is a {scan.category!r} scan, training {config.category!r}", scan.path)
    if scan.num_points < MIN_SCAN_POINTS:
        raise BadInputError(f"has {scan.num_points} object points, training needs {MIN_SCAN_POINTS}",
                            scan.path)
    rows = sample_indices(scan.num_points, config.pool_points, config.seed * 1_000_003 + index)
    points = np.asarray(scan.points[rows], dtype=np.float64)
    norm = Normalisation.from_points(points)
    pool = norm.to_norm(points).astype(np.float32)
    # Only the first scans calibrate: keeping every scan's full-size GT would cost gigabytes.
    calibrates = scan.gt is not None and index < config.calibration_scans
    record = CalibrationScan(points, rows, scan.gt, scan.path, scan.extras.get("instance")) if calibrates else None
    return ReducedScan(pool, record, sensor_cues(norm.center).astype(np.float32))


def build_training_set(reduced: Sequence[ReducedScan], config: TrainConfig, source: str) -> TrainingSet:
    """The training set from :func:`reduce_scan` results in scan order. Scans need no GT: the
    calibration reads that of the first ``config.calibration_scans`` that hold it, if any."""
    if not reduced:
        raise BadInputError(f"no training scans for {config.category!r}", source)
    calibration = [r.record for r in reduced if r.record is not None][: config.calibration_scans]
    return TrainingSet(np.stack([r.pool for r in reduced]), calibration, source,
                       np.stack([r.cues for r in reduced]))


def generated_scans(config: TrainConfig, workers: int = 1, rank: int = 0, world: int = 1) -> Iterator[tuple[int, Scan]]:
    """(index, scan) of the training scans of ``config`` made by the generator, in memory, one
    at a time (train split, seed ``config.seed``, ``config.num_instances`` objects). With
    ``world`` > 1, only scans ``rank, rank + world, ...`` (the caller gathers the shares)."""
    if config.category not in BUILTIN:
        raise BadInputError(f"the generator makes only the built-in categories, not {config.category!r}: "
                            "train on a folder of its scans (--data)")
    if workers > 1 and world == 1:
        records = generate_scans(config.category, config.num_scans, seed=config.seed, split="train",
                                 instances=config.num_instances, workers=workers)
        for index, record in enumerate(records):
            yield index, scan_from_arrays(record)
        return
    for index in range(rank, config.num_scans, world):
        record = generate_scan(config.category, index, instances=config.num_instances, seed=config.seed,
                               split="train")
        yield index, scan_from_arrays(record)


def folder_scans(folder: str | os.PathLike, rank: int = 0, world: int = 1) -> Iterator[tuple[int, Scan]]:
    """(index, scan) of every scan file under ``folder`` (sorted by path, as the evaluation lists
    them), read one at a time; with ``world`` > 1 only this process's share."""
    for index, path in enumerate(list_scans(str(folder))):
        if index % world == rank:
            yield index, read_scan(path)


def count_folder_scans(folder: str | os.PathLike) -> int:
    return len(list_scans(str(folder)))


def data_source(config: TrainConfig, folder: str | os.PathLike | None) -> str:
    """How the record names the data: the folder, or the generator's arguments."""
    if folder is not None:
        return str(Path(folder))
    return (f"generated: {config.num_scans} train scans of {config.num_instances} {config.category} "
            f"instances, seed {config.seed}")


def normalise_clouds(clouds: np.ndarray) -> np.ndarray:
    """(B, N, 3) -> (B, N, 3) float32: each cloud centred and scaled to mean radius 0.5."""
    centred = clouds - clouds.mean(axis=1, keepdims=True)
    radius = np.linalg.norm(centred, axis=-1).mean(axis=1)
    return (centred * (MEAN_RADIUS / np.maximum(radius, 1e-12))[:, None, None]).astype(np.float32)


class StepDraws(NamedTuple):
    """The random choices of one step's global batch (B clouds of N points).

    which (B,) int64 pool of each cloud; rows (B, N) int64 distinct pool points of each;
    R (B, 3, 3) float64 proper rotations; noise (B, N, 3) float64 jitter, and the outliers'
    offsets on the points they move.
    """

    which: np.ndarray
    rows: np.ndarray
    R: np.ndarray
    noise: np.ndarray


def step_draws(config: TrainConfig, step: int, num_pools: int, pool_size: int) -> StepDraws:
    """The draws of ``step``: a function of (config.seed, step) and the pool shape only."""
    rng = np.random.default_rng([config.seed, step])
    B, N = config.batch_size, config.num_points
    which = rng.integers(0, num_pools, size=B)
    rows = np.stack([rng.choice(pool_size, N, replace=False) for _ in range(B)])
    R = Rotation.random(B, random_state=rng).as_matrix()
    noise = rng.normal(scale=config.noise, size=(B, N, 3))
    if config.outliers > 0:
        # Drawn after the rest, so that a run without outliers keeps its draws.
        add_stray_returns(noise, rng, config.outliers, config.outlier_spread)
    return StepDraws(which, rows, R, noise)


def step_batch(pools: np.ndarray, config: TrainConfig, step: int, rank: int = 0, world: int = 1) -> np.ndarray:
    """The clouds (B / world, N, 3) float32 process ``rank`` trains on at ``step``.

    The global batch (B = config.batch_size) depends only on (config.seed, step)
    (:func:`step_draws`): scans drawn uniformly with replacement, ``config.num_points`` pool
    points without replacement each, rotated by a uniformly random rotation, jittered by
    Gaussian noise of ``config.noise`` (a ``config.outliers`` share of the points moved off
    further), then :func:`normalise_clouds`; process ``rank`` of
    ``world`` takes the rank-th of ``world`` equal slices.
    """
    return step_inputs(pools, None, config, step, rank, world)[0]


def step_inputs(pools: np.ndarray, cues: np.ndarray | None, config: TrainConfig, step: int, rank: int = 0,
                world: int = 1) -> tuple[np.ndarray, np.ndarray | None]:
    """(the clouds of :func:`step_batch`, their sensor cues (B / world, 2, 3) float32 turned by
    the same rotations, or None without ``cues``), from one draw. cues (S, 2, 3): the training
    set's, row-matched with ``pools``."""
    draws = step_draws(config, step, pools.shape[0], pools.shape[1])
    share = config.batch_size // world
    mine = slice(rank * share, (rank + 1) * share)
    clouds = pools[draws.which[mine, None], draws.rows[mine]].astype(np.float64)  # (b, N, 3)
    clouds = np.einsum("bnj,bij->bni", clouds, draws.R[mine]) + draws.noise[mine]
    if cues is None:
        return normalise_clouds(clouds), None
    turned = np.einsum("bcj,bij->bci", cues[draws.which[mine]].astype(np.float64), draws.R[mine])
    return normalise_clouds(clouds), turned.astype(np.float32)


def template_cloud(pools: np.ndarray, config: TrainConfig, cues: np.ndarray | None = None) -> np.ndarray:
    """(num_points, 3) float32: the first training scan's cloud, from which Y_base starts.

    With ``cues`` (the first scan's, (2, 3)) the cloud is turned into its sensor frame
    (:func:`opalign.data.cues.sensor_frame`: the camera's up along +y, the camera towards +z),
    the frame the sensor-cue prior of the anchor selection admits (NetConfig.up_cone_deg).
    """
    rows = sample_indices(pools.shape[1], config.num_points, config.seed)  # ascending
    cloud = normalise_clouds(pools[:1, rows])[0]
    if cues is None:
        return cloud
    return (cloud.astype(np.float64) @ sensor_frame(cues).T).astype(np.float32)


__all__ = ["CalibrationScan", "TrainingSet", "build_training_set", "count_folder_scans", "data_source",
           "folder_scans", "generated_scans", "normalise_clouds", "reduce_scan", "ReducedScan", "StepDraws",
           "step_batch", "step_draws", "step_inputs",
           "template_cloud"]

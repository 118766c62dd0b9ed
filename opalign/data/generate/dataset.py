"""Synthetic scans: pose an instance, place the camera, raycast, add sensor effects, write GT.

Every scan is a pure function of (category, split, seed, index): its instance is
``first_instance(split) + index % instances`` and every random draw of the view, the joint
states and the sensor comes from a generator seeded with those four numbers. So the same seed
gives the same files, in any number of worker processes. The train, val and test splits show
the category's training shape families, the test-families split only its held-out ones
(:mod:`.objects.families`).

Ground truth follows SPEC sections 1-2 (camera frame, metres): ``part`` rows hold R_cam_part
row-major (9), t (3), the part's canonical bounding-box extents (3); ``joint`` rows hold the
pivot (3) and the unit direction (3) in which a positive state opens the part.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from ...categories import get_category
from ...errors import BadInputError
from ..io import write_scan_npz
from . import render
from .objects import HELD_OUT_FIRST_INSTANCE, ArticulatedObject, build_object
from .render import SensorParams

# New splits go at the end: a split's position seeds its scans (see _scan_rng).
SPLITS = ("train", "test", "val", "test-families")
TEST_FIRST_INSTANCE = 1_000_000  # train instance ids are below, test ids from here on
VAL_FIRST_INSTANCE = 2_000_000  # validation ids from here on: the splits never share an object
TEST_FAMILIES_FIRST_INSTANCE = HELD_OUT_FIRST_INSTANCE  # from here on, only held-out shape families
SCANS_PER_INSTANCE = 10  # default number of views per instance
MIN_PART_POINTS = 150  # a scan is redrawn until each part shows at least this many points
FILL_RANGE = (0.35, 0.70)  # fraction of the image width the object spans
MAX_ATTEMPTS = 40
VIEW_ONLY_ATTEMPTS = 8  # the first attempts redraw only the view, later ones the states too
FLOOR_DROP = (0.65, 0.9)  # metres from the table top down to the floor, in scenes with a background
WALL_GAP = (0.2, 1.0)  # metres from the table's far corner back to the wall

_PLANE_COLORS = ((0.55, 0.4, 0.25), (0.7, 0.6, 0.45), (0.5, 0.5, 0.5), (0.8, 0.8, 0.78),
                 (0.3, 0.3, 0.32), (0.45, 0.5, 0.55))
_BACKGROUND_COLORS = ((0.85, 0.85, 0.82), (0.6, 0.62, 0.65), (0.75, 0.7, 0.6), (0.3, 0.32, 0.35))


def first_instance(split: str) -> int:
    """The first instance id of ``split``: 0 for train, TEST_FIRST_INSTANCE for test,
    VAL_FIRST_INSTANCE for val (validation: objects that neither train nor test shows, for the
    choices made after training without looking at the test split), and
    TEST_FAMILIES_FIRST_INSTANCE for test-families (objects of the held-out shape families)."""
    _check_split(split)
    return {"train": 0, "test": TEST_FIRST_INSTANCE, "val": VAL_FIRST_INSTANCE,
            "test-families": TEST_FAMILIES_FIRST_INSTANCE}[split]


def default_instances(num: int) -> int:
    """The number of instances a split of ``num`` scans uses by default: one per 10 scans."""
    return max(1, math.ceil(num / SCANS_PER_INSTANCE))


def scan_instance(split: str, index: int, instances: int) -> int:
    """The instance id that scan ``index`` of a split with ``instances`` instances shows."""
    return first_instance(split) + index % instances


def category_folder(category: str) -> str:
    """The OP-Align real-world dataset's folder name of a category: ``<name>_output``, with that
    dataset's singular ``scissor_output`` for scissors."""
    return "scissor_output" if category == "scissors" else f"{category}_output"


def scan_relpath(category: str, split: str, instance: int, index: int) -> Path:
    """Where scan ``index`` lies under the output folder, in the OP-Align real-world layout
    ``<category folder>/<split>/<object>/<sequence>/input_2/<frame>.npz``."""
    return Path(category_folder(category), split, f"{instance:07d}", "0", "input_2", f"{index:06d}.npz")


def scan_paths(root, category: str | None = None, split: str | None = None) -> list[Path]:
    """Every scan file under ``root`` in the OP-Align real-world layout (what
    :func:`generate_dataset` writes, or that dataset itself), sorted; optionally only one
    category and / or split."""
    folder = category_folder(get_category(category).name) if category else "*_output"
    return sorted(Path(root).glob(f"{folder}/{split or '*'}/*/*/input_2/*.npz"))


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise BadInputError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")


def _scan_rng(category: str, split: str, seed: int, index: int) -> np.random.Generator:
    seq = np.random.SeedSequence([zlib.crc32(category.encode()), SPLITS.index(split), seed, index])
    return np.random.default_rng(seq)


def world_from_canon(obj: ArticulatedObject) -> np.ndarray:
    """(3, 3) R_world_canon: turns the object's up to world +y and its front to world +z."""
    up = obj.up_canon / np.linalg.norm(obj.up_canon)
    front = obj.front_canon / np.linalg.norm(obj.front_canon)
    return np.stack([np.cross(up, front), up, front])


def sample_states(obj: ArticulatedObject, rng: np.random.Generator) -> np.ndarray:
    """(J,) float64 joint states drawn uniformly from each joint's data range."""
    return np.array([rng.uniform(*j.state_range) for j in obj.joints])


@dataclass(frozen=True)
class View:
    """A sampled view: the camera; the support plane (a square table top at world height
    ``plane_height``, centred at world (x, z) ``plane_centre``) and the colours."""

    camera: render.Camera
    plane_height: float
    plane_centre: np.ndarray
    plane_half_size: float
    plane_color: np.ndarray
    background: np.ndarray


def sample_view(obj: ArticulatedObject, vertices_world: np.ndarray, rng: np.random.Generator,
                azimuth: float | None = None, elevation: float | None = None, fill: float | None = None) -> View:
    """A camera on the object's front hemisphere framing the posed object, and a table under it.

    vertices_world  (N, 3) the posed object's vertices in the world frame
    azimuth, elevation (degrees) and fill (share of the image width) are drawn from the
    object's view ranges and FILL_RANGE unless given. The look-at point is jittered by about 3 %
    of the object's size and the camera rolls by a few degrees.
    """
    lo, hi = vertices_world.min(0), vertices_world.max(0)
    size = float(np.linalg.norm(hi - lo))
    target = (lo + hi) / 2 + rng.normal(0.0, 0.03 * size, 3)
    az_range, el_lo, el_hi = obj.view
    azimuth = np.radians(rng.uniform(-az_range, az_range) if azimuth is None else azimuth)
    elevation = np.radians(rng.uniform(el_lo, el_hi) if elevation is None else elevation)
    towards_camera = np.array([np.cos(elevation) * np.sin(azimuth), np.sin(elevation),
                               np.cos(elevation) * np.cos(azimuth)])
    roll = np.radians(np.clip(rng.normal(0.0, 3.0), -8.0, 8.0))
    R_cam_world = render.look_at(target + towards_camera, target, roll)
    fill = rng.uniform(*FILL_RANGE) if fill is None else fill
    step = max(1, vertices_world.shape[0] // 4000)
    distance = render.fit_distance(vertices_world[::step], target, R_cam_world, fill)
    camera = render.Camera(R_cam_world, target + distance * towards_camera)
    plane_color = np.asarray(_PLANE_COLORS[rng.integers(len(_PLANE_COLORS))], np.float32)
    plane_color = np.clip(plane_color * rng.uniform(0.85, 1.15), 0, 1).astype(np.float32)
    background = np.asarray(_BACKGROUND_COLORS[rng.integers(len(_BACKGROUND_COLORS))], np.float32)
    extent = float(np.max(hi[[0, 2]] - lo[[0, 2]]))
    half_size = max(0.5, extent * rng.uniform(0.9, 2.0))
    plane_centre = (lo + hi)[[0, 2]] / 2 + rng.uniform(-0.3, 0.3, 2) * (half_size - extent / 2)
    return View(camera, float(lo[1]), plane_centre, half_size, plane_color, background)


def sample_background(view: View, rng: np.random.Generator) -> tuple[tuple[render.Plane, ...], np.ndarray]:
    """A floor under the table and a wall behind it, unbounded, in the camera frame; and their
    colours (2, 3) float32.

    The floor lies FLOOR_DROP below the table top. The wall stands upright, facing the camera
    (its normal is the horizontal direction from the table to the camera), WALL_GAP behind the
    table's far corner, so it hides neither the table nor the object.
    """
    cam = view.camera
    table_world = np.array([view.plane_centre[0], view.plane_height, view.plane_centre[1]])
    floor_world = table_world - [0.0, rng.uniform(*FLOOR_DROP), 0.0]
    facing = (cam.position_world - table_world) * [1.0, 0.0, 1.0]
    facing /= np.linalg.norm(facing)
    wall_world = table_world - facing * (np.sqrt(2.0) * view.plane_half_size + rng.uniform(*WALL_GAP))
    side = np.cross([0.0, 1.0, 0.0], facing)
    to_cam = cam.R_cam_world
    floor = render.Plane(to_cam @ (floor_world - cam.position_world), to_cam[:, 1],
                         np.stack([to_cam[:, 0], to_cam[:, 2]]), np.inf)
    wall = render.Plane(to_cam @ (wall_world - cam.position_world), to_cam @ facing,
                        np.stack([to_cam @ side, to_cam[:, 1]]), np.inf)
    floor_color = np.asarray(_PLANE_COLORS[rng.integers(len(_PLANE_COLORS))], np.float32) * 0.8
    return (floor, wall), np.stack([floor_color, view.background]).astype(np.float32)


def _raycast_view(obj, states, view: View, nthreads: int, background: tuple[render.Plane, ...] = ()):
    """Raycast the posed object and the plane (and the ``background`` planes, camera frame);
    returns hits, segmentation and the object pose."""
    cam = view.camera
    R_cam_canon = cam.R_cam_world @ world_from_canon(obj)
    t_cam_canon = cam.t_cam_world
    meshes_cam = [m.transformed(R_cam_canon, t_cam_canon) for m in obj.posed_meshes(states)]
    centre_world = np.array([view.plane_centre[0], view.plane_height, view.plane_centre[1]])
    plane = render.Plane(cam.R_cam_world @ (centre_world - cam.position_world), cam.R_cam_world[:, 1],
                         np.stack([cam.R_cam_world[:, 0], cam.R_cam_world[:, 2]]), view.plane_half_size)
    hits = render.raycast(meshes_cam, plane, nthreads, background)
    P = obj.num_parts
    seg = np.where((hits.geometry >= 0) & (hits.geometry < P), hits.geometry + 1, 0).astype(np.uint8)
    return hits, seg, meshes_cam, R_cam_canon, t_cam_canon


def visible_part_points(segmentation: np.ndarray, valid: np.ndarray, detection: np.ndarray, num_parts: int) -> np.ndarray:
    """(P,) int64: object points of each part, i.e. pixels with a return (``valid`` (H*W,) bool),
    detected (``detection`` (H*W,) nonzero) and GT label p + 1 in ``segmentation`` (H*W,)."""
    seen = segmentation[valid & (detection != 0)]
    return np.bincount(seen, minlength=num_parts + 1)[1:num_parts + 1].astype(np.int64)


def generate_scan(category: str, index: int, *, instances: int, seed: int = 0, split: str = "train",
                  sensor: SensorParams = SensorParams(), nthreads: int = 0, background: bool = False) -> dict:
    """One synthetic scan as the dict of arrays that a SPEC-layout ``.npz`` holds.

    Keys: pc (H*W, 3) float32, color (H*W, 3) uint8, detection (H*W,) uint8, segmentation
    (H*W,) uint8 (part label + 1, 0 background), part (P, 15) float64, joint (J, 6) float64,
    category str, joint_state (J,) float64, joint_type (J,) str, hw (2,) int64, instance
    (int64, the instance id, from which :func:`build_object` rebuilds the canonical meshes) and
    family (str, the instance's shape family).
    ``nthreads`` is Open3D's raycasting thread count (0 = all cores). With ``background``, the
    scene also holds a floor and a wall (:func:`sample_background`), drawn after the view, so
    ``pc`` holds a whole scene to crop (:mod:`opalign.data.crop`); the scan then differs from
    the one drawn without them.
    """
    cat = get_category(category)
    _check_split(split)
    if seed < 0 or index < 0 or instances < 1:
        raise BadInputError(f"need seed >= 0, index >= 0, instances >= 1; got {seed}, {index}, {instances}")
    instance = scan_instance(split, index, instances)
    obj = build_object(category, instance)
    rng = _scan_rng(category, split, seed, index)
    R_wc = world_from_canon(obj)
    states = sample_states(obj, rng)
    for attempt in range(MAX_ATTEMPTS):
        if attempt >= VIEW_ONLY_ATTEMPTS:
            states = sample_states(obj, rng)
        verts_world = np.concatenate([m.vertices for m in obj.posed_meshes(states)]) @ R_wc.T
        view = sample_view(obj, verts_world, rng)
        planes, plane_colors = sample_background(view, rng) if background else ((), np.empty((0, 3), np.float32))
        hits, seg, meshes_cam, R_cam_canon, t_cam_canon = _raycast_view(obj, states, view, nthreads, planes)
        raw = np.bincount(seg, minlength=obj.num_parts + 1)[1:]
        if raw.min() < 1.3 * MIN_PART_POINTS:
            continue
        all_planes = np.vstack([view.plane_color, plane_colors])
        surface = render.surface_at(hits, meshes_cam, all_planes)
        depth = render.sensor_depth(hits, rng, sensor, surface)
        pc = (depth[:, None] * render.pixel_directions()).astype(np.float32)
        detection = render.detection_mask(seg > 0, rng, sensor, hits.geometry == obj.num_parts)
        color = render.shade_colors(hits, [m.colors for m in meshes_cam], all_planes, view.background, rng)
        if visible_part_points(seg, depth > 0, detection, obj.num_parts).min() >= MIN_PART_POINTS:
            return _record(obj, cat.name, states, seg, pc, detection, color, R_cam_canon, t_cam_canon)
    raise RuntimeError(f"{category} scan {index}: no view with {MIN_PART_POINTS} points per part "
                       f"in {MAX_ATTEMPTS} attempts")


def _record(obj, category, states, seg, pc, detection, color, R_cam_canon, t_cam_canon) -> dict:
    R_part, t_part = obj.part_transforms(states)
    R_cam_part = R_cam_canon @ R_part  # (P, 3, 3)
    t_cam_part = t_part @ R_cam_canon.T + t_cam_canon
    part = np.concatenate([R_cam_part.reshape(-1, 9), t_cam_part, obj.part_scales], 1)
    joint = np.zeros((len(obj.joints), 6))
    for j, jm in enumerate(obj.joints):
        joint[j, :3] = R_cam_part[jm.parent] @ jm.pivot + t_cam_part[jm.parent]
        joint[j, 3:] = R_cam_part[jm.parent] @ jm.direction
    return {
        "pc": pc,
        "color": color,
        "detection": detection,
        "segmentation": seg,
        "part": part,
        "joint": joint,
        "category": np.array(category),
        "joint_state": np.asarray(states, np.float64),
        "joint_type": np.array([jm.type for jm in obj.joints]),
        "hw": np.array([render.H, render.W], np.int64),
        "instance": np.array(obj.instance, np.int64),
        "family": np.array(obj.family),
    }


@dataclass(frozen=True)
class _Job:
    category: str
    seed: int
    split: str
    instances: int
    out: Path | None
    pickled: bool
    nthreads: int
    background: bool = False


def _run_job(job: _Job, index: int):
    record = generate_scan(job.category, index, instances=job.instances, seed=job.seed, split=job.split,
                           nthreads=job.nthreads, background=job.background)
    if job.out is None:
        return record
    path = job.out / scan_relpath(job.category, job.split, int(record["instance"]), index)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_scan_npz(path, record, pickled=job.pickled)
    return path


def _worker(args):
    return _run_job(*args)


def _warm_up() -> None:
    """Import what a scan needs, so that a helper that answers this is ready to work at speed."""
    import open3d.core  # noqa: F401


def _completed(job: _Job, num: int, workers: int) -> Iterator[tuple[int, object]]:
    """(index, result) of scans 0..num-1 as they complete, in ``workers`` processes.

    This process is one of the workers: it starts on scans at once, and hands the lowest
    pending indices to ``workers - 1`` helper processes once each has started (a fresh process
    needs a second or two for its imports, during which this one keeps working; a helper that
    is not ready when the work runs out is never waited for). Results do not depend on who
    computes them.
    """
    if workers <= 1 or num <= 1:
        for i in range(num):
            yield i, _run_job(job, i)
        return
    import multiprocessing as mp
    from collections import deque

    # Each process raycasts on one thread, so W workers use W cores. Helpers start fresh
    # ("spawn"): forking a parent whose Open3D / BLAS threads already run can deadlock.
    job = dataclasses.replace(job, nthreads=1)
    todo = deque(range(num))
    running: dict[int, object] = {}
    with mp.get_context("spawn").Pool(workers - 1) as pool:
        pings = [pool.apply_async(_warm_up) for _ in range(workers - 1)]
        while todo or running:
            ready_helpers = sum(p.ready() for p in pings)
            while todo and len(running) < 2 * ready_helpers:
                i = todo.popleft()
                running[i] = pool.apply_async(_worker, ((job, i),))
            for i in [i for i, r in running.items() if r.ready()]:
                yield i, running.pop(i).get()
            if todo:
                i = todo.popleft()
                yield i, _run_job(job, i)
            elif running:
                i = min(running)
                yield i, running.pop(i).get()


def _in_order(pairs: Iterator[tuple[int, object]]) -> Iterator:
    """The results of (index, result) pairs in index order 0, 1, 2, ..."""
    waiting, nxt = {}, 0
    for i, result in pairs:
        waiting[i] = result
        while nxt in waiting:
            yield waiting.pop(nxt)
            nxt += 1


def _make_job(category, num, seed, split, instances, out, pickled, background=False) -> _Job:
    get_category(category)
    _check_split(split)
    if num < 0:
        raise BadInputError(f"--num must be >= 0, got {num}")
    if seed < 0:
        raise BadInputError(f"--seed must be >= 0, got {seed}")
    instances = default_instances(num) if instances is None else int(instances)
    if not 1 <= instances <= TEST_FIRST_INSTANCE:
        raise BadInputError(f"--instances must be in 1..{TEST_FIRST_INSTANCE}, got {instances}")
    return _Job(category, int(seed), split, instances, out, bool(pickled), 0, bool(background))


def generate_scans(category: str, num: int, *, seed: int = 0, split: str = "train",
                   instances: int | None = None, workers: int = 1, background: bool = False) -> Iterator[dict]:
    """Scans 0..num-1 of a split, in memory, in order (the records :func:`generate_scan` makes).

    instances   how many distinct objects the scans show (default: one per 10 scans)
    workers     processes, this one included; the records do not depend on it
    background  whole scenes: a floor and a wall besides the table (:func:`generate_scan`)
    """
    job = _make_job(category, num, seed, split, instances, None, False, background)
    return _in_order(_completed(job, num, workers))


def generate_dataset(category: str, num: int, out, *, seed: int = 0, split: str = "train",
                     instances: int | None = None, workers: int = 1, pickled: bool = False,
                     on_progress: Callable[[Path], None] | None = None, background: bool = False) -> list[Path]:
    """Write scans 0..num-1 of a split under the folder ``out``; returns their paths in order.

    Files follow :func:`scan_relpath` (the OP-Align real-world layout), plain-key npz unless
    ``pickled``; each is written atomically. ``on_progress`` is called with each path as it is
    done (in any order when ``workers`` > 1). The same arguments give byte-identical files
    whatever ``workers`` is. ``background``: whole scenes, as :func:`generate_scans`.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BadInputError("exists and is not a folder", str(out))
    job = _make_job(category, num, seed, split, instances, out, pickled, background)
    out.mkdir(parents=True, exist_ok=True)
    paths = [None] * num
    for i, path in _completed(job, num, workers):
        paths[i] = path
        if on_progress is not None:
            on_progress(path)
    return paths

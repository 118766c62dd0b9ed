"""Kernel speed against peers measured in the same run on the same data (``opalign bench kernels``).

Data: a drawer-like object (cabinet box plus a pulled-out drawer box, points on their
surfaces), 1024 points, normalised to mean radius 0.5 as the method's inputs are; y is an
independent sample of the same shape with 0.005 noise, and for the anchor selection y is also
turned by a random rotation (the network's reconstruction and input differ by an unknown pose).
One extra anchor row uses two isotropic Gaussian blobs, where all 60 candidates cost nearly the
same and branch and bound can prune little (its worst case).

Every peer gets its natural best: trees and Open3D clouds are built outside the timed call
unless the row says "build", Numba runs on every available core after a warm-up (compilation
is never timed), torch uses its default threads. Times are medians over ``repeats`` calls.

Run it on an otherwise idle machine: other busy processes on the same cores slow the parallel
kernels more than the single-thread peers (far more with OpenMP's spin-waiting, which
the command line turns off, :func:`opalign.runtime.quiet_runtime`), so the run warns when the load
average exceeds the core count.
"""

from __future__ import annotations

import os
import time
import warnings

import numpy as np

_POINTS = 1024
_KNN_K = 64


def _median_ms(func, repeats: int) -> float:
    func()
    func()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3)


def _box_surface(rng: np.random.Generator, n: int, extent, centre) -> np.ndarray:
    """(n, 3) points uniform over the faces of an axis-aligned box (faces by area)."""
    ex = np.asarray(extent, dtype=float)
    areas = np.array([ex[1] * ex[2], ex[0] * ex[2], ex[0] * ex[1]]).repeat(2)
    face = rng.choice(6, size=n, p=areas / areas.sum())
    pts = rng.uniform(-0.5, 0.5, size=(n, 3)) * ex
    axis = face // 2
    pts[np.arange(n), axis] = np.where(face % 2 == 0, -0.5, 0.5) * ex[axis]
    return pts + np.asarray(centre, dtype=float)


def _drawer_cloud(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) float64: cabinet 0.6 x 0.8 x 0.5 m with a drawer pulled 0.3 m out, mean radius 0.5."""
    cabinet = _box_surface(rng, (2 * n) // 3, (0.6, 0.8, 0.5), (0.0, 0.0, 0.0))
    drawer = _box_surface(rng, n - (2 * n) // 3, (0.5, 0.2, 0.45), (0.0, 0.25, 0.3))
    pts = np.concatenate([cabinet, drawer])
    pts -= pts.mean(axis=0)
    return pts * (0.5 / np.linalg.norm(pts, axis=1).mean())


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _row(kernel: str, ours_ms: float, peer: str, peer_ms: float) -> dict:
    return {"kernel": kernel, "opalign_ms": ours_ms, "peer": peer, "peer_ms": peer_ms,
            "ratio": peer_ms / ours_ms}


def run_kernel_bench(repeats: int = 30, seed: int = 0) -> list[dict]:
    """Time each kernel and its peers; one dict per (kernel, peer) pair.

    Keys: kernel, opalign_ms, peer, peer_ms, ratio (= peer_ms / opalign_ms, > 1: opalign faster).
    """
    import numba
    import open3d as o3d
    import torch
    from scipy.spatial import cKDTree

    from ..kernels import icosahedral_rotations, knn, nearest_neighbour, rodrigues, select_anchor
    from ..kernels.grid import pair_costs
    from ..inference.search import TAU_FRACTION, part_grid
    from ..calibrate import CalibrationConfig

    cores = len(os.sched_getaffinity(0))
    numba.set_num_threads(min(numba.config.NUMBA_NUM_THREADS, cores))
    load = os.getloadavg()[0]
    if load > cores:
        warnings.warn(
            f"load average {load:.1f} on {cores} cores: other processes compete for the CPU, the "
            f"parallel kernels' timings are unreliable (OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')})",
            stacklevel=2,
        )
    rng = np.random.default_rng(seed)
    x = _drawer_cloud(rng, _POINTS).astype(np.float32)
    y = (_drawer_cloud(rng, _POINTS) + rng.normal(scale=0.005, size=(_POINTS, 3))).astype(np.float32)
    y_turned = (y @ _random_rotation(rng).T).astype(np.float32)
    rotations = icosahedral_rotations().astype(np.float32)
    rows = []

    label = f"nearest neighbour {_POINTS} x {_POINTS}"
    ours = _median_ms(lambda: nearest_neighbour(x[None], y[None]), repeats)
    tree = cKDTree(y)
    cloud_x = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(x.astype(np.float64)))
    cloud_y = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(y.astype(np.float64)))
    x_t, y_t = torch.from_numpy(x), torch.from_numpy(y)
    rows += [
        _row(label, ours, "scipy cKDTree build + query", _median_ms(lambda: cKDTree(y).query(x), repeats)),
        _row(label, ours, "scipy cKDTree query (prebuilt)", _median_ms(lambda: tree.query(x), repeats)),
        _row(label, ours, "open3d compute_point_cloud_distance",
             _median_ms(lambda: cloud_x.compute_point_cloud_distance(cloud_y), repeats)),
        _row(label, ours, "torch.cdist + min", _median_ms(lambda: torch.cdist(x_t, y_t).min(dim=1), repeats)),
    ]

    def tree_loop(points, target):
        target_tree = cKDTree(target)
        costs = [target_tree.query(points @ r.T)[0].mean() for r in rotations]
        return int(np.argmin(costs))

    rot_t = torch.from_numpy(rotations)
    y_turned_t = torch.from_numpy(y_turned)

    def cdist_batched():
        moved = x_t @ rot_t.transpose(1, 2)  # (A, N, 3)
        return torch.cdist(moved, y_turned_t.expand(len(rot_t), -1, -1)).min(dim=2).values.mean(dim=1).argmin()

    label = f"anchor selection 60 x {_POINTS} x {_POINTS}"
    ours = _median_ms(lambda: select_anchor(x[None], y_turned[None], rotations), repeats)
    loop_ms = _median_ms(lambda: tree_loop(x, y_turned), repeats)
    rows += [
        _row(label, ours, "scipy cKDTree, 60 queries (one build)", loop_ms),
        _row(label, ours, "torch.cdist batched over 60", _median_ms(cdist_batched, repeats)),
    ]
    exact_ms = _median_ms(lambda: select_anchor(x[None], y_turned[None], rotations, exact=True), repeats)
    rows.append(_row(label + ", every cost exact", exact_ms, "scipy cKDTree, 60 queries (one build)", loop_ms))

    blob_x = rng.normal(scale=0.5, size=(_POINTS, 3)).astype(np.float32)
    blob_y = rng.normal(scale=0.5, size=(_POINTS, 3)).astype(np.float32)
    rows.append(_row(
        f"anchor selection 60 x {_POINTS} x {_POINTS}, Gaussian blobs (pruning's worst case)",
        _median_ms(lambda: select_anchor(blob_x[None], blob_y[None], rotations), repeats),
        "scipy cKDTree, 60 queries (one build)",
        _median_ms(lambda: tree_loop(blob_x, blob_y), repeats),
    ))

    label = f"knn k={_KNN_K} of {_POINTS} points"
    rows.append(_row(
        label,
        _median_ms(lambda: knn(y[None], _KNN_K), repeats),
        f"scipy cKDTree build + query(k={_KNN_K + 1})",
        _median_ms(lambda: cKDTree(y).query(y, k=_KNN_K + 1), repeats),
    ))

    # The articulation search: one part's costs under 32 states of a joint (grid and tree prebuilt,
    # as both are at predict once a model is loaded).
    template_points = CalibrationConfig().template_points
    part = _drawer_cloud(rng, template_points).astype(np.float32)
    queries = np.ascontiguousarray(y[::2])
    angles = np.linspace(-1.5, 1.5, 32)
    turns = rodrigues(np.tile([1.0, 0.0, 0.0], (len(angles), 1)), angles).astype(np.float32)
    offsets = np.zeros((len(angles), 3), dtype=np.float32)
    floor = np.full(len(queries), np.inf, dtype=np.float32)
    extent = float(np.ptp(part, axis=0).max())
    tau = TAU_FRACTION * extent
    grid = part_grid(part, extent)
    part_tree = cKDTree(part)

    def tree_costs():
        return [np.sum(1 - np.exp(-part_tree.query(queries @ r.T)[0] ** 2 / tau ** 2)) for r in turns]

    rows.append(_row(
        f"articulation costs 32 states x {len(queries)} points, {template_points}-point part",
        _median_ms(lambda: grid.motion_costs(queries, floor, turns, offsets, tau), repeats),
        "scipy cKDTree query (prebuilt), 32 queries",
        _median_ms(tree_costs, repeats),
    ))

    # Two moving parts' coarse states searched as pairs (a basket's handles): 32 x 32 pairs.
    sqdist = np.stack([grid.query(queries @ r)[1] for r in turns])

    def numpy_pairs():
        nearest = np.minimum(np.minimum(floor[None, None], sqdist[:, None]), sqdist[None, :])
        return (1 - np.exp(-nearest.astype(np.float64) / tau ** 2)).sum(axis=-1)

    rows.append(_row(
        f"pair costs 32 x 32 states x {len(queries)} points",
        _median_ms(lambda: pair_costs(floor, sqdist, sqdist, tau), repeats),
        "numpy broadcast min + exp",
        _median_ms(numpy_pairs, repeats),
    ))
    return rows


def format_kernel_table(rows: list[dict]) -> str:
    """Markdown table of run_kernel_bench rows (times in ms, ratio = peer / opalign)."""
    lines = [
        "| kernel | opalign median ms | peer | peer median ms | ratio peer/opalign |",
        "|---|---:|---|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['kernel']} | {r['opalign_ms']:.3f} | {r['peer']} | {r['peer_ms']:.3f} | {r['ratio']:.1f}x |"
        )
    return "\n".join(lines)

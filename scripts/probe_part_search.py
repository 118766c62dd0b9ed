"""Probe a trained opalign model: would a discrete search over hinge lines and joint states
segment its object-aligned inputs, and would it pick the true hinge?

    .venv/bin/python scripts/probe_part_search.py --model build/opalign_models/suitcase.pt \
        --data build/opalign_models/test/suitcase [--scans 24] [--target recon|template] [--out FILE.md]

A developer's tool (it reads GT), for revolute categories with one joint. For each test scan it
runs the network and takes X_o (the object-aligned input) and the target: Y (the per-scan
reconstruction) or Y_base (the template). The hypotheses are lines in the target's frame: each
principal axis of Y_base through the middle or the 2 % / 98 % percentile edges of the template
along the other two axes (27 lines), plus the GT hinge mapped into the frame of X_o. For a line
and two states (one per side, -90 to 90 degrees in 7.5-degree steps) each point of X_o goes
to the side whose rotated copy lies nearer the target; the cost is the mean of those nearest
distances. A hinge search scored this way can only work if the GT line with its best states
costs clearly less than no motion and than every other line, and splits the scan into its parts.

``--refine`` first moves X_o by a rigid point-to-point ICP onto the target (Open3D), to tell
whether the central lines win only by correcting a coarse object-level fit.
"""

from __future__ import annotations

import argparse
import glob
import shlex
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

import opalign  # noqa: F401  (first: it sets the OpenMP wait policy torch reads)
import torch
from opalign.data.io import read_scan
from opalign.data.normalise import Normalisation, sample_indices
from opalign.eval.metrics import direction_error_deg, matched_part_ious
from opalign.methods.opalign import OPAlignMethod

STATES = np.radians(np.arange(-90.0, 90.1, 7.5))


def hypothesis_lines(template: np.ndarray) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, pivot (3,), unit direction (3,)) of the 27 template lines (module docstring)."""
    mean = template.mean(axis=0)
    _, _, axes = np.linalg.svd(template - mean)
    coords = (template - mean) @ axes.T
    levels = {"lo": np.percentile(coords, 2, axis=0), "hi": np.percentile(coords, 98, axis=0)}
    levels["mid"] = (levels["lo"] + levels["hi"]) / 2
    lines = []
    for k in range(3):
        a, b = [i for i in range(3) if i != k]
        for la in ("lo", "mid", "hi"):
            for lb in ("lo", "mid", "hi"):
                offset = np.zeros(3)
                offset[a], offset[b] = levels[la][a], levels[lb][b]
                lines.append((f"axis {k} {la}/{lb}", mean + offset @ axes, axes[k]))
    return lines


def residuals(points: np.ndarray, tree: cKDTree, pivot: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(S, N): nearest-target distance of each point turned by each state of STATES about the line."""
    turns = Rotation.from_rotvec(np.outer(STATES, direction)).as_matrix()
    moved = np.einsum("sij,nj->sni", turns, points - pivot) + pivot
    return tree.query(moved.reshape(-1, 3))[0].reshape(len(STATES), -1)


def best_split(res: np.ndarray) -> tuple[float, np.ndarray]:
    """(cost, labels (N,) 0 = base side, 1 = moving side) of the best pair of states."""
    cost = np.minimum(res[:, None], res[None]).mean(axis=-1)
    base, child = np.unravel_index(cost.argmin(), cost.shape)
    return float(cost[base, child]), (res[child] < res[base]).astype(np.int64)


def refine_rigid(points: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,)) of the rigid ICP fit of points (N, 3) onto target (M, 3)."""
    import open3d as o3d

    def cloud(a):
        return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(a))

    fit = o3d.pipelines.registration.registration_icp(
        cloud(points), cloud(target), 0.2, np.eye(4),
        o3d.pipelines.registration.TransformationEstimationPointToPoint(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=50))
    T = np.asarray(fit.transformation)
    return T[:3, :3], T[:3, 3]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--data", required=True, help="folder of generated test scans (searched recursively)")
    parser.add_argument("--scans", type=int, default=24)
    parser.add_argument("--target", choices=["recon", "template"], default="recon")
    parser.add_argument("--refine", action="store_true", help="rigid ICP of X_o onto the target first")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    method = OPAlignMethod.load(args.model)
    net = method.net_
    template = net.recon_head.template.detach().double().numpy()
    lines = hypothesis_lines(template)
    files = sorted(glob.glob(f"{args.data}/**/*.npz", recursive=True))[: args.scans]
    if not files:
        raise SystemExit(f"{args.data}: no .npz scans")
    rows, line_costs = [], np.zeros(len(lines))
    for path in files:
        scan = read_scan(path)
        idx = sample_indices(scan.points.shape[0], method.num_points_, 0)
        norm = Normalisation.from_points(scan.points[idx])
        with torch.no_grad():
            out = net(torch.from_numpy(norm.to_norm(scan.points[idx]).astype(np.float32))[None],
                      assignment=net.fixed_assignment())
        x_o = out.points_obj[0].double().numpy()
        target = out.recon[0].double().numpy() if args.target == "recon" else template
        R_o, t_o = out.R_canon_cam[0].double().numpy(), out.t_canon[0].double().numpy()
        gt_pivot = R_o @ (norm.pivot_to_norm(scan.gt.joint_pivots[0]) - out.centroid[0].double().numpy()) + t_o
        gt_dir = R_o @ scan.gt.joint_directions[0]
        gt_labels = scan.gt.labels[idx]
        if args.refine:  # the GT hinge moves with the points
            R, t = refine_rigid(x_o, target)
            x_o, gt_pivot, gt_dir = x_o @ R.T + t, R @ gt_pivot + t, R @ gt_dir
        tree = cKDTree(target)
        found = [best_split(residuals(x_o, tree, p, d)) for _, p, d in lines]
        costs = np.array([c for c, _ in found])
        line_costs += costs
        best = int(costs.argmin())
        gt_cost, gt_split = best_split(residuals(x_o, tree, gt_pivot, gt_dir / np.linalg.norm(gt_dir)))
        rows.append({"none": float(tree.query(x_o)[0].mean()), "best": costs[best], "gt": gt_cost,
                     "best_iou": float(matched_part_ious(found[best][1], gt_labels, 2)[1].mean()),
                     "gt_iou": float(matched_part_ious(gt_split, gt_labels, 2)[1].mean()),
                     "best_dir": float(direction_error_deg(lines[best][2][None], gt_dir[None])[0])})
    mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    ranked = sorted(zip(line_costs / len(files), (name for name, _, _ in lines)))
    text = "\n".join([
        f"`{shlex.join(['python', 'scripts/probe_part_search.py', *(sys.argv[1:] if argv is None else argv)])}`",
        "",
        f"{len(files)} scans, target {args.target}{', X_o refined by rigid ICP' if args.refine else ''}. Mean cost (mean nearest distance, normalised units):",
        "",
        "| no motion | best line per scan | GT hinge | IoU best line | IoU GT hinge | best line's direction error deg (median) |",
        "|---:|---:|---:|---:|---:|---:|",
        f"| {mean['none']:.4f} | {mean['best']:.4f} | {mean['gt']:.4f} | {mean['best_iou']:.2f} | {mean['gt_iou']:.2f} "
        f"| {np.median([r['best_dir'] for r in rows]):.0f} |",
        "",
        "Lowest lines over all scans: " + ", ".join(f"{name} {cost:.4f}" for cost, name in ranked[:4]),
    ])
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Watch a short training run of the opalign network against ground truth, step by step.

    .venv/bin/python scripts/diagnose_training.py --category suitcase --steps 600 [--every 100]
        [--scans 240] [--instances 24] [--batch 12] [--loss '{"w_regS": 100}'] [--net '{}']
        [--out docs/dev/diagnostics/suitcase.md]

A developer's tool, not part of training: training never reads GT, this script does, on the
first 24 training scans (the calibration records), to say which stage of the method works.
Every ``--every`` steps it prints one row:

- frame: median angle (degrees) between each cloud's object-level rotation, composed with its
  GT pose, and the mean of those; "mod flips" takes the best of the four 180-degree turns
  about the axes, so a frame that is consistent up to a box's symmetry scores near 0 there.
  A working canonical frame is the first thing the method needs (DESIGN.md, CPU budget).
- residual per GT part: mean distance from each part's points of X_o to the reconstruction Y.
  Equal residuals mean Y follows the articulation, and the part level has nothing to align.
- IoU per part (best label permutation), the mean probability of each predicted part, and the
  correlation of the predicted relative joint state of X_o with the GT state.
- L_o / L_p: the object- and part-alignment losses on these clouds (training's loss config).
  A recipe that works should make L_p clearly lower than L_o, and lower with the right axis
  (compare a run with ``--oracle-axis``) than with a wrong one.
- axis: the median angle between the predicted joint direction of X_o and the GT direction
  (sign-free), and the median distance from the predicted pivot to the GT axis line
  (normalised units), both in the frame of X_o, for the first joint.

``--oracle-axis`` is a what-if, not training: in every forward pass (training and diagnostic
alike) the first joint's predicted pivots and directions, of X_o and of Y, are replaced by the
GT hinge mapped into the frame of X_o (:class:`OracleAxis`), to tell whether the rest of the
method works once the axis is right. Its axis columns still report the network's own, unused,
prediction.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import opalign.nn.model as model  # first: importing opalign sets the OpenMP wait policy torch reads
import torch
from opalign.categories import get_category

from opalign.data.normalise import MEAN_RADIUS, Normalisation, sample_indices
from opalign.eval.metrics import direction_error_deg, matched_part_ious, pivot_error, rotation_error_deg
from opalign.kernels import chordal_mean
from opalign.train.config import TrainConfig
from opalign.train.data import step_draws
from opalign.train.loop import load_training_set, train_on_set
from opalign.train.losses import LossConfig, loss_terms

_FLIPS = np.stack([np.diag(v) for v in ([1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1])]).astype(np.float64)


def frame_spread(composed: np.ndarray) -> tuple[float, float]:
    """(plain, modulo axis flips) median angle in degrees of rotations (B, 3, 3) to their mean."""
    mean = chordal_mean(composed)
    plain = rotation_error_deg(composed, np.broadcast_to(mean, composed.shape))
    flipped = np.min([rotation_error_deg(composed @ f, np.broadcast_to(mean, composed.shape)) for f in _FLIPS],
                     axis=0)
    return float(np.median(plain)), float(np.median(flipped))


class OracleAxis:
    """The GT hinge of joint 0 in place of the predicted one (module docstring, --oracle-axis).

    ``axis`` holds (pivots (B, 3), directions (B, 3)) in the network's centred input frame for
    the next forward pass (None: the predicted axis is kept); :meth:`install` patches
    :mod:`opalign.nn.model` to use it.
    """

    def __init__(self, data, config: TrainConfig):
        if len(data.calibration) != data.pools.shape[0]:
            raise SystemExit("--oracle-axis needs the GT of every training scan")
        self.data, self.config = data, config
        self.norms = [Normalisation.from_points(r.points) for r in data.calibration]
        self.axis = None
        self.pose = None

    def for_step(self, step: int) -> None:
        """The axis of the clouds of training step ``step`` (as opalign.train.data.step_batch draws them)."""
        draws = step_draws(self.config, step, *self.data.pools.shape[:2])
        clouds = np.einsum("bnj,bij->bni", self.data.pools[draws.which[:, None], draws.rows].astype(np.float64),
                           draws.R) + draws.noise
        # normalise_clouds' centring and scaling, applied to the pivots
        centre = clouds.mean(axis=1)
        scale = MEAN_RADIUS / np.linalg.norm(clouds - centre[:, None], axis=-1).mean(axis=1)
        records = [self.data.calibration[w] for w in draws.which]
        pivots = np.stack([self.norms[w].to_norm(self.data.calibration[w].gt.joint_pivots[0])
                           for w in draws.which])
        pivots = (np.einsum("bj,bij->bi", pivots, draws.R) - centre) * scale[:, None]
        directions = np.einsum("bj,bij->bi", np.stack([r.gt.joint_directions[0] for r in records]), draws.R)
        self.axis = (pivots, directions)

    def install(self) -> None:
        choose, motions = model._choose_candidates, model.slot_motions

        def choose_and_keep(points_c, recon, candidates):
            costs, best = choose(points_c, recon, candidates)
            rows = torch.arange(best.shape[0])
            self.pose = (candidates.R_canon_cam[rows, best].detach(), candidates.t_canon[rows, best].detach())
            return costs, best

        def oracle_motions(px, dx, sx, py, dy, sy, joint_types):
            if self.axis is None:
                return motions(px, dx, sx, py, dy, sy, joint_types)
            R_o, t_o = self.pose
            pivot = torch.as_tensor(self.axis[0], dtype=px.dtype)[:, None] @ R_o.transpose(-1, -2)
            direction = torch.as_tensor(self.axis[1], dtype=dx.dtype)[:, None] @ R_o.transpose(-1, -2)
            px, dx, py, dy = px.clone(), dx.clone(), py.clone(), dy.clone()
            px[:, 0] = py[:, 0] = pivot[:, 0] + t_o
            dx[:, 0] = dy[:, 0] = direction[:, 0]
            return motions(px, dx, sx, py, dy, sy, joint_types)

        model._choose_candidates, model.slot_motions = choose_and_keep, oracle_motions


class Watcher:
    """Diagnostics of the network on fixed clouds with GT (see the module docstring)."""

    def __init__(self, calibration, num_parts: int, every: int, seed: int = 7, count: int = 24,
                 oracle: OracleAxis | None = None, loss=None):
        rng = np.random.default_rng(seed)
        clouds, self.labels, self.states, self.gt_rot, axes = [], [], [], [], []
        for record in calibration[:count]:
            rows = sample_indices(record.points.shape[0], 1024, 0)
            points = record.points[rows]
            turn = Rotation.random(random_state=rng).as_matrix()
            norm = Normalisation.from_points(points)
            clouds.append(norm.to_norm(points) @ turn.T)
            # The first joint's GT axis in the network's input frame (before centring).
            axes.append((turn @ norm.pivot_to_norm(record.gt.joint_pivots[0]),
                              turn @ record.gt.joint_directions[0]))
            self.labels.append(record.gt.labels[record.rows[rows]])
            self.states.append(record.gt.joint_states)
            self.gt_rot.append(turn @ record.gt.part_rotations[0])
        self.clouds = np.stack(clouds).astype(np.float32)
        self.states, self.gt_rot = np.stack(self.states), np.stack(self.gt_rot)
        self.axis_pivots = np.stack([pivot for pivot, _ in axes])
        self.axis_directions = np.stack([direction for _, direction in axes])
        self.num_parts, self.every, self.rows, self.oracle = num_parts, every, [], oracle
        self.loss = loss
        self.start = time.monotonic()

    def __call__(self, net, step: int) -> None:
        if step % self.every:
            return
        if self.oracle is not None:
            self.oracle.axis = (self.axis_pivots - self.clouds.mean(axis=1), self.axis_directions)
        net.eval()
        with torch.no_grad():
            out = net(torch.from_numpy(self.clouds))
        net.train()
        seg = out.part_x.seg.numpy()
        predicted = seg.argmax(-1)
        ious = [matched_part_ious(pred, gt, self.num_parts)[1] for pred, gt in zip(predicted, self.labels)]
        relative = (out.part_x.states[..., 1] - out.part_x.states[..., 0]).numpy()
        corr = [float(np.corrcoef(relative[:, j], self.states[:, j])[0, 1]) if relative[:, j].std() > 0 else 0.0
                for j in range(self.states.shape[1])]
        residual = torch.cdist(out.points_obj, out.recon).min(-1).values.numpy()
        by_part = [float(residual[np.stack(self.labels) == p].mean()) for p in range(self.num_parts)]
        losses = loss_terms(out, self.loss)
        R_o = out.R_canon_cam.numpy().astype(np.float64)
        plain, flips = frame_spread(R_o @ self.gt_rot)
        direction_err, pivot_err = self.axis_errors(out, R_o)
        row = {"step": step, "minutes": (time.monotonic() - self.start) / 60, "frame": plain,
               "frame_mod_flips": flips, "residual": by_part, "iou": np.mean(ious, axis=0).tolist(),
               "part_share": seg.mean(axis=(0, 1)).tolist(), "state_corr": corr,
               "direction_deg": direction_err, "pivot": pivot_err,
               "L_o": float(losses["o"].mean()), "L_p": float(losses["p"].mean())}
        self.rows.append(row)
        print(json.dumps({k: np.round(v, 3).tolist() for k, v in row.items()}), flush=True)

    def axis_errors(self, out, R_o: np.ndarray) -> tuple[float, float]:
        """(median direction error deg, median pivot-to-axis distance) of joint 0 in X_o's frame."""
        centroid = out.centroid.numpy().astype(np.float64)
        t_o = out.t_canon.numpy().astype(np.float64)
        gt_pivot = np.einsum("bij,bj->bi", R_o, self.axis_pivots - centroid) + t_o
        gt_dir = np.einsum("bij,bj->bi", R_o, self.axis_directions)
        pred_dir = out.part_x.directions[:, 0].numpy().astype(np.float64)
        pred_pivot = out.part_x.pivots[:, 0].numpy().astype(np.float64)
        return (float(np.median(direction_error_deg(pred_dir, gt_dir))),
                float(np.median(pivot_error(pred_pivot, gt_pivot, gt_dir))))


def table(rows: list[dict]) -> str:
    def fmt(values, digits=2):
        return " / ".join(f"{v:.{digits}f}" for v in values)

    lines = ["| step | min | frame deg | mod flips deg | residual per GT part | IoU per part | part share "
             "| state corr | axis deg | pivot | L_o | L_p |", "|---:|---:|---:|---:|---|---|---|---|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['step']} | {r['minutes']:.1f} | {r['frame']:.0f} | {r['frame_mod_flips']:.0f} "
                     f"| {fmt(r['residual'], 3)} | {fmt(r['iou'])} | {fmt(r['part_share'])} | {fmt(r['state_corr'])} "
                     f"| {r.get('direction_deg', float('nan')):.0f} | {r.get('pivot', float('nan')):.2f} "
                     f"| {r.get('L_o', float('nan')):.3f} | {r.get('L_p', float('nan')):.3f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--category", required=True)
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--every", type=int, default=100)
    parser.add_argument("--scans", type=int, default=240)
    parser.add_argument("--instances", type=int, default=24)
    parser.add_argument("--batch", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--loss", default="{}", help="LossConfig fields, JSON, over the paper's values (not the recipe's)")
    parser.add_argument("--net", default="{}", help="NetConfig fields, JSON, over the paper's values (not the recipe's)")
    parser.add_argument("--oracle-axis", action="store_true", help="what-if: the GT hinge replaces the predicted one")
    parser.add_argument("--out", type=Path, help="markdown file for the table (and the command)")
    args = parser.parse_args(argv)
    config = TrainConfig(category=args.category, iterations=args.steps, batch_size=args.batch,
                         num_scans=args.scans, num_instances=args.instances, seed=args.seed,
                         checkpoint_every=0, time_limit_s=None,
                         calibration_scans=args.scans if args.oracle_axis else 24,
                         loss=json.loads(args.loss), net=json.loads(args.net))
    data = load_training_set(config)

    oracle = None
    if args.oracle_axis:
        oracle = OracleAxis(data, config)
        oracle.install()
        oracle.for_step(0)
    watcher = Watcher(data.calibration, get_category(args.category).num_parts, args.every, oracle=oracle,
                      loss=LossConfig.from_dict(config.loss))

    def watch(net, step):
        watcher(net, step)
        if oracle is not None:
            # The next training step's clouds; none after the last (the calibration predicts).
            oracle.axis = None
            if step < config.iterations:
                oracle.for_step(step)

    train_on_set(config, data, watch=watch)
    text = table(watcher.rows)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        command = shlex.join(["python", "scripts/diagnose_training.py", *(sys.argv[1:] if argv is None else argv)])
        args.out.write_text(f"`{command}`\n\n{text}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

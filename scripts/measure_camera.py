"""Measure the camera inputs on generated scans; prints the tables of docs/camera.md.

    .venv/bin/python scripts/measure_camera.py [--num 50] [--category laptop] [--split test]

depth: each scan (the shipped sample, then generated scans of --split) is written as a depth
PNG, a mask PNG and an intrinsics JSON, read back with opalign.data.rgbd.read_frame, and
predicted; the table gives the largest part rotation difference from the scan's own
prediction, at 1 mm and at 0.1 mm depth units.

crop: each generated scene (table, floor and wall kept) is predicted from its depth frame with
the detector's mask (grown by a few pixels, as the generator's detector is), with the object's
exact mask, and alone with the default crop (opalign.data.crop). The table gives how far apart
the predictions' part rotations lie (the largest over the parts), how far apart two predictions
of the masked points lie when one point is left out (the method's own sensitivity to its input
sample), the crop's overlap with the object's true pixels, and the predictions' rotation
errors. Ground truth is read here, to score; predict never reads it.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import opalign  # noqa: E402,F401  (sets the OpenMP wait policy before torch and numba load)
from opalign.data import sample_scan  # noqa: E402
from opalign.data._npz import read_npz_fields  # noqa: E402
from opalign.data.crop import CropConfig, crop_scan  # noqa: E402
from opalign.data.generate.dataset import generate_scans  # noqa: E402
from opalign.data.generate.frames import write_frame  # noqa: E402
from opalign.data.io import scan_from_arrays  # noqa: E402
from opalign.data.rgbd import read_frame  # noqa: E402
from opalign.eval.metrics import rotation_error_deg, score_scan  # noqa: E402
from opalign.methods.registry import load_model  # noqa: E402


def largest_difference_deg(a, b) -> float:
    """The largest geodesic angle (degrees) between two predictions' rotations of one part label."""
    return float(max(rotation_error_deg(p.rotation, q.rotation) for p, q in zip(a.parts, b.parts)))


def depth_rows(method, records: list[dict], folder: Path) -> list[tuple[float, float]]:
    rows = []
    for i, record in enumerate(records):
        reference = method.predict(scan_from_arrays(record).points)
        row = []
        for scale in (1000.0, 10000.0):
            paths = write_frame(record, folder / f"depth{i}_{scale:g}", depth_scale=scale)
            frame = read_frame(paths["depth"], paths["intrinsics"], paths["mask"], depth_scale=scale)
            row.append(largest_difference_deg(reference, method.predict(frame.points)))
        rows.append(tuple(row))
    return rows


def crop_rows(method, records: list[dict], folder: Path) -> list[dict]:
    rows = []
    for i, record in enumerate(records):
        paths = write_frame(record, folder / f"scene{i}")
        masked = read_frame(paths["depth"], paths["intrinsics"], paths["mask"])
        scene = read_frame(paths["depth"], paths["intrinsics"])
        cropped, _ = crop_scan(scene, CropConfig())
        truth = scan_from_arrays({k: v for k, v in record.items() if k != "detection"})
        segmentation = np.asarray(record["segmentation"], np.int64)
        on_object = segmentation[scene.pixels] > 0
        exact = dataclasses.replace(scene, points=scene.points[on_object], pixels=scene.pixels[on_object])
        pred_masked, pred_cropped = method.predict(masked.points), method.predict(cropped.points)
        pred_exact = method.predict(exact.points)
        one_less = method.predict(masked.points[:-1])
        kept = np.isin(scene.pixels, cropped.pixels)

        def error(pred, scan):
            gt = dataclasses.replace(truth.gt, labels=segmentation[scan.pixels] - 1)
            return max(score_scan(pred, gt)["rot_err_deg"])

        rows.append({
            "crop_vs_mask": largest_difference_deg(pred_masked, pred_cropped),
            "crop_vs_exact": largest_difference_deg(pred_exact, pred_cropped),
            "one_less": largest_difference_deg(pred_masked, one_less),
            "iou": float((kept & on_object).sum() / (kept | on_object).sum()),
            "err_masked": error(pred_masked, masked),
            "err_exact": error(pred_exact, exact),
            "err_cropped": error(pred_cropped, cropped),
        })
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num", type=int, default=50)
    parser.add_argument("--category", default="laptop")
    parser.add_argument("--split", default="test")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    method = load_model("opalign", args.category)
    command = f"scripts/measure_camera.py --num {args.num} --category {args.category} --split {args.split}"
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        shipped = [read_npz_fields(sample_scan(args.category))] if args.category in ("laptop", "suitcase") else []
        scans = shipped + list(generate_scans(args.category, args.num, seed=args.seed, split=args.split))
        depth = np.array(depth_rows(method, scans, folder))
        scenes = list(generate_scans(args.category, args.num, seed=args.seed, split=args.split, background=True))
        crop = crop_rows(method, scenes, folder)

    print(f"Depth frame against its scan: {len(scans)} {args.category} scans ({command})\n")
    if shipped:
        print(f"The shipped sample: {depth[0, 0]:.2f} deg at 1 mm, {depth[0, 1]:.2f} deg at 0.1 mm.\n")
    print("| depth unit | within 1 deg | median (deg) | 90th percentile (deg) | largest (deg) |")
    print("|---|---|---|---|---|")
    for column, unit in enumerate(("1 mm (--depth-scale 1000)", "0.1 mm (--depth-scale 10000)")):
        d = depth[:, column]
        print(f"| {unit} | {np.mean(d <= 1.0):.0%} | {np.median(d):.2f} | {np.percentile(d, 90):.2f} | {d.max():.2f} |")

    table = {key: np.array([row[key] for row in crop]) for key in crop[0]}
    print(f"\nScene crop against the mask: {len(crop)} {args.category} scenes ({command})\n")
    print("| measure | within 2 deg | median | 90th percentile |")
    print("|---|---|---|---|")
    for key, label in (("crop_vs_mask", "crop against the detector's mask (deg)"),
                       ("crop_vs_exact", "crop against the object's exact mask (deg)"),
                       ("one_less", "detector's mask against itself less one point (deg)")):
        v = table[key]
        print(f"| {label} | {np.mean(v <= 2.0):.0%} | {np.median(v):.2f} | {np.percentile(v, 90):.2f} |")
    print(f"| crop's IoU with the object's true pixels | | {np.median(table['iou']):.3f} | "
          f"lowest {table['iou'].min():.3f} |")
    for key, label in (("err_masked", "rotation error, detector's mask (deg)"),
                       ("err_exact", "rotation error, exact mask (deg)"),
                       ("err_cropped", "rotation error, crop (deg)")):
        v = table[key]
        print(f"| {label} | | {np.median(v):.2f} | {np.percentile(v, 90):.2f} |")


if __name__ == "__main__":
    main()

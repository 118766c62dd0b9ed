"""Make the pictures in docs/: a prediction drawn by ``opalign.viz.plot_prediction``.

    .venv/bin/python scripts/make_docs_figures.py [--source opalign|icp|ground-truth] [--out docs/img]

One synthetic test scan (``opalign.data.generate``, fixed seed and index) is predicted and
drawn to ``<out>/prediction_example.png``, the same picture as ``opalign predict --plot``:

- ``--source opalign`` (the default): the shipped opalign model of the category predicts the
  scan, every object point (outliers included) as the method sees it;
- ``--source icp``: the ICP baseline fitted on synthetic training scans of the same category,
  likewise;
- ``--source ground-truth``: the scan's own ground truth turned into a prediction (its
  background outliers left out, as they have no part), for when no method is available; the
  figure title says so.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from opalign.categories import get_category  # noqa: E402
from opalign.data.generate.dataset import generate_scan, generate_scans  # noqa: E402
from opalign.data.io import read_scan, write_scan_npz  # noqa: E402
from opalign.data.scan import Scan  # noqa: E402
from opalign.prediction import JointEstimate, PartPose, Prediction
from opalign.viz import plot_prediction  # noqa: E402

CATEGORY = "laptop"
SCAN_INDEX = 2  # of the test split with 4 instances: a lid open about 84 degrees
TEST_INSTANCES = 4
TRAIN_SCANS = 20
SEED = 0


def _as_scan(record: dict, folder: Path, name: str) -> Scan:
    path = folder / name
    write_scan_npz(path, record)
    return read_scan(path)


def ground_truth_prediction(scan: Scan) -> tuple[np.ndarray, Prediction]:
    """The points with a part and the scan's GT as a Prediction on them."""
    gt, spec = scan.gt, get_category(scan.category)
    keep = gt.labels >= 0
    parts = [PartPose(p, spec.parts[p], gt.part_rotations[p], gt.part_translations[p]) for p in range(gt.num_parts)]
    joints = [
        JointEstimate(s.parent, s.child, s.type, gt.joint_pivots[j], gt.joint_directions[j], float(gt.joint_states[j]))
        for j, s in enumerate(spec.joints)
    ]
    return scan.points[keep], Prediction(spec.name, "ground truth", parts, joints, gt.labels[keep])


def icp_prediction(scan: Scan, folder: Path) -> tuple[np.ndarray, Prediction]:
    from opalign.methods.icp import ICPMethod

    train = [
        _as_scan(record, folder, f"train_{i}.npz")
        for i, record in enumerate(generate_scans(CATEGORY, TRAIN_SCANS, seed=SEED, split="train"))
    ]
    method = ICPMethod(CATEGORY).fit(train)
    return scan.points, method.predict(scan.points)


def opalign_prediction(scan: Scan) -> tuple[np.ndarray, Prediction]:
    from opalign.methods.registry import load_model

    return scan.points, load_model("opalign", CATEGORY).predict(scan.points)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", choices=("opalign", "icp", "ground-truth"), default="opalign")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        record = generate_scan(CATEGORY, SCAN_INDEX, instances=TEST_INSTANCES, seed=SEED, split="test")
        scan = _as_scan(record, folder, "test.npz")
        if args.source == "opalign":
            points, prediction = opalign_prediction(scan)
            title = f"{CATEGORY}: the shipped opalign model's prediction on a synthetic test scan"
        elif args.source == "icp":
            points, prediction = icp_prediction(scan, folder)
            title = f"{CATEGORY}: ICP baseline prediction on a synthetic test scan ({TRAIN_SCANS} training scans)"
        else:
            points, prediction = ground_truth_prediction(scan)
            title = f"{CATEGORY}: ground truth of a synthetic test scan, drawn as a prediction"
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / "prediction_example.png"
    plot_prediction(target, points, prediction, title=title)
    print(target)


if __name__ == "__main__":
    main()

"""Write the example notebooks in examples/ from the cells below, without outputs.

    .venv/bin/python scripts/make_notebooks.py            # rewrite examples/*.ipynb
    .venv/bin/python scripts/make_notebooks.py --check    # exit 1 if a committed one differs

The cells live here as Python text so that a change to a notebook reviews as a change to code.
tests/test_notebooks.py checks that the committed notebooks are what this script writes, and
executes each one (small settings: the whole set runs in a few minutes on 2 CPU cores).
Every notebook runs in an empty working directory and writes its files there.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def md(text: str) -> tuple[str, str]:
    return "markdown", textwrap.dedent(text).strip()


def code(text: str) -> tuple[str, str]:
    return "code", textwrap.dedent(text).strip()


QUICKSTART = [
    md("""
    # Quickstart: one scan, a shipped model, a picture

    opalign takes **one single-view point cloud** of an articulated object of a known category
    and finds each part's segmentation and 6D pose and each joint's pivot, direction and state.
    This notebook reads a scan shipped with the package, predicts it with every model the
    package ships for its category, checks the prediction against the scan's ground truth, and
    draws it. The last cells do the same with the command line:

        opalign predict SCAN --model suitcase --out prediction.json --plot prediction.png
    """),
    code("""
    import numpy as np
    from IPython.display import Image, display

    from opalign.data import sample_scan
    from opalign.data.io import read_scan

    SCAN = sample_scan("suitcase")  # a synthetic suitcase scan in the OP-Align dataset's .npz layout
    scan = read_scan(SCAN)
    print(f"{scan.num_points} object points, category {scan.category!r}, ground truth: {scan.gt is not None}")
    print("extent (m):", np.ptp(scan.points, axis=0).round(3), " centre (m):", scan.points.mean(axis=0).round(3))
    """),
    md("""
    ## Predict with the shipped models

    Two methods sit behind one interface: `opalign`, the self-supervised network after the
    OP-Align paper, and `icp`, a classic Open3D ICP baseline. A model is fitted for one
    category; `opalign models` lists the shipped ones, `shipped_models()` is the same list in
    Python. `load_model(method, "suitcase")` takes a category name (a shipped model) or a
    checkpoint file, and `predict_file` reads the scan and predicts it.
    """),
    code("""
    from opalign.methods.registry import load_model, shipped_models
    from opalign.pipeline import predict_file

    methods = [method for method, category, _ in shipped_models() if category == "suitcase"]
    print("shipped suitcase models:", ", ".join(methods))
    predictions = {method: predict_file(load_model(method, "suitcase"), SCAN) for method in methods}
    """),
    md("""
    ## What a prediction holds

    Every number is in the scan's own frame (the camera's, OpenCV: x right, y down, z forward)
    and metres. A part pose maps a point `q` of the part, written in the category's canonical
    frame at rest (+y up, +z the front), to the camera: `x = R q + t`. A joint has a pivot on
    its axis, a unit direction in which a positive state opens the part, and its state (radians
    for this revolute lid). Rotations are printed as axis-angle vectors in degrees.
    """),
    code("""
    from scipy.spatial.transform import Rotation

    for method, pred in predictions.items():
        counts = np.bincount(pred.segmentation, minlength=len(pred.parts))
        print(f"{method}: {pred.num_input_points} labelled points, {pred.timing_ms['total']:.0f} ms")
        for part in pred.parts:
            rotvec = np.degrees(Rotation.from_matrix(part.rotation).as_rotvec())
            print(f"  part {part.label} {part.name:<5} {counts[part.label]:>6} points  "
                  f"rotation {rotvec.round(1)} deg  translation {part.translation.round(3)} m")
        for joint in pred.joints:
            print(f"  joint {joint.parent}->{joint.child} {joint.type}: state {np.degrees(joint.state):.1f} deg, "
                  f"direction {joint.direction.round(3)}, pivot {joint.pivot.round(3)} m")
    """),
    md("""
    ## How close is it?

    The sample scan is synthetic, so it carries its ground truth, and `score_scan` gives the
    paper's metrics for it (SPEC section 4: per-part IoU, rotation and translation errors,
    joint direction and pivot errors). Scans of your own have no ground truth, and this step
    does not apply to them. One scan says little about a method: notebook 02 compares the two on
    a set of test scans.
    """),
    code("""
    from opalign.eval.metrics import score_scan

    print(f"ground truth: lid open {np.degrees(scan.gt.joint_states[0]):.1f} deg")
    for method, pred in predictions.items():
        s = score_scan(pred, scan.gt, "suitcase")
        print(f"{method:<8} mean IoU {100 * s['miou']:5.1f} %   "
              f"rotation error {np.round(s['rot_err_deg'], 1)} deg   "
              f"translation error {np.round(100 * np.array(s['trans_err_m']), 1)} cm   "
              f"direction error {np.round(s['dir_err_deg'], 1)} deg   "
              f"pivot error {np.round(100 * np.array(s['pivot_err_m']), 1)} cm")
    """),
    md("""
    ## A picture

    `plot_prediction` draws three views of the points coloured by predicted part, with each
    joint axis (the arrow points the way a positive state opens the part) and each part's
    canonical frame. `save_prediction_ply` writes the same as a PLY file (points coloured by
    part, joint axes as edges) for MeshLab or Open3D.
    """),
    code("""
    from opalign.viz import plot_prediction, save_prediction_ply

    for method, pred in predictions.items():
        plot_prediction(f"suitcase_{method}.png", scan.points, pred)
        save_prediction_ply(f"suitcase_{method}.ply", scan.points, pred)
        display(Image(filename=f"suitcase_{method}.png"))
    """),
    md("""
    ## The same from the command line

    `opalign predict` does all of the above for one or many scans. Without `--out` it prints a
    table; `--out FILE.json` writes the JSON object of SPEC section 3 (`--out FILE.jsonl`: one
    line per scan). The default method is `opalign`; `--method icp` picks the baseline.
    """),
    code("""
    import os

    os.environ["SCAN"] = SCAN
    os.environ["METHOD"] = "opalign" if "opalign" in methods else "icp"
    """),
    code("""
    %%bash
    set -e
    opalign models
    opalign predict "$SCAN" --model suitcase --method "$METHOD" --out suitcase.json --plot suitcase.png
    opalign predict "$SCAN" --model suitcase --method "$METHOD"
    """),
    code("""
    import json

    with open("suitcase.json") as fh:
        written = json.load(fh)
    print({key: written[key] for key in ("scan", "category", "method", "num_input_points")})
    print("joints:", written["joints"])
    # predict is deterministic: the command line and the library give the same labels
    print("same labels as above:", written["segmentation"] == predictions[os.environ["METHOD"]].segmentation.tolist())
    """),
]


COMPARISON = [
    md("""
    # ICP or OP-Align? A comparison on generated test scans

    Both methods predict the same synthetic test scans of one category; the scans are scored
    with the paper's metrics (SPEC section 4) and the two methods are compared metric by metric
    and as error distributions. The test split shows object instances that no training scan
    shows. The settings are small, so that this runs in about a minute on a laptop CPU:
    `scripts/write_results.py` runs the same comparison on 200 scans of every category for
    `docs/results.md`, and `opalign evaluate` is the command line for it:

        opalign generate --category suitcase --num 200 --out test_scans --split test
        opalign evaluate --model suitcase --data test_scans --method icp --out eval_icp
    """),
    code("""
    CATEGORY = "suitcase"
    NUM_SCANS = 6  # docs/results.md: 200
    SEED = 1
    """),
    code("""
    from opalign.data.generate import generate_dataset

    # one object instance per scan: six different suitcases
    paths = generate_dataset(CATEGORY, NUM_SCANS, "test_scans", seed=SEED, split="test", instances=NUM_SCANS)
    print(f"{len(paths)} test scans, e.g. {paths[0]}")
    """),
    md("""
    The shipped model of each method for the category; a method this install ships no model for
    is left out, with the reason (`opalign train` makes an `opalign` model, notebook 03).
    """),
    code("""
    from opalign.errors import BadInputError
    from opalign.methods.registry import load_model

    models = {}
    for method in ("icp", "opalign"):
        try:
            models[method] = load_model(method, CATEGORY)
        except BadInputError as err:
            print(f"{method}: left out: {err}")
    print("compared:", ", ".join(models))
    """),
    code("""
    from opalign.eval.runner import evaluate_dir, format_summary

    evaluations = {method: evaluate_dir(model, "test_scans") for method, model in models.items()}
    for method, evaluation in evaluations.items():
        for path, problem in evaluation.failures:
            print(f"{method} could not score {path}: {problem}")
    """),
    md("""
    ## The paper's tables

    `format_summary` lays the summaries out like the OP-Align paper's Table 2 (mean errors,
    frames per second) and Table 3 (the share of scans whose every part, or every joint, is
    within 5 deg & 5 cm, 10 deg & 10 cm, 15 deg & 15 cm, and whose mean IoU reaches 75 % and
    50 %). It is what `opalign evaluate` prints.
    """),
    code("""
    from IPython.display import Markdown, display

    display(Markdown(format_summary([evaluation.summary for evaluation in evaluations.values()])))
    """),
    md("""
    ## Metric by metric

    Means hide a method that is excellent on most scans and lost on a few, so medians sit beside
    them. The last column names the better method on each metric.
    """),
    code("""
    METRICS = [  # (label, summary key, scale, lower is better)
        ("mean IoU (%)", "miou_pct", 1, False),
        ("rotation error, mean (deg)", "rot_err_deg", 1, True),
        ("rotation error, median (deg)", "rot_err_deg_median", 1, True),
        ("translation error, mean (cm)", "trans_err_m", 100, True),
        ("translation error, median (cm)", "trans_err_m_median", 100, True),
        ("joint direction error, mean (deg)", "dir_err_deg", 1, True),
        ("joint direction error, median (deg)", "dir_err_deg_median", 1, True),
        ("joint pivot error, mean (cm)", "pivot_err_m", 100, True),
        ("scans with every part within 10 deg & 10 cm (%)", "part_rate_10", 100, False),
        ("scans with every joint within 10 deg & 10 cm (%)", "joint_rate_10", 100, False),
        ("frames per second", "fps", 1, False),
    ]


    def better(values: dict, lower: bool) -> str:
        known = {method: v for method, v in values.items() if v is not None}
        if len(known) < 2:
            return ""
        if len(set(known.values())) == 1:
            return "tie"
        return (min if lower else max)(known, key=known.get)


    names = list(evaluations)
    lines = ["| metric | " + " | ".join(names) + " | better |", "|---" * (len(names) + 2) + "|"]
    for label, key, scale, lower in METRICS:
        values = {method: evaluations[method].summary[key] for method in names}
        shown = ["-" if v is None else f"{v * scale:.2f}" for v in values.values()]
        lines.append(f"| {label} | " + " | ".join(shown) + f" | {better(values, lower)} |")
    display(Markdown("\\n".join(lines)))
    """),
    md("""
    ## Error distributions

    The fraction of parts (left, middle) and joints (right) whose error is below a value, over
    all test scans: the higher and further left a curve, the better. Dotted lines mark the
    5 / 10 / 15 thresholds of the paper's rates.
    """),
    code("""
    import matplotlib.pyplot as plt
    import numpy as np

    PANELS = [  # (per-scan key, scale, axis label)
        ("rot_err_deg", 1, "part rotation error (deg)"),
        ("trans_err_m", 100, "part translation error (cm)"),
        ("dir_err_deg", 1, "joint direction error (deg)"),
    ]


    def pooled(evaluation, key, scale):
        \"\"\"Every part's (or joint's) error over the scans, sorted; unmatched joints (NaN) left out.\"\"\"
        values = scale * np.array([v for row in evaluation.rows for v in row[key]], dtype=float)
        return np.sort(values[np.isfinite(values)])


    TICKS = [0.5, 1, 2, 5, 10, 20, 50, 100, 200]
    fig, axes = plt.subplots(1, len(PANELS), figsize=(14, 4), layout="constrained")
    for ax, (key, scale, label) in zip(axes, PANELS):
        curves = {method: pooled(evaluation, key, scale) for method, evaluation in evaluations.items()}
        everything = np.concatenate(list(curves.values()))
        low, high = min(0.5, everything.min() / 1.5), everything.max() * 1.5
        for method, errors in curves.items():
            fraction = np.arange(1, len(errors) + 1) / len(errors)
            ax.step(np.r_[low, errors, high], np.r_[0, fraction, 1], where="post", lw=2,
                    label=f"{method} (median {np.median(errors):.1f})")
        for threshold in (5, 10, 15):
            ax.axvline(threshold, color="grey", ls=":", lw=1)
        ax.set(xscale="log", xlim=(low, high), ylim=(0, 1.02), xlabel=label + ", log scale", ylabel="fraction below")
        ax.set_xticks([t for t in TICKS if low <= t <= high], [f"{t:g}" for t in TICKS if low <= t <= high])
        ax.minorticks_off()
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left")
    fig.suptitle(f"{CATEGORY}: {NUM_SCANS} generated test scans")
    fig.savefig("error_cdf.png", dpi=100)
    plt.show()
    """),
    md("""
    ## Scan by scan

    The worst part's rotation error and the mean IoU of each scan, to find the scans a method
    gets wrong (open them with `opalign predict SCAN --plot` to see why).
    """),
    code("""
    from pathlib import Path

    by_scan = {method: {row["scan"]: row for row in evaluation.rows} for method, evaluation in evaluations.items()}
    header = "| scan | " + " | ".join(f"{m} worst rotation (deg) | {m} IoU (%)" for m in names) + " |"
    lines = [header, "|---" * (1 + 2 * len(names)) + "|"]
    for path in sorted(set().union(*(rows.keys() for rows in by_scan.values()))):
        cells = []
        for method in names:
            row = by_scan[method].get(path)
            cells += ["-", "-"] if row is None else [f"{max(row['rot_err_deg']):.1f}", f"{100 * row['miou']:.1f}"]
        lines.append(f"| {Path(path).parent.parent.parent.name}/{Path(path).name} | " + " | ".join(cells) + " |")
    display(Markdown("\\n".join(lines)))
    """),
    md("""
    Six scans give a coarse picture: the numbers above move by several points from one seed to
    the next. `docs/results.md` holds the full-size comparison, with the commands that made it.
    """),
]


TRAINING = [
    md("""
    # Train a model for your category

    The `opalign` method learns a category **without pose or shape labels**: the network sees
    only points, and learns by aligning each scan, object and parts, with a reconstruction of
    the category it builds as it goes (OP-Align, sec. 3). It therefore finds a frame and part
    labels of its own. One calibration step then reads the ground truth of a few labelled scans
    (20 by default) to tell which of its parts is which category part and how its frame sits in
    the category's canonical frame (as the paper's evaluation does): that is the only use of
    labels. A folder of scans without any GT trains too; the model then keeps its own frame.

    This notebook goes through the whole cycle (generate, train, calibrate, evaluate) on a toy
    budget, a dozen scans and a few dozen steps on a small network, so that it runs in about a
    minute. The model it makes has not learned much: the point is the workflow. A real run is
    two commands (its defaults fit a 40-minute budget on 2 CPU cores; `--time-limit`,
    `--device cuda` and `torchrun` change that):

        opalign generate --category laptop --num 500 --out data --split train --workers 2
        opalign train --category laptop --data data --out laptop.pt
    """),
    code("""
    import os

    CATEGORY = "laptop"
    NUM_TRAIN, NUM_TEST = 12, 6
    STEPS = 40  # the default run: 4,000
    os.environ.update(CATEGORY=CATEGORY, NUM_TRAIN=str(NUM_TRAIN), NUM_TEST=str(NUM_TEST))
    """),
    md("""
    ## 1. Generate training and test scans

    Train and test splits show disjoint object instances (other shapes and sizes), each scan
    one random view at a random joint state, with sensor noise and some background points the
    detector let through.
    """),
    code("""
    %%bash
    set -e
    opalign generate --category "$CATEGORY" --num "$NUM_TRAIN" --instances 4 --out data/train --split train --seed 0
    opalign generate --category "$CATEGORY" --num "$NUM_TEST" --instances "$NUM_TEST" --out data/test --split test --seed 0
    """),
    md("""
    ## 2. Train, self-supervised

    `TrainConfig` holds every number a run depends on and is saved with the model. Here the
    network is small (256 points per cloud, 32 local centres) and the run short; the defaults
    are the full network on 1024 points for 4,000 steps. The same seed gives the same loss
    curve. `train_model` trains, calibrates and writes the model file.
    """),
    code("""
    from opalign.train.config import TrainConfig
    from opalign.train.loop import train_model

    # merged: the network sizes join the default recipe's network fields instead of replacing them
    config = TrainConfig(CATEGORY).merged(
        iterations=STEPS, batch_size=4, num_points=256, pool_points=512,
        net=dict(num_centres=32, recon_points=256), checkpoint_every=0, time_limit_s=None, seed=0,
    )
    result = train_model(config, f"{CATEGORY}.pt", data_dir="data/train")
    print(f"{result.steps} steps on {result.source}")
    print("wall time (s):", {k: round(v, 1) for k, v in result.seconds.items() if k != "before_resume"})
    """),
    md("""
    The loss terms of the paper: `L_o` aligns the whole object with the reconstruction, `L_p`
    aligns the parts after each joint is undone, the others regularise the reconstruction's
    shape and density (`L_regS`, `L_regD`), the segmentation (`L_regW`), the pivots (`L_regP`),
    shared parts (`L_regA`) and the joints (`L_regJ`). On the right, each term's own value
    (unweighted batch mean, log scale).
    """),
    code("""
    import matplotlib.pyplot as plt
    import numpy as np

    history = result.history
    fig, (ax_total, ax_terms) = plt.subplots(1, 2, figsize=(12, 3.8), layout="constrained")
    ax_total.plot([h["total"] for h in history], color="black")
    ax_total.set(xlabel="step", ylabel="weighted total loss", title="total")
    for name in [k for k in history[0] if k.startswith("L_")]:
        values = np.array([h[name] for h in history])
        ax_terms.plot(np.where(values > 0, values, np.nan), label=name)  # L_regS is 0 until the shape moves
    ax_terms.set(xlabel="step", ylabel="unweighted value", yscale="log", title="each term")
    ax_terms.legend(ncol=2, fontsize=8)
    for ax in (ax_total, ax_terms):
        ax.grid(alpha=0.3)
    plt.show()
    """),
    md("""
    ## 3. What the calibration fixed

    Training read no labels. The calibration then read the ground truth of the first 20
    training scans (here all 12), and nothing else. It fixed three things, as the paper does:

    - which network part is which category part (the best-IoU match, most frequent);
    - each part's offset from the canonical frame to the network's own (RANSAC over the scans;
      the inlier share says how consistent the network's frame is);
    - where each joint axis comes from (the network's joint head, or the calibrated parent part).

    The frame agreement is the label-free signal training printed: how well the clouds agree on
    where the camera was, in the network's frame (1: one frame for every instance).
    """),
    code("""
    from opalign.categories import get_category

    spec = get_category(CATEGORY)
    calibration = result.calibration
    print(f"labelled scans read: {calibration.labelled_scans}")
    for p, name in enumerate(spec.parts):
        print(f"category part {p} ({name}) is network part {calibration.net_labels[p]}; "
              f"RANSAC inliers {calibration.parts.inlier_fraction[p]:.0%} of {calibration.parts.num_instances} scans")
    for j, joint in enumerate(spec.joints):
        source = "the network's joint head" if calibration.joint_source[j] >= 0 else "the calibrated parent part"
        print(f"joint {joint.parent}->{joint.child}: axis from {source}, "
              f"median training direction error {calibration.direction_error_deg[j]:.1f} deg")
    last = result.history[-10:]
    print("frame agreement, last 10 steps: "
          f"up {np.mean([h['agree_up'] for h in last]):.2f}, view {np.mean([h['agree_view'] for h in last]):.2f}")
    """),
    md("""
    ## 4. Evaluate on the test split

    The model file is used like a shipped model: `--model laptop.pt`. For scale, the ICP
    baseline fitted on the same 12 training scans is evaluated beside it (`fit` builds its
    category template from the training scans' ground truth).
    """),
    code("""
    from opalign.data.generate import scan_paths
    from opalign.data.io import read_scan
    from opalign.methods.icp import ICPMethod

    train_scans = [read_scan(path) for path in scan_paths("data/train")]
    ICPMethod(CATEGORY).fit(train_scans).save(f"{CATEGORY}-icp.npz")
    """),
    code("""
    %%bash
    set -e
    opalign evaluate --model "$CATEGORY.pt" --data data/test --method opalign --out eval/opalign
    opalign evaluate --model "$CATEGORY-icp.npz" --data data/test --method icp --out eval/icp
    """),
    code("""
    import json

    for method in ("opalign", "icp"):
        with open(f"eval/{method}/summary.json") as fh:
            summary = json.load(fh)
        print(f"{method:<8} {summary['num_scans']} scans: mean IoU {summary['miou_pct']:.1f} %, "
              f"median rotation error {summary['rot_err_deg_median']:.1f} deg, "
              f"median joint direction error {summary['dir_err_deg_median']:.1f} deg")
    """),
    md("""
    After 40 steps on 12 scans the network has not found a consistent frame yet (the
    calibration warned that few training scans agree on a part's frame), and its errors say so;
    an ICP template built from 12 scans is no reference either. To make a real model, scale up: `--num 500` training scans and the default
    4,000 steps (`opalign train --category laptop --data data --out laptop.pt`; `--resume`
    continues an interrupted run from `laptop.pt.train`). `docs/results.md` reports what the
    shipped models reach.
    """),
]


REAL_LAYOUT = [
    md("""
    # The OP-Align real-world dataset layout

    The OP-Align authors' real-world dataset stores each single-view RGB-D frame as an `.npz`
    file under `<category>_output/<split>/<object>/<sequence>/input_2/<frame>.npz`, holding one
    pickled dict under `arr_0` with the camera-frame points `pc`, the detector's mask
    `detection`, and ground truth `segmentation`, `part` and `joint` (docs/formats.md). opalign
    reads these files as they are. This notebook cannot download that dataset, so it writes
    generated scans in exactly that layout (`opalign generate --pickled`) and does what you
    would do with the real one: list the frames, open one, look at its ground truth, evaluate a
    method on the folder.
    """),
    code("""
    import os

    CATEGORY = "drawer"  # a prismatic joint: its state is in metres
    os.environ["CATEGORY"] = CATEGORY
    """),
    code("""
    %%bash
    set -e
    opalign generate --category "$CATEGORY" --num 4 --out real_layout --split test --pickled
    find real_layout -name '*.npz' | sort
    """),
    md("""
    `scan_paths` lists the frames of such a tree, for one category and split or all of them.
    """),
    code("""
    from pathlib import Path

    from opalign.data.generate import scan_paths

    paths = scan_paths("real_layout", category=CATEGORY, split="test")
    print(len(paths), "frames; the first:", paths[0])
    """),
    md("""
    ## Inside one file

    The archive holds a single member, the pickled dict. numpy refuses to unpickle it by
    default, and rightly: unpickling a file can run any code it names. `read_scan` reads it
    with a restricted unpickler that admits numpy arrays, dicts, lists, strings and numbers
    only, and refuses anything else with a clear error, so that no code in a file ever runs.
    """),
    code("""
    import zipfile

    import numpy as np

    with zipfile.ZipFile(paths[0]) as archive:
        print("members:", archive.namelist())
    try:
        np.load(paths[0])["arr_0"]
    except ValueError as err:
        print("np.load refuses:", err)
    """),
    code("""
    from opalign.data.io import read_scan

    scan = read_scan(paths[0])
    gt = scan.gt
    print(f"{scan.num_points} object points (pixels with nonzero xyz and detection) of a {scan.hw[1]} x {scan.hw[0]} image")
    print(f"{np.count_nonzero(gt.labels < 0)} of them are background the detector let through (label -1)")
    print(f"category stored in the file: {scan.category!r}; colours: {scan.colors is not None}")
    """),
    md("""
    ## The ground truth

    `part` rows hold each part's pose (rotation, translation: canonical rest frame to camera)
    and its canonical extents; `joint` rows a pivot and a direction, both in the camera frame.
    The generator also stores the joint states (this dataset's own files do not need to).
    """),
    code("""
    from opalign.categories import get_category

    spec = get_category(CATEGORY)
    for p, name in enumerate(spec.parts):
        print(f"part {p} ({name}): {np.count_nonzero(gt.labels == p)} points, t = {gt.part_translations[p].round(3)} m, "
              f"extents {gt.part_scales[p].round(3)} m")
        print("   R =", gt.part_rotations[p].round(3).tolist())
    for j, joint in enumerate(spec.joints):
        print(f"joint {joint.parent}->{joint.child} {joint.type}: direction {gt.joint_directions[j].round(3)}, "
              f"state {gt.joint_states[j]:.3f} m")
    """),
    md("""
    `Scan.pixels` keeps each point's pixel, so the frame can be seen as the images it came
    from: depth on the left, ground-truth parts on the right (cropped to the object).
    """),
    code("""
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from opalign.viz import PART_COLORS

    h, w = scan.hw
    depth, labels = np.full(h * w, np.nan), np.full(h * w, np.nan)
    depth[scan.pixels] = scan.points[:, 2]
    labels[scan.pixels] = gt.labels
    rows, cols = np.divmod(scan.pixels, w)
    crop = np.s_[max(rows.min() - 10, 0): rows.max() + 10, max(cols.min() - 10, 0): cols.max() + 10]

    fig, (ax_depth, ax_parts) = plt.subplots(1, 2, figsize=(11, 4.5), layout="constrained")
    shown = ax_depth.imshow(depth.reshape(h, w)[crop], cmap="viridis")
    fig.colorbar(shown, ax=ax_depth, label="depth z (m)")
    colours = ListedColormap([(0.45, 0.45, 0.45)] + [tuple(PART_COLORS[p] / 255) for p in range(spec.num_parts)])
    ax_parts.imshow(labels.reshape(h, w)[crop], cmap=colours, vmin=-1.5, vmax=spec.num_parts - 0.5, interpolation="nearest")
    ax_parts.legend(handles=[plt.Rectangle((0, 0), 1, 1, color=colours(i)) for i in range(spec.num_parts + 1)],
                    labels=["background"] + list(spec.parts), loc="lower right")
    ax_depth.set_title("depth of the object pixels")
    ax_parts.set_title("ground-truth parts")
    for ax in (ax_depth, ax_parts):
        ax.set(xlabel="pixel column (crop)", ylabel="pixel row (crop)")
    plt.show()
    """),
    md("""
    The same ground truth, drawn in 3D with the plotter predictions use (background points left
    out: they belong to no part).
    """),
    code("""
    from IPython.display import Image, display

    from opalign.methods.base import JointEstimate, PartPose, Prediction
    from opalign.viz import plot_prediction

    keep = gt.labels >= 0
    truth = Prediction(
        CATEGORY, "ground truth",
        parts=[PartPose(p, name, gt.part_rotations[p], gt.part_translations[p]) for p, name in enumerate(spec.parts)],
        joints=[JointEstimate(js.parent, js.child, js.type, gt.joint_pivots[j], gt.joint_directions[j], float(gt.joint_states[j]))
                for j, js in enumerate(spec.joints)],
        segmentation=gt.labels[keep],
    )
    plot_prediction("ground_truth.png", scan.points[keep], truth, title=f"{CATEGORY}: ground truth of {paths[0].name}")
    display(Image(filename="ground_truth.png"))
    """),
    md("""
    ## Plain keys or a pickled dict: the same scan

    Without `--pickled` the generator writes the same arrays as plain `.npz` keys, which numpy
    reads without pickles. Both forms give the same scan.
    """),
    code("""
    from opalign.data.generate import generate_dataset

    plain = read_scan(generate_dataset(CATEGORY, 1, "plain_layout", split="test")[0])
    first = read_scan(scan_paths("real_layout", CATEGORY, "test")[0])
    print("same points:", np.array_equal(plain.points, first.points),
          "| same labels:", np.array_equal(plain.gt.labels, first.gt.labels))
    """),
    md("""
    ## Evaluate a method on the folder

    `opalign evaluate` walks the tree, predicts every frame and scores it; `--out` keeps one CSV
    row per frame and the summary as JSON. With the real dataset, point `--data` at one
    category's folder (`<dataset>/drawer_output/test`): its frames carry no `category` key, and
    none is needed, since the model says which category it is for.
    """),
    code("""
    %%bash
    set -e
    opalign evaluate --model "$CATEGORY" --data real_layout --method icp --out eval_icp
    """),
    code("""
    import csv

    with open("eval_icp/per_scan.csv") as fh:
        for row in csv.DictReader(fh):
            print(f"{Path(row['scan']).name}: mean IoU {100 * float(row['miou']):5.1f} %, "
                  f"rotation errors {row['rot_err_deg']} deg, translation errors {row['trans_err_m']} m, "
                  f"direction error {row['dir_err_deg']} deg")
    """),
]


PLUGIN = [
    md("""
    # Write a method plugin

    `opalign` and `icp` are plugins themselves: any class that subclasses
    `opalign.methods.base.Method` and is registered under the entry-point group
    `opalign.methods` becomes a method that `opalign predict --method NAME`, `opalign evaluate`
    and the Python API can use, with nothing changed in opalign. This notebook writes a tiny
    one, registers it the way `pip install` would, and runs it through `check_method`, the
    conformance suite every registered method passes.
    """),
    md("""
    ## The method

    A deliberately naive baseline, `pca`: the object pose is the cloud's principal axes and
    centroid, and parts are cut along the longest axis in the proportions `fit` measured on the
    training scans' labels. The contract, from `Method`:

    - the constructor only stores parameters; `fit(scans)` learns state whose names end in `_`
      and returns `self`;
    - `predict(points)` takes (N, 3) scan-frame metres, returns a `Prediction` in that frame:
      one pose per category part, label order; the category's joints, in order, with unit
      directions; one label per input point; `timing_ms["total"]`. It is deterministic, does not
      change its input, and raises `BadInputError` on unusable points (`validate_points` does
      the checks) and `NotFittedError` before `fit` or `load`;
    - `save(path)` writes atomically, `load(path)` reads it back or raises `BadInputError`
      naming the file.
    """),
    code("""
    import os

    os.makedirs("plugin", exist_ok=True)
    """),
    code("""
    %%writefile plugin/pca_baseline.py
    \"\"\"A tiny opalign method: principal axes as the pose, cuts along the longest axis as parts.\"\"\"

    import json
    import time

    import numpy as np

    from opalign.data.io import validate_points
    from opalign.errors import BadInputError
    from opalign.files import atomic_output
    from opalign.methods.base import JointEstimate, Method, NotFittedError, PartPose, Prediction


    class PCAMethod(Method):
        name = "pca"
        min_points = 16

        def fit(self, scans):
            counts = np.zeros(self.category_spec.num_parts)
            for scan in scans:
                if scan.gt is not None:
                    labels = scan.gt.labels[scan.gt.labels >= 0]
                    counts += np.bincount(labels, minlength=counts.size)
            if counts.sum() == 0:
                raise BadInputError("pca: no training scan has ground-truth labels")
            self.part_fractions_ = counts / counts.sum()
            return self

        def predict(self, points):
            if not hasattr(self, "part_fractions_"):
                raise NotFittedError("pca: fit or load the method first")
            validate_points(points, self.min_points)
            start = time.perf_counter()
            x = np.asarray(points, dtype=np.float64)
            centre = x.mean(axis=0)
            _, axes = np.linalg.eigh(np.cov((x - centre).T))
            R = axes[:, ::-1]  # columns: longest axis first
            # the sign of each axis' skewness makes the frame unique; the third axis makes it proper
            R = R * np.where(np.mean(((x - centre) @ R) ** 3, axis=0) < 0, -1.0, 1.0)
            R[:, 2] = np.cross(R[:, 0], R[:, 1])
            along = (x - centre) @ R[:, 0]
            rank = np.empty(len(x))
            rank[np.argsort(along, kind="stable")] = np.arange(len(x)) / len(x)
            labels = np.searchsorted(np.cumsum(self.part_fractions_)[:-1], rank, side="right")
            spec = self.category_spec
            parts = [PartPose(p, name, R.copy(), centre.copy()) for p, name in enumerate(spec.parts)]
            joints = []
            for joint in spec.joints:
                child = x[labels == joint.child]
                pivot = child.mean(axis=0) if len(child) else centre
                joints.append(JointEstimate(joint.parent, joint.child, joint.type, pivot, R @ np.asarray(joint.axis), 0.0))
            timing = {"total": (time.perf_counter() - start) * 1e3}
            return Prediction(self.category, self.name, parts, joints, labels.astype(np.int64), timing)

        def save(self, path):
            if not hasattr(self, "part_fractions_"):
                raise NotFittedError("pca: nothing to save before fit")
            with atomic_output(path, "w") as fh:
                json.dump({"category": self.category, "part_fractions": self.part_fractions_.tolist()}, fh)

        @classmethod
        def load(cls, path):
            try:
                with open(path) as fh:
                    data = json.load(fh)
                method = cls(data["category"])
                method.part_fractions_ = np.asarray(data["part_fractions"], dtype=np.float64)
            except (OSError, ValueError, KeyError, TypeError) as err:
                raise BadInputError(f"not a pca model ({type(err).__name__}: {err})", path) from None
            if method.part_fractions_.shape != (method.category_spec.num_parts,):
                raise BadInputError("part fractions do not fit the category", path)
            return method
    """),
    md("""
    ## Register it

    A plugin package declares its methods in its own metadata; in `pyproject.toml`:

    ```toml
    [project.entry-points."opalign.methods"]
    pca = "pca_baseline:PCAMethod"
    ```

    or in `setup.cfg`:

    ```ini
    [options.entry_points]
    opalign.methods =
        pca = pca_baseline:PCAMethod
    ```

    `pip install` turns that into an `entry_points.txt` inside the package's `.dist-info`
    folder, which is what opalign reads. The cell below writes that folder by hand next to the
    module, so nothing is installed: putting `plugin/` on the Python path is enough.
    """),
    code("""
    %%bash
    set -e
    mkdir -p plugin/pca_baseline-0.1.dist-info
    printf 'Metadata-Version: 2.1\\nName: pca-baseline\\nVersion: 0.1\\n' > plugin/pca_baseline-0.1.dist-info/METADATA
    printf '[opalign.methods]\\npca = pca_baseline:PCAMethod\\n' > plugin/pca_baseline-0.1.dist-info/entry_points.txt
    cat plugin/pca_baseline-0.1.dist-info/entry_points.txt
    """),
    code("""
    import importlib
    import sys

    sys.path.insert(0, os.path.abspath("plugin"))
    importlib.invalidate_caches()

    from opalign.methods.registry import available_methods, get_method

    for entry in available_methods():
        print(f"{entry.name:<8} {entry.error or entry.target}")
    PCAMethod = get_method("pca")
    """),
    md("""
    ## Run the conformance checks

    `check_method(cls, train_scans, test_scans)` runs the checks every registered method
    passes: predict before fit raises; fit returns self; the structure of each prediction
    (proper rotations, unit directions, the category's parts and joints, a label in range for
    every point); a JSON round trip; determinism and an untouched input; save then load
    predicts the same; NaN, too few points and wrong shapes raise `BadInputError`. It raises
    `AssertionError` saying what is wrong, and returns the names of the checks passed.
    """),
    code("""
    import numpy as np

    from opalign.data.generate import generate_scans
    from opalign.data.io import scan_from_arrays
    from opalign.testing import check_method

    train = [scan_from_arrays(record) for record in generate_scans("laptop", 8, split="train")]
    test = [scan_from_arrays(record) for record in generate_scans("laptop", 3, split="test")]
    print("passed:", ", ".join(check_method(PCAMethod, train, test)))
    """),
    md("""
    The checks catch real mistakes. A variant that mirrors its frame (a rotation with
    determinant -1, an easy slip when building a frame from eigenvectors) is refused:
    """),
    code("""
    class MirroredPCA(PCAMethod):
        def predict(self, points):
            pred = super().predict(points)
            for part in pred.parts:
                part.rotation = part.rotation * np.array([1.0, 1.0, -1.0])
            return pred


    try:
        check_method(MirroredPCA, train, test)
    except AssertionError as err:
        print("refused:", err)
    """),
    md("""
    ## Use it like the built-in methods

    The command line finds the plugin through the same entry point (here through `PYTHONPATH`,
    since nothing was installed), and `opalign evaluate` scores it beside the ICP baseline on
    the same test scans. No one expects principal axes to find a laptop's lid: the numbers show
    what a method that knows nothing of the category scores.
    """),
    code("""
    from opalign.data.generate import generate_dataset

    PCAMethod("laptop").fit(train).save("pca-laptop.json")
    generate_dataset("laptop", 3, "test_scans", split="test")
    os.environ["PYTHONPATH"] = os.path.abspath("plugin")
    """),
    code("""
    %%bash
    set -e
    opalign models
    opalign evaluate --model pca-laptop.json --data test_scans --method pca
    opalign evaluate --model laptop --data test_scans --method icp
    """),
]


NOTEBOOKS = {
    "01_quickstart.ipynb": QUICKSTART,
    "02_icp_vs_opalign.ipynb": COMPARISON,
    "03_train_your_category.ipynb": TRAINING,
    "04_opalign_real_dataset.ipynb": REAL_LAYOUT,
    "05_write_a_plugin.ipynb": PLUGIN,
}


def build(name: str) -> nbformat.NotebookNode:
    """The notebook ``name`` of :data:`NOTEBOOKS`, without outputs; cell ids are fixed so that the
    same cells give the same file."""
    stem = name.split("_")[0]
    cells = []
    for i, (kind, source) in enumerate(NOTEBOOKS[name]):
        make = nbformat.v4.new_markdown_cell if kind == "markdown" else nbformat.v4.new_code_cell
        cells.append(make(source, id=f"nb{stem}-{i:02d}"))
    notebook = nbformat.v4.new_notebook(cells=cells)
    notebook.metadata = {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"},
    }
    nbformat.validate(notebook)
    return notebook


def render(name: str) -> str:
    """The file text of notebook ``name``."""
    return nbformat.writes(build(name)) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="report differing notebooks, write nothing")
    args = parser.parse_args()
    stale = []
    for name in NOTEBOOKS:
        target = EXAMPLES / name
        text = render(name)
        if target.exists() and target.read_text() == text:
            continue
        stale.append(name)
        if not args.check:
            EXAMPLES.mkdir(exist_ok=True)
            target.write_text(text)
            print(f"wrote {target.relative_to(ROOT)}")
    if args.check and stale:
        print("differ from scripts/make_notebooks.py:", ", ".join(stale))
        sys.exit(1)


if __name__ == "__main__":
    main()

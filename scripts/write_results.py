"""Evaluate methods on the synthetic test split of every category and write docs/results.md.

    .venv/bin/python scripts/write_results.py [--methods icp] [--num 200] [--data /tmp/opalign-test]
                                              [--ablation CATEGORY] [--ablation-iterations 800]
                                              [--robustness]

For each category it generates the test split once (`opalign generate ... --split test`), runs
`opalign evaluate --method M --model <category>` on it with the shipped model, keeps each
summary.json under <data>/eval/<method>/<category>/, and writes the tables with the commands
that made them. Already evaluated (method, category) pairs are reused unless --force.

``--ablation C`` adds the paper's Table 4 on category C: `opalign train` with the shipped C
model's loss and network settings, once in full and once with each regulariser switched off
(L_regS, L_regD, L_regW, L_regJ), all with the same length (``--ablation-iterations``) so that
only the switched term differs, each scored on the same test split. At the shipped model's own
length the full row is the shipped model. Trained variants are reused unless --force. Without
--ablation, the Table 4 of the docs/results.md it replaces is carried over, marked as such, with
the commands that made it.

``--robustness`` scores each method again on the test split with sensor-like noise added
(:data:`ROBUSTNESS`, `opalign evaluate --jitter/--outliers`); without it, the noise section is
carried over the same way.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent / "opalign"
sys.path.insert(0, str(ROOT))

from opalign.categories import CATEGORIES, PRISMATIC, get_category  # noqa: E402
from opalign.eval.runner import format_summary  # noqa: E402


def run(cmd: list[str]) -> None:
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default="icp")
    parser.add_argument("--num", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data", default="/tmp/opalign-test")
    parser.add_argument("--categories", default=",".join(CATEGORIES))
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--ablation", metavar="CATEGORY", help="also train and score Table 4 on this category")
    parser.add_argument("--ablation-iterations", type=int, default=800)
    parser.add_argument("--robustness", action="store_true",
                        help="also score each method on the test split with sensor-like noise added")
    args = parser.parse_args()
    data = Path(args.data)
    summaries: dict[str, list[dict]] = {}
    robust: dict[tuple[str, str], dict[str, dict]] = {}
    commands = []
    for category in args.categories.split(","):
        split_dir = data / "scans" / category
        gen = [str(BIN), "generate", "--category", category, "--num", str(args.num), "--out",
               str(split_dir), "--seed", str(args.seed), "--split", "test", "--workers", "2"]
        commands.append(" ".join(["opalign", *gen[1:]]))
        if not (split_dir / ".complete").exists():
            run(gen)
            (split_dir / ".complete").write_text(time.strftime("%Y-%m-%d %H:%M:%S\n"))
        for method in args.methods.split(","):
            summary, cmd = evaluated(method, category, split_dir, data / "eval" / method / category, [], args,
                                     commands)
            summaries.setdefault(method, []).append(summary)
            record_figures(method, category, summary, cmd)
            if args.robustness:
                for name, flags in ROBUSTNESS:
                    robust.setdefault((method, category), {})[name] = evaluated(
                        method, category, split_dir, data / "eval" / f"{method}-{name}" / category, flags, args,
                        commands)[0]
    ablation = run_ablation(args, data, commands) if args.ablation else []
    write_markdown(summaries, ablation, commands, args, robust)


def evaluated(method: str, category: str, split_dir: Path, out: Path, flags: list[str], args,
              commands: list[str]) -> tuple[dict, list[str]]:
    """(the summary, the command) of `opalign evaluate` of the shipped ``category`` model of
    ``method`` on ``split_dir`` with ``flags``, written to ``out``: run where its summary is not
    there yet (or --force), its command listed in ``commands`` either way."""
    cmd = [str(BIN), "evaluate", "--model", category, "--data", str(split_dir), "--method", method,
           "--out", str(out), *flags]
    commands.append(" ".join(["opalign", *cmd[1:]]))
    if args.force or not (out / "summary.json").exists():
        run(cmd)
    return json.loads((out / "summary.json").read_text()), cmd


#: The heading of the --robustness section.
NOISE_HEADING = "## Sensor-like noise"
#: The noisy test splits of --robustness: a name (its eval folder) and `opalign evaluate`'s flags.
ROBUSTNESS = (("jitter-5mm", ["--jitter", "0.005"]),
              ("outliers-3pct", ["--jitter", "0.002", "--outliers", "0.03"]))


def robustness_table(summaries: dict[str, list[dict]], robust: dict) -> list[str]:
    """Per category and method, the part rotation error and IoU on the clean test split and on
    each noisy one (:data:`ROBUSTNESS`)."""
    names = ["clean"] + [name for name, _ in ROBUSTNESS]
    lines = ["| category | method | " + " | ".join(f"{name}: rotation deg, IoU %" for name in names) + " |",
             "|---|---|" + "---|" * len(names)]
    for method, rows in summaries.items():
        scored = [[row] + [robust[method, row["category"]][name] for name, _ in ROBUSTNESS]
                  for row in rows if (method, row["category"]) in robust]
        for cells in scored:
            lines.append(f"| {cells[0]['category']} | {method} | "
                         + " | ".join(f"{c['rot_err_deg']:.2f}, {c['miou_pct']:.1f}" for c in cells) + " |")
        if scored:
            means = [(statistics.mean(cells[i]["rot_err_deg"] for cells in scored),
                      statistics.mean(cells[i]["miou_pct"] for cells in scored)) for i in range(len(names))]
            lines.append(f"| **mean** | {method} | " + " | ".join(f"{r:.2f}, {u:.1f}" for r, u in means) + " |")
    return lines


#: Table 4's rows: the label and the loss terms switched off.
ABLATION = (("full", ()), ("w/o L_regS", ("regS",)), ("w/o L_regD", ("regD",)),
            ("w/o L_regW", ("regW",)), ("w/o L_regJ", ("regJ",)))


def run_ablation(args, data: Path, commands: list[str]) -> list[dict]:
    """Train and score each row of :data:`ABLATION` on ``args.ablation``; their summaries."""
    category = args.ablation
    shipped = json.loads((ROOT / "opalign" / "models" / "opalign" / f"{category}.json").read_text())
    split_dir = data / "scans" / category
    rows = []
    for label, off in ABLATION:
        name = "full" if not off else "no_" + "_".join(off)
        config = {"loss": {**shipped["config"]["loss"], "off": list(off)}, "net": shipped["config"]["net"]}
        model = data / "ablation" / category / f"{name}.pt"
        train = [str(BIN), "train", "--category", category, "--iterations", str(args.ablation_iterations),
                 "--seed", str(shipped["seed"]), "--time-limit", "0", "--config", json.dumps(config),
                 "--out", str(model)]
        # The full recipe at the shipped length is the shipped model: it is scored, not retrained.
        reuse = not off and shipped["iterations"] == args.ablation_iterations
        if reuse:
            model = ROOT / "opalign" / "models" / "opalign" / f"{category}.pt"
        out = data / "eval" / "ablation" / category / name
        score = [str(BIN), "evaluate", "--model", str(model), "--data", str(split_dir), "--method", "opalign",
                 "--out", str(out)]
        commands += [shipped["equivalent_cli"] if reuse else shlex.join(["opalign", *train[1:]]),
                     shlex.join(["opalign", *score[1:]])]
        if not reuse and (args.force or not model.exists()):
            model.parent.mkdir(parents=True, exist_ok=True)
            run(train)
        if args.force or not (out / "summary.json").exists():
            run(score)
        rows.append({**json.loads((out / "summary.json").read_text()), "method": f"opalign {label}"})
    return rows


def record_figures(method: str, category: str, summary: dict, cmd: list[str]) -> None:
    """Write the test-split figures into the shipped model's record, beside the model."""
    record_path = ROOT / "opalign" / "models" / method / f"{category}.json"
    if not record_path.exists():
        return
    record = json.loads(record_path.read_text())
    keys = ("num_scans", "miou_pct", "rot_err_deg", "trans_err_m", "pivot_err_m", "dir_err_deg", "fps")
    record["test_split"] = {"command": " ".join(["opalign", *cmd[1:]]), **{k: summary[k] for k in keys}}
    record_path.write_text(json.dumps(record, indent=2) + "\n")


def _mean_row(rows: list[dict], method: str) -> dict:
    keys = [k for k, v in rows[0].items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    mean = {"category": "**mean**", "method": method}
    for k in keys:
        vals = [r[k] for r in rows if r.get(k) is not None]
        mean[k] = sum(vals) / len(vals) if vals else None
    mean["num_scans"] = sum(r["num_scans"] for r in rows)
    return mean


#: A scan is "turned" when every part's rotation error exceeds this (degrees): the whole object
#: came out about a half turn off, the failure that dominates the rotation means.
TURNED_DEG = 135.0


def half_turns(per_scan_csv: Path) -> dict:
    """Share of turned scans (percent) and the mean / median rotation error (degrees, mean over
    parts) of the other scans, from an `opalign evaluate` per_scan.csv."""
    with open(per_scan_csv, newline="") as f:
        errors = [[float(v) for v in row["rot_err_deg"].split()] for row in csv.DictReader(f)
                  if row["rot_err_deg"]]
    turned = [min(e) > TURNED_DEG for e in errors]
    rest = [sum(e) / len(e) for e, t in zip(errors, turned) if not t]
    return {"turned_pct": 100.0 * sum(turned) / max(len(errors), 1),
            "rest_mean": statistics.fmean(rest) if rest else float("nan"),
            "rest_median": statistics.median(rest) if rest else float("nan")}


def half_turn_table(data: Path, summaries: dict[str, list[dict]]) -> list[str]:
    lines = ["| category | method | turned % | rotation deg, other scans (mean) | (median) |",
             "|---|---|---|---|---|"]
    for method, rows in summaries.items():
        for row in rows:
            h = half_turns(data / "eval" / method / row["category"] / "per_scan.csv")
            lines.append(f"| {row['category']} | {method} | {h['turned_pct']:.1f} | {h['rest_mean']:.2f} "
                         f"| {h['rest_median']:.2f} |")
    return lines


def _record(category: str) -> dict:
    """The shipped opalign model's record of ``category``, or {} where there is none."""
    path = ROOT / "opalign" / "models" / "opalign" / f"{category}.json"
    return json.loads(path.read_text()) if path.exists() else {}


def _shipped_records(key: str):
    """(category, section) of each shipped opalign model's record that has the section ``key``."""
    for category in CATEGORIES:
        section = _record(category).get(key)
        if section:
            yield category, section


def template_table() -> list[str]:
    """What predict takes of each shipped model's articulation search, from its record."""
    lines = ["| category | units | cell share | template labels | search poses | root refined (turned and shifted, "
             "or shifted) | label margin | search margin | state prior | IoU %, network / search / "
             "refined root / template on the network's parts / shifted root | rotation deg, network / search / "
             "refined root / shifted root, each with its labels "
             "| rotation deg of the parts output, under the network's / the template's labels |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for category, t in _shipped_records("calibration_template"):
        iou = " / ".join(f"{100 * v:.1f}" for v in t.get("cross_validated_iou", []))
        rot = " / ".join(f"{v:.1f}" for v in t.get("cross_validated_rotation_deg", []))
        by_labels = " / ".join(f"{v:.1f}" for v in t.get("cross_validated_labels_rotation_deg", []))
        flags = " | ".join("yes" if t.get(k) else "no" for k in ("use_labels", "use_poses"))
        flags += " | " + ("no" if not t.get("use_root") else "turned" if t.get("root_turns", True) else "shifted")
        lines.append(f"| {category} | {t.get('units', 'metres')} | {t.get('cell_share', 0.0):g} | {flags} "
                     f"| {t.get('label_bias', 0.0):g} | {t.get('search_bias', 0.0):g} | {t.get('state_prior', 0.0):g} | {iou} | {rot} | {by_labels} |")
    return lines


def frames_table() -> list[str]:
    """How each shipped model's calibration corrects the object frame, from its record."""
    lines = ["| category | box frame | view prior (template weight, or the turn classifier) | rotation deg: "
             "network / views / faces, views (best template weight each) / turn classifier (best) |",
             "|---|---|---|---|"]
    for category, f in _shipped_records("calibration_frames"):
        figures = f["cross_validated_rotation_deg"]
        weight = f["view_prior_template_weight"]
        prior = "no" if weight is None else ("nearest view" if weight == 0 else f"{weight:g}")
        # Older records say True for the linear classifier.
        kind = f.get("view_prior_classifier")
        prior = prior if not kind else "hidden-layer classifier" if kind == "hidden" else "linear classifier"
        prior += ", two side directions" if f.get("view_prior_sides") == 2 else ""
        views, faces, classified = (_best(figures, lambda k: k.startswith("views") and "classifier" not in k),
                                    _best(figures, lambda k: k.startswith("faces, views") and "classifier" not in k),
                                    _best(figures, lambda k: "classifier" in k))
        lines.append(f"| {category} | {'yes' if f['box_frame'] else 'no'} | {prior} "
                     f"| {figures['network']:.1f} / {views:.1f} / {faces:.1f} / {classified:.1f} |")
    return lines


def states_table() -> list[str]:
    """Each shipped model's state correction, from its record."""
    lines = ["| category | per joint: used, slope, offset (deg, or mm for a prismatic joint), mean part error "
             "without / with it (rotation deg, or translation mm) |", "|---|---|"]
    for category, c in _shipped_records("calibration_state_correction"):
        cells = []
        for spec, use, slope, offset, (before, after) in zip(get_category(category).joints, c["use"], c["slope"],
                                                              c["offset"], c["cross_validated"]):
            mm = spec.type == PRISMATIC
            scale = 1000.0 if mm else 1.0
            offset = f"{offset * 1000:.1f} mm" if mm else f"{math.degrees(offset):.1f} deg"
            cells.append(f"{'used' if use else 'not used'}, {slope:.3f}, {offset}, "
                         f"{before * scale:.2f} / {after * scale:.2f}")
        lines.append(f"| {category} | {'; '.join(cells)} |")
    return lines


def root_faces_table() -> list[str]:
    """Whether each shipped model's predict searches again from the root's faces, from its
    shifts, and with the template stretched, from its record."""
    lines = ["| category | searched again from the root's faces | mean part rotation error without / with "
             "(deg) | from its shifts | without / with (deg) | with the template stretched | without / with "
             "(deg) |", "|---|---|---|---|---|---|---|"]
    for category, faces in _shipped_records("calibration_root_faces"):
        cells = []
        record = _record(category)
        for c in (faces, record.get("calibration_root_shifts"), record.get("calibration_stretches")):
            cells += ["", ""] if c is None else [
                "yes" if c["used"] else "no", "{:.2f} / {:.2f}".format(*c["cross_validated"])]
        lines.append(f"| {category} | " + " | ".join(cells) + " |")
    return lines


def strays_table() -> list[str]:
    """Whether each shipped model's predict leaves stray returns out of its sample, and the
    validation figures it was chosen on, from its record."""
    lines = ["| category | drops stray returns | mean part rotation error without, clean / 3 % stray (deg) "
             "| with (deg) |", "|---|---|---|---|"]
    for category, c in _shipped_records("strays_chosen"):
        off, on = (c["rotation_deg_clean_and_stray"][k] for k in ("off", "on"))
        lines.append(f"| {category} | {'yes' if c['drop_strays'] else 'no'} | {off[0]:.2f} / {off[1]:.2f} | "
                     f"{on[0]:.2f} / {on[1]:.2f} |")
    return lines


def consensus_table() -> list[str]:
    """Which of a few samples' predictions each shipped model's predict keeps, and the validation
    figures it was chosen on, from its record."""
    from opalign.train.consensus import CONSENSUS_RULES

    lines = ["| category | keeps | " + " | ".join(f"{rule}, clean / 3 % stray (deg)" for rule in CONSENSUS_RULES) + " |",
             "|---|---|" + "---|" * len(CONSENSUS_RULES)]
    for category, c in _shipped_records("consensus_chosen"):
        figures = c["rotation_deg_clean_and_stray"]
        lines.append(f"| {category} | {c['consensus']} | "
                     + " | ".join("{:.2f} / {:.2f}".format(*figures[rule]) for rule in CONSENSUS_RULES) + " |")
    return lines


def _best(figures: dict, named) -> float:
    """The least of the figures whose way's name ``named(name)`` says; NaN where none is."""
    return min((v for k, v in figures.items() if named(k)), default=float("nan"))


def write_markdown(summaries: dict[str, list[dict]], ablation: list[dict], commands: list[str], args,
                   robust: dict | None = None) -> None:
    lines = ["# Results", "",
             "Generated by `scripts/write_results.py` (do not edit by hand). Synthetic test split: "
             f"{args.num} scans per category from 20 object instances never seen in training, seed "
             f"{args.seed}. Metrics as SPEC section 4: errors are means over parts (joints); rates "
             "are the percentage of scans whose every part (joint) is within the threshold.", ""]
    for method, rows in summaries.items():
        lines += [f"## {method}", "", format_summary(rows + [_mean_row(rows, method)]), ""]
    lines += ["## Whole-object half turns", "",
              f"A scan is turned when every part's rotation error exceeds {TURNED_DEG:.0f} degrees: the "
              "object came out about a half turn off (on two-part objects, with its parts swapped). "
              "These scans dominate the rotation means above; the other scans' errors are these.", "",
              *half_turn_table(Path(args.data), summaries), ""]
    if "opalign" in summaries:
        lines += ["## The calibration's object frame corrections", "",
                  "Each opalign model's calibration tries, five-fold and grouped by object instance "
                  "(docs/concepts.md), snapping the object frame onto the faces it sees (the box frame) "
                  "and turning it by the training views (the view prior, the part template's fit "
                  "weighing in at 200, 1,000 or 3,000 degrees per unit of cost, or the turn classifier "
                  "choosing among the plausible turns by what the points show: a logistic regression, or "
                  "one over a hidden layer, among the turns of the box frame of the densest side direction "
                  "or of the two densest together), each scored with its "
                  "best use of the articulation search below, and keeps the simplest way within 0.5 "
                  "degrees of the best where that beats none by 1 degree. The figures are the "
                  "cross-validated mean part rotation errors (training scans, not the test split).", "",
                  *frames_table(), "",
                  "## The calibration's articulation search", "",
                  "Each opalign model's calibration tries the articulation search on its own training "
                  "scans, five-fold and grouped by object instance (docs/concepts.md), and predict takes "
                  "its moving-part poses and joint states where the mean part rotation error drops by at "
                  "least 0.5 degrees, its refinement of the root part's pose where that beats both by "
                  "0.5 degrees, and the labels of its part template posed at the parts predict outputs "
                  "(the search's, or the network's) where the mean part IoU rises by at least 1 point, "
                  "or falls by less and the rotation error drops by 0.5 degrees (the labels choose the "
                  "part correspondence the poses are scored under), "
                  "under the frame corrections above, scored as the evaluation scores (under each scan's "
                  "best-IoU part correspondence). A point takes a moving part's label where it lies "
                  "nearer to it than to the root part by the label margin (in tau^2 of squared "
                  "distance), the margin with the best mean IoU on the training scans; the template's "
                  "IoU figures are at their margin, cross-validated. In the search's cost a moving "
                  "part explains a point only where it is nearer by the search margin, the margin of "
                  "a grid whose search lowers the training scans' rotation error most (by 0.5 degrees "
                  "at least); the search's rotation figures are at it. The state prior (the weight, per "
                  "observed point, of each joint's squared state off the middle of its range, in half "
                  "ranges) is chosen the same way at that margin. "
                  "The template is built, and all of this fitted, in metres and in each scan's "
                  "normalisation scale (units), each part keeping the cells that a share of the training "
                  "scans put points of it in (cell share: flying pixels and the outskirts of parts that "
                  "vary go); a build is kept over simpler ones where its mean IoU (points) less its "
                  "rotation error (degrees) is higher by 1. "
                  "The figures are those cross-validated means (training scans, not the test split).", "",
                  *template_table(), "",
                  "## The calibration's root faces", "",
                  "The box frame above reads the object frame off every visible face, and a moving "
                  "part's face seen larger than the root's (a safe's door wide open, a suitcase's lid) "
                  "pulls it to the part's angle. After the search, each opalign model's predict may "
                  "snap the root part's frame onto the faces of the points the search labelled root "
                  "alone, and search again from there, where that lowers the mean part rotation error "
                  "by 0.5 degrees, five-fold and grouped by object instance, each scan searched with a "
                  "template built without its fold (docs/concepts.md). Then, kept the same way, it may search "
                  "again from the root shifted across its horizontal axes (a 3 x 3 grid, steps of 0.15 "
                  "of the template's extent; the best fit taken): a door open wide moves the points' "
                  "centre, and the network's calibrated offsets leave the box that far off. Last, kept the "
                  "same way and run before the other two, it may search again with the template's canonical "
                  "frame stretched (its vertical axis by 0.8, 1 or 1.25, its horizontal ones together by "
                  "0.85, 1 or 1.15; the best fit taken): a template pooled over instances has their mean "
                  "proportions. A category without the row, or without a step's cells, was calibrated "
                  "before the step.", "",
                  *root_faces_table(), "",
                  "## Stray returns left out of the sample", "",
                  "Each opalign model's predict may replace the points of its 1024-point sample that lie "
                  "far from every surface (the mean distance to their 8 nearest among 4096 further points "
                  "of the scan over 6 times the median; docs/concepts.md). A calibration fitted since the "
                  "filter keeps it on (its training scans' 2048-point pools leave no room for the reference, "
                  "so it fits on plain samples); for the models calibrated before it, `scripts/"
                  "train_models.py --strays` chose the setting whose mean part rotation errors, clean plus "
                  "with 3 % of the points stray, sum lower on the validation split (`opalign generate --split "
                  "val`: 300 scans of 30 objects that neither the training nor the test split shows). Those "
                  "validation figures:", "",
                  *strays_table(), "",
                  "## The consensus over samples", "",
                  "The network reads a 1024-point sample of a scan, and what it makes of a box-like "
                  "object's frame turns with the sample. Where a scan holds more points than a sample, "
                  "each opalign model's predict may read three (seeds 0, 1, 2), run the whole method on each and keep "
                  "one prediction: the medoid (the one whose part rotations lie nearest the others') or "
                  "the one whose articulation search explains its sample best (the lowest fit cost; "
                  "opalign.train.consensus). `scripts/train_models.py --consensus` chose the rule per "
                  "model on the validation split, clean and with 3 % of the points stray, the first "
                  "sample alone (one) unless a rule lowers the sum of the two by 0.5 degrees "
                  "(it takes three times the time):", "",
                  *consensus_table(), "",
                  "## The calibration's state correction", "",
                  "The states the articulation search finds regress toward the middle of their range "
                  "(its template is pooled over instances). Each opalign model's calibration fits, per "
                  "joint, the line from the states predict outputs to the training scans' GT states "
                  "(signed like the predicted direction), each scan searched with a template built "
                  "without its fold, and predict moves each child part about its joint's axis by what "
                  "the line adds, where that lowers the mean part rotation error by 0.25 degrees (a "
                  "prismatic joint's: the mean part translation error, by 1 mm), five-fold and grouped by object instance, each fold corrected by the other folds' "
                  "lines (docs/concepts.md). A category without the row was calibrated before the "
                  "correction.", "",
                  *states_table(), ""]
    target = ROOT / "docs" / "results.md"
    previous = target.read_text() if target.exists() else ""
    if robust:
        lines += [NOISE_HEADING, "",
                  "The same test split with noise added to the points each method sees, seeded "
                  "(`opalign evaluate --jitter M --outliers SHARE`; the ground truth stays): Gaussian "
                  "noise of 5 mm on every coordinate, and 2 mm with 3 % of the points moved off by a "
                  "further 10 cm per coordinate (stray returns). The generated scans hold a depth "
                  "camera's flying pixels already, and the models were trained and calibrated on "
                  "them, with 1 mm of jitter.", "",
                  *robustness_table(summaries, robust), ""]
    else:
        lines += carried_section(previous, NOISE_HEADING, lambda line: "--jitter" in line)
    if ablation:
        lines += [f"## Ablation (the paper's Table 4) on {args.ablation}", "",
                  f"Each row trains {args.ablation_iterations} steps with the shipped {args.ablation} "
                  "model's settings, the named regulariser switched off, the same seed and data; the "
                  "full row is the same recipe with nothing switched off (the shipped model). Scored on "
                  "the test split above. A run repeats exactly only with the same threads on the same "
                  "machine: L_regW stays at zero through these runs (no part's share falls to its "
                  "floor), so its row is the full recipe trained again, and its difference from the full "
                  "row is what two runs of one recipe differ by.",
                  "", format_summary(ablation), ""]
    else:
        lines += carried_section(previous, "## Ablation", lambda line: "/ablation/" in line)
    lines += ["## Commands", "", "```", *commands, "```", ""]
    target.write_text("\n".join(lines))
    print(f"wrote {target}")


#: Said under a section carried over from an earlier run (``carried_section``).
CARRIED = ("Carried over from an earlier run of this script (made by the commands below), not measured "
           "again in the run that wrote the rest of this page, which was not given --ablation.")


def carried_section(previous: str, heading: str, made: Callable[[str], bool]) -> list[str]:
    """The section of a previous docs/results.md (``previous``) whose heading starts with
    ``heading``, marked as carried over and followed by the commands that made it (the listed
    ``opalign`` commands for which ``made`` is true), or [] where it has none: a run without
    --ablation or --robustness keeps those tables rather than dropping them."""
    start = previous.find("\n" + heading)
    if start < 0:
        return []
    end = previous.find("\n## ", start + 1)
    section = previous[start + 1:end if end >= 0 else len(previous)].rstrip("\n").split("\n")
    made_by = [line for line in previous.split("\n") if line.startswith("opalign ") and made(line)]
    if CARRIED not in section:
        section[1:1] = ["", CARRIED]
        section += ["", "```", *made_by, "```"]
    return section + [""]


if __name__ == "__main__":
    main()

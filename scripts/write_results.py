"""Score the shipped opalign models on generated splits and write docs/results.md.

    .venv/bin/python scripts/write_results.py [--data /tmp/opalign-results] [--categories laptop,safe]

Every figure comes from a package command, listed under its table:

- the test split: 200 scans of 20 objects that training never shows (`opalign generate
  --split test --seed 0`), scored with each shipped model as it ships;
- the paper's stages: each model calibrated again with `opalign calibrate --stages paper`
  on the same 20 labelled training scans;
- the label budget: each model calibrated again with the default stages on the first 1, 5
  and 100 labelled training scans (20 is the shipped model);
- held-out shape families: 50 scans of 25 objects from the test split and from the
  test-families split (`--split test-families`), with the current generator, per family too.

Sections this script does not measure (release 0.1's supervised figures)
are carried over verbatim from the docs/results.md it replaces. Evaluations already made under
--data are reused unless --force.
"""

from __future__ import annotations

import argparse
import csv
import json
import shlex
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent / "opalign"
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from opalign.categories import CATEGORIES  # noqa: E402
from opalign.data.generate.objects import instance_family  # noqa: E402
from opalign.eval.runner import format_summary  # noqa: E402

BUDGETS = (1, 5, 20, 100)
SHIPPED_LABELS = 20
#: The sections carried over from the page this one replaces (the first where --supervised does
#: not measure it again).
SUPERVISED = "## Supervised: 20 labelled scans"
CARRIED = (SUPERVISED, "## Supervised: release 0.1")
#: The held-out-family comparison: scans and objects per category and split.
FAMILY_SCANS, FAMILY_INSTANCES = 50, 25
FAMILY_KEYS = (("IoU %", "miou_pct", 1, 1), ("rotation deg", "rot_err_deg", 2, 1), ("direction deg", "dir_err_deg", 2, 1),
               ("parts 10deg10cm %", "part_rate_10", 1, 100), ("joints 10deg10cm %", "joint_rate_10", 1, 100))


def run(args: list) -> None:
    print("$", shlex.join(map(str, args)), flush=True)
    subprocess.run([str(a) for a in args], check=True)


def shown(args: list) -> str:
    """A command as the page shows it: `opalign ...`, the scratch folder as DATA."""
    return "opalign " + shlex.join(map(str, args)).replace(str(DATA), "DATA")


DATA = Path("/tmp/opalign-results")


class Page:
    """The commands run for the page, in order."""

    def __init__(self, force: bool):
        self.force = force
        self.commands: list[str] = []

    def once(self, args: list, made: Path) -> None:
        self.commands.append(shown(args))
        if self.force or not made.exists():
            run([BIN, *args])

    def generated(self, category: str, split: str, num: int, seed: int, instances: int | None = None,
                  name: str | None = None) -> Path:
        folder = DATA / "scans" / (name or f"{split}-{seed}") / category
        args = ["generate", "--category", category, "--num", str(num), "--seed", str(seed), "--split", split,
                "--workers", "2", "--out", folder] + (["--instances", str(instances)] if instances else [])
        self.commands.append(shown(args))
        if not (folder / ".complete").exists():
            run([BIN, *args])
            (folder / ".complete").touch()
        return folder

    def evaluated(self, model, data: Path, name: str, method: str = "opalign") -> dict:
        out = DATA / "eval" / name
        self.once(["evaluate", "--model", model, "--data", data, "--out", out]
                  + (["--method", method] if method != "opalign" else []), out / "summary.json")
        return json.loads((out / "summary.json").read_text())

    def calibrated(self, category: str, train: Path, labelled: int, stages: str) -> Path:
        out = DATA / "models" / f"{category}-{stages}-{labelled}.pt"
        out.parent.mkdir(parents=True, exist_ok=True)
        self.once(["calibrate", "--model", category, "--data", train, "--labelled", str(labelled),
                   "--stages", stages, "--out", out], out)
        return out


def mean(rows: list[dict], key: str) -> float:
    return statistics.mean(r[key] for r in rows)


def compact_table(rows: dict[str, list[dict]], keys=(("IoU %", "miou_pct", 1, 1), ("rotation deg", "rot_err_deg", 2, 1),
                                                       ("direction deg", "dir_err_deg", 2, 1))) -> list[str]:
    """One row per category, a column group per setting: ``rows`` maps a setting to its nine
    summaries in category order; ``keys`` are (column label, summary key, digits, scale)."""
    names = list(rows)
    lines = ["| category | " + " | ".join(f"{n}: {label}" for n in names for label, *_ in keys) + " |",
             "|---|" + "---|" * (len(names) * len(keys))]
    categories = [s["category"] for s in rows[names[0]]]
    for i, category in enumerate(categories):
        cells = [f"{rows[n][i][key] * scale:.{digits}f}" for n in names for _, key, digits, scale in keys]
        lines.append(f"| {category} | " + " | ".join(cells) + " |")
    cells = [f"{mean(rows[n], key) * scale:.{digits}f}" for n in names for _, key, digits, scale in keys]
    lines.append("| **mean** | " + " | ".join(f"**{c}**" for c in cells) + " |")
    return lines


def _per_scan_means(cell: str) -> float:
    """The mean of a per_scan.csv cell of space-separated values (one per part or joint)."""
    values = [float(v) for v in cell.split()]
    return float(np.mean(values)) if values else float("nan")


def family_rows(category: str, eval_dir: Path) -> list[tuple]:
    """(family, scans, IoU %, rotation deg, direction deg) per shape family of an evaluation's
    per_scan.csv, in the order the families first appear; scans that failed are left out."""
    by_family: dict[str, list] = {}
    with open(eval_dir / "per_scan.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            if not row["miou"]:
                continue
            instance = int(Path(row["scan"]).parts[-4])  # .../<split>/<instance>/0/input_2/<index>.npz
            by_family.setdefault(instance_family(category, instance).name, []).append(
                (100 * float(row["miou"]), _per_scan_means(row["rot_err_deg"]), _per_scan_means(row["dir_err_deg"])))
    return [(family, len(v), *np.nanmean(np.array(v), axis=0)) for family, v in by_family.items()]


def family_table(categories: list[str], rows: dict[str, list[list[tuple]]]) -> list[str]:
    """One row per (category, split, family): ``rows`` maps a split to its per-category lists of
    :func:`family_rows`."""
    lines = ["| category | split | family | scans | IoU % | rotation deg | direction deg |", "|---|---|---|---|---|---|---|"]
    for i, category in enumerate(categories):
        for split, per_category in rows.items():
            for family, n, iou, rotation, direction in per_category[i]:
                lines.append(f"| {category} | {split} | {family} | {n} | {iou:.1f} | {rotation:.2f} | {direction:.2f} |")
    return lines


def part_iou(eval_dir: Path, part: int) -> float:
    """The mean IoU (%) of GT part ``part`` over an evaluation's scans that did not fail."""
    with open(eval_dir / "per_scan.csv", newline="") as fh:
        values = [float(row["part_iou"].split()[part]) for row in csv.DictReader(fh) if row["part_iou"]]
    return 100 * float(np.mean(values))


def families_section(categories, usual, held, usual_rows, held_rows, drawer_iou) -> list[str]:
    """The "Held-out shape families" section: the summaries of both splits per category, their
    ratio, the per-family breakdown; ``drawer_iou`` is the moving drawer's IoU (%) on
    test-families, or None without drawers."""
    ratio = mean(held, "rot_err_deg") / mean(usual, "rot_err_deg")
    flat = [(c, *row) for c, rows in zip(categories, held_rows) for row in rows]
    worst = max(flat, key=lambda r: r[4])
    best = min(flat, key=lambda r: r[4])
    hardest = max(((c, *row) for c, rows in zip(categories, usual_rows) for row in rows), key=lambda r: r[4])
    within = [u["category"] for u, h in zip(usual, held) if h["rot_err_deg"] <= 1.5 * u["rot_err_deg"]]
    beyond = [u["category"] for u, h in zip(usual, held) if h["rot_err_deg"] > 1.5 * u["rot_err_deg"]]
    lines = [
        "## Held-out shape families",
        "",
        "The generator builds each category from several shape families ([data](data.md#shape-families)).",
        "The test-families split shows only families that the train, val and test splits never use.",
        "It stands in for objects that someone else modelled.",
        f"Both splits here: {FAMILY_SCANS} scans of {FAMILY_INSTANCES} objects per category, from the current generator.",
        "",
        "The shipped models were trained on the training families alone.",
        "",
        *compact_table({"test": usual, "test-families": held}, keys=FAMILY_KEYS),
        "",
        f"Mean part rotation: {mean(held, 'rot_err_deg'):.2f} deg on test-families, "
        f"{mean(usual, 'rot_err_deg'):.2f} deg on test ({ratio:.2f} times).",
        f"Within 1.5 times the test split's part rotation: {', '.join(within) or 'none'}.",
        f"Beyond it: {', '.join(beyond) or 'none'}.",
        f"Best held-out family by rotation: {best[0]} {best[1]} ({best[4]:.1f} deg).",
        f"Worst: {worst[0]} {worst[1]} ({worst[4]:.1f} deg).",
        f"On the test split, the hardest training family: {hardest[0]} {hardest[1]} ({hardest[4]:.1f} deg).",
    ]
    if drawer_iou is not None:
        drawer = held[categories.index("drawer")]
        lines.append(f"Drawers on test-families: the moving drawer's IoU is {drawer_iou:.1f} %, "
                     f"its joint direction {drawer['dir_err_deg']:.1f} deg off.")
    lines += [
        "",
        "By family (errors are means over the family's scans):",
        "",
        *family_table(categories, {"test": usual_rows, "test-families": held_rows}),
        "",
    ]
    return lines


def carried_sections(path: Path) -> list[str]:
    """The :data:`CARRIED` sections of the page at ``path``, verbatim."""
    if not path.exists():
        return []
    text, out = path.read_text(), []
    for heading in CARRIED:
        start = text.find(heading + "\n")
        if start < 0:
            continue
        end = text.find("\n## ", start + len(heading))
        out.append(text[start:end if end >= 0 else len(text)].strip())
    return out


def agreement_table(categories: list[str]) -> list[str]:
    lines = ["| category | up axis | view direction |", "|---|---|---|"]
    for category in categories:
        record = json.loads((ROOT / "opalign" / "models" / "opalign" / f"{category}.json").read_text())
        agree = record.get("frame_agreement") or {}
        lines.append(f"| {category} | {agree.get('agree_up', float('nan')):.3f} | "
                     f"{agree.get('agree_view', float('nan')):.3f} |")
    return lines


def main() -> None:
    global DATA
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(DATA))
    parser.add_argument("--categories", default=",".join(CATEGORIES))
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--supervised", action="store_true",
                        help="also calibrate each model with --stages supervised and score it")
    args = parser.parse_args()
    DATA = Path(args.data)
    page = Page(args.force)
    categories = args.categories.split(",")
    shipped, paper, supervised, icp = [], [], [], []
    usual, held, usual_rows, held_rows = [], [], [], []
    budget = {n: [] for n in BUDGETS}
    for category in categories:
        test = page.generated(category, "test", 200, 0)
        train = page.generated(category, "train", max(BUDGETS), 0, instances=50)
        shipped.append(page.evaluated(category, test, f"test/{category}"))
        paper.append(page.evaluated(page.calibrated(category, train, SHIPPED_LABELS, "paper"), test,
                                    f"paper/{category}"))
        for n in BUDGETS:
            budget[n].append(shipped[-1] if n == SHIPPED_LABELS else page.evaluated(
                page.calibrated(category, train, n, "default"), test, f"budget-{n}/{category}"))
        if args.supervised:
            supervised.append(page.evaluated(page.calibrated(category, train, SHIPPED_LABELS, "supervised"), test,
                                             f"supervised/{category}"))
        for split, summaries, rows in (("test", usual, usual_rows), ("test-families", held, held_rows)):
            data = page.generated(category, split, FAMILY_SCANS, 0, instances=FAMILY_INSTANCES,
                                  name=f"families-{split}-0")
            summaries.append(page.evaluated(category, data, f"families-{split}/{category}"))
            rows.append(family_rows(category, DATA / "eval" / f"families-{split}" / category))
        icp.append(page.evaluated(category, DATA / "scans" / "families-test-0" / category, f"icp/{category}", "icp"))
    drawer_iou = part_iou(DATA / "eval" / "families-test-families" / "drawer", 1) if "drawer" in categories else None
    families = families_section(categories, usual, held, usual_rows, held_rows, drawer_iou)
    write(categories, shipped, paper, budget, supervised, families, icp, usual, page.commands)


def write(categories, shipped, paper, budget, supervised, families, icp, usual, commands) -> None:
    path = ROOT / "docs" / "results.md"
    carried = carried_sections(path)
    if supervised:
        carried = [c for c in carried if not c.startswith(SUPERVISED)]
        carried.insert(0, "\n".join([
            SUPERVISED, "",
            "Reported apart: `--stages supervised` on the same networks and the same 20 labelled scans.",
            "It fits a template of their GT parts, frame classifiers on their GT rotations and state lines on their GT states.",
            "",
            *compact_table({"default": shipped, "supervised": supervised}),
        ]))
    lines = [
        "# Results",
        "",
        "Generated by `scripts/write_results.py` (do not edit by hand).",
        "Metrics are the paper's: errors are means over parts (joints).",
        "Rates are the share of scans whose every part (joint) is within the threshold.",
        "Every opalign network below was trained without labels.",
        f"Its calibration read the GT of {SHIPPED_LABELS} labelled training scans, unless a table says otherwise.",
        "",
        "## opalign, as shipped",
        "",
        "The test split: 200 scans of 20 objects per category that training never shows.",
        "The default stages: the paper's calibration, then three label-free predict steps:",
        "the stray filter, the parts posed from the network's template, and the medoid of three samples.",
        "",
        format_summary(shipped),
        "",
        "## The paper's calibration alone",
        "",
        "The same networks, calibrated with `--stages paper` on the same 20 labelled scans.",
        "Predict then reads one plain sample of each scan.",
        "",
        *compact_table({"paper": paper, "default": shipped}),
        "",
        "## How many labelled scans",
        "",
        "The same networks, calibrated with the default stages on the first N labelled training scans.",
        "",
        *compact_table({f"{n} scans": budget[n] for n in BUDGETS}, keys=(("rotation deg", "rot_err_deg", 2, 1),)),
        "",
        "| labelled scans | " + " | ".join(str(n) for n in BUDGETS) + " |",
        "|---|" + "---|" * len(BUDGETS),
        "| mean IoU % | " + " | ".join(f"{mean(budget[n], 'miou_pct'):.1f}" for n in BUDGETS) + " |",
        "| mean direction deg | " + " | ".join(f"{mean(budget[n], 'dir_err_deg'):.2f}" for n in BUDGETS) + " |",
        "",
        *families,
        "## icp",
        "",
        f"The ICP baseline on the held-out-family section's test split ({FAMILY_SCANS} scans per category),",
        "beside opalign as shipped on the same scans. Its templates are fitted on 120 labelled training scans.",
        "",
        *compact_table({"icp": icp, "opalign": usual}),
        "",
        "## Frame agreement while training",
        "",
        "The label-free signal training prints: how well the clouds agree on where the camera was,",
        "in the network's frame (1: all agree; about 0.25 for a batch of 16 random frames).",
        "It is the mean over the last 100 training steps.",
        "",
        *agreement_table(categories),
        "",
        *[part for section in carried for part in (section, "")],
        "## Commands",
        "",
        "DATA is the scratch folder of `scripts/write_results.py --data`.",
        "",
        "```",
        *dict.fromkeys(commands),
        "```",
        "",
    ]
    path.write_text("\n".join(lines))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

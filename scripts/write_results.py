"""Score the shipped opalign models on generated splits and write docs/results.md.

    .venv/bin/python scripts/write_results.py [--data /tmp/opalign-results] [--categories laptop,safe]

Every figure comes from a package command, listed under its table:

- the test split: 200 scans of 20 objects that training never shows (`opalign generate
  --split test --seed 0`), scored with each shipped model as it ships;
- the paper's stages: each model calibrated again with `opalign calibrate --stages paper`
  on the same 20 labelled training scans;
- the label budget: each model calibrated again with the default stages on the first 1, 5
  and 100 labelled training scans (20 is the shipped model);
- unseen objects: 300 scans of 30 more objects (`--split test --seed 2 --instances 50`, the
  objects after the test split's first 20).

Sections this script does not measure (the ICP baseline, the supervised previous release)
are carried over verbatim from the docs/results.md it replaces. Evaluations already made under
--data are reused unless --force.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent / "opalign"
sys.path.insert(0, str(ROOT))

from opalign.categories import CATEGORIES  # noqa: E402
from opalign.eval.runner import format_summary  # noqa: E402

BUDGETS = (1, 5, 20, 100)
SHIPPED_LABELS = 20
#: The sections carried over from the page this one replaces (the first where --supervised does
#: not measure it again).
SUPERVISED = "## Supervised: 20 labelled scans"
CARRIED = (SUPERVISED, "## icp", "## Supervised: the previous release")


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

    def generated(self, category: str, split: str, num: int, seed: int, instances: int | None = None) -> Path:
        folder = DATA / "scans" / f"{split}-{seed}" / category
        args = ["generate", "--category", category, "--num", str(num), "--seed", str(seed), "--split", split,
                "--workers", "2", "--out", folder] + (["--instances", str(instances)] if instances else [])
        self.commands.append(shown(args))
        if not (folder / ".complete").exists():
            run([BIN, *args])
            (folder / ".complete").touch()
        return folder

    def evaluated(self, model, data: Path, name: str) -> dict:
        out = DATA / "eval" / name
        self.once(["evaluate", "--model", model, "--data", data, "--out", out], out / "summary.json")
        return json.loads((out / "summary.json").read_text())

    def calibrated(self, category: str, train: Path, labelled: int, stages: str) -> Path:
        out = DATA / "models" / f"{category}-{stages}-{labelled}.pt"
        out.parent.mkdir(parents=True, exist_ok=True)
        self.once(["calibrate", "--model", category, "--data", train, "--labelled", str(labelled),
                   "--stages", stages, "--out", out], out)
        return out


def unseen_objects(page: Page, category: str) -> Path:
    """The 30 objects of the test split's seed-2 scans after the test split's first 20."""
    every = page.generated(category, "test", 500, 2, instances=50)
    folder = DATA / "scans" / "unseen" / category
    if not (folder / ".complete").exists():
        shutil.rmtree(folder, ignore_errors=True)
        split = next(every.glob("*_output/test"))
        kept = sorted(split.iterdir(), key=lambda p: int(p.name))[20:]
        for instance in kept:
            shutil.copytree(instance, folder / split.relative_to(every) / instance.name)
        (folder / ".complete").touch()
    return folder


def mean(rows: list[dict], key: str) -> float:
    return statistics.mean(r[key] for r in rows)


def compact_table(rows: dict[str, list[dict]], keys=(("IoU %", "miou_pct", 1), ("rotation deg", "rot_err_deg", 2),
                                                       ("direction deg", "dir_err_deg", 2))) -> list[str]:
    """One row per category, a column group per setting: ``rows`` maps a setting to its nine
    summaries in category order."""
    names = list(rows)
    lines = ["| category | " + " | ".join(f"{n}: {label}" for n in names for label, _, _ in keys) + " |",
             "|---|" + "---|" * (len(names) * len(keys))]
    categories = [s["category"] for s in rows[names[0]]]
    for i, category in enumerate(categories):
        cells = [f"{rows[n][i][key]:.{digits}f}" for n in names for _, key, digits in keys]
        lines.append(f"| {category} | " + " | ".join(cells) + " |")
    cells = [f"{mean(rows[n], key):.{digits}f}" for n in names for _, key, digits in keys]
    lines.append("| **mean** | " + " | ".join(f"**{c}**" for c in cells) + " |")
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
    shipped, paper, unseen, supervised = [], [], [], []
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
        unseen.append(page.evaluated(category, unseen_objects(page, category), f"unseen/{category}"))
        if args.supervised:
            supervised.append(page.evaluated(page.calibrated(category, train, SHIPPED_LABELS, "supervised"), test,
                                             f"supervised/{category}"))
    write(categories, shipped, paper, budget, unseen, supervised, page.commands)


def write(categories, shipped, paper, budget, unseen, supervised, commands) -> None:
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
        *compact_table({f"{n} scans": budget[n] for n in BUDGETS}, keys=(("rotation deg", "rot_err_deg", 2),)),
        "",
        "| labelled scans | " + " | ".join(str(n) for n in BUDGETS) + " |",
        "|---|" + "---|" * len(BUDGETS),
        "| mean IoU % | " + " | ".join(f"{mean(budget[n], 'miou_pct'):.1f}" for n in BUDGETS) + " |",
        "| mean direction deg | " + " | ".join(f"{mean(budget[n], 'dir_err_deg'):.2f}" for n in BUDGETS) + " |",
        "",
        "## Objects no split shows",
        "",
        "300 scans of 30 more objects per category, neither in training nor in the test split.",
        "",
        format_summary(unseen),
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

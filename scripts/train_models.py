"""Rebuild the shipped opalign models, each with the package commands its record names.

    .venv/bin/python scripts/train_models.py [--categories laptop,safe] [--work /tmp/opalign-models]

Per category: `opalign train --category C --iterations 800 --seed 0 --out WORK/C.pt` (skipped
where WORK/C.pt exists), which generates the training scans in memory, trains without reading
any GT, and calibrates on the first 20 of them (the only GT read); then `opalign evaluate` on
the generated test split; then the model goes to opalign/models/opalign/C.pt with its record
C.json beside it. This script only loops: every step is a command a user can run.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent / "opalign"
sys.path.insert(0, str(ROOT))

from opalign import __version__  # noqa: E402
from opalign.categories import CATEGORIES  # noqa: E402

#: Training steps of a shipped model: about 5 minutes of the 2-core machine.
ITERATIONS = 800
TEST_SCANS = 200


def run(args: list) -> None:
    print("$", shlex.join(map(str, args)), flush=True)
    subprocess.run([str(a) for a in args], check=True)


def opalign(*args) -> list:
    """The `opalign` command line of ``args``, as a record writes it and as it runs here."""
    return [BIN, *args]


def test_split(work: Path, category: str) -> tuple[Path, str]:
    """The generated test split's folder (made once) and the command that makes it."""
    folder = work / "test" / category
    args = ["generate", "--category", category, "--num", str(TEST_SCANS), "--seed", "0", "--split", "test",
            "--workers", "2", "--out", folder]
    if not (folder / ".complete").exists():
        run(opalign(*args))
        (folder / ".complete").touch()
    return folder, "opalign " + shlex.join(map(str, args[:-1]))


def build(category: str, work: Path, out: Path) -> dict:
    model = work / f"{category}.pt"
    train = ["train", "--category", category, "--iterations", str(ITERATIONS), "--seed", "0"]
    if not model.exists():
        run(opalign(*train, "--out", model))
    data, generate = test_split(work, category)
    scores = work / "eval" / category
    run(opalign("evaluate", "--model", model, "--data", data, "--out", scores))
    from opalign.methods.opalign import OPAlignMethod

    made = OPAlignMethod.load(str(model)).record
    record = {
        "method": "opalign",
        "category": category,
        "opalign_version": __version__,
        "commands": ["opalign " + shlex.join(train + ["--out", f"{category}.pt"])],
        "labelled_scans": made["calibration"]["labelled_scans"],
        "calibration_stages": made["calibration"]["stages"],
        "frame_agreement": made["frame_agreement"],
        **{key: made[key] for key in ("seed", "data", "iterations", "steps", "wall_time_s", "config")},
        "test_split": {"data": generate, **json.loads((scores / "summary.json").read_text())},
    }
    shutil.copyfile(model, out / f"{category}.pt")
    (out / f"{category}.json").write_text(json.dumps(record, indent=2) + "\n")
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--categories", default=",".join(CATEGORIES))
    parser.add_argument("--work", default="/tmp/opalign-models")
    parser.add_argument("--out", default=str(ROOT / "opalign" / "models" / "opalign"))
    args = parser.parse_args()
    work, out = Path(args.work), Path(args.out)
    work.mkdir(parents=True, exist_ok=True)
    for category in args.categories.split(","):
        t = build(category, work, out)["test_split"]
        print(f"{category}: IoU {t['miou_pct']:.1f} %, rotation {t['rot_err_deg']:.2f} deg, "
              f"direction {t['dir_err_deg']:.2f} deg", flush=True)


if __name__ == "__main__":
    main()

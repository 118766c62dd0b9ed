"""Run a fitted method over a folder of scans with ground truth and score it (SPEC section 4).

A scan that cannot be read or has no ground truth is reported and counted, never fatal.
Outputs: one CSV row per scan and a summary JSON, both written atomically.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from ..data.io import list_scans, read_scan
from ..errors import BadInputError
from ..files import atomic_output
from ..methods.base import Method
from ..pipeline import predict_scan
from .metrics import score_scan, summarise
from .perturb import Perturbation


@dataclass
class Evaluation:
    """What :func:`evaluate_dir` found.

    rows: one dict per scored scan (path, metrics of :func:`score_scan`, predict_ms).
    failures: (path, problem) for every scan that could not be scored.
    summary: :func:`summarise` of the rows, plus method, category, fps and counts.
    """

    rows: list[dict] = field(default_factory=list)
    failures: list[tuple[str, str]] = field(default_factory=list)
    summary: dict = field(default_factory=dict)


def evaluate_dir(
    method: Method,
    data_dir: str,
    wrap: Callable[[Iterable, int], Iterable] | None = None,
    perturbation: Perturbation | None = None,
) -> Evaluation:
    """Predict and score every scan of ``data_dir``; ``wrap(iterable, total)`` adds a progress bar.
    With a ``perturbation``, each scan's points are perturbed (seeded by its place in the sorted
    list) before the method sees them, and the summary says how."""
    paths = list_scans(data_dir)
    if perturbation is not None and perturbation.is_identity:
        perturbation = None
    result = Evaluation()
    predict_s = 0.0
    for index, path in enumerate(wrap(paths, len(paths)) if wrap else paths):
        try:
            scan = read_scan(path)
            if scan.gt is None:
                raise BadInputError("has no ground truth to score against", path)
            if perturbation is not None:
                scan = dataclasses.replace(scan, points=perturbation.apply(scan.points, index))
            start = time.perf_counter()
            pred = predict_scan(method, scan)
            elapsed = time.perf_counter() - start
            scores = score_scan(pred, scan.gt, method.category)
        except BadInputError as err:
            result.failures.append((path, err.problem))
            continue
        predict_s += elapsed
        result.rows.append({"scan": path, "predict_ms": elapsed * 1e3, **scores})
    summary = summarise(result.rows)
    summary.update(
        method=method.name,
        category=method.category,
        num_failed=len(result.failures),
        fps=len(result.rows) / predict_s if predict_s > 0 else None,
    )
    if perturbation is not None:
        summary["perturbation"] = perturbation.to_dict()
    result.summary = summary
    return result


_CSV_COLUMNS = ("scan", "miou", "part_iou", "rot_err_deg", "trans_err_m", "dir_err_deg", "pivot_err_m",
                "permutation", "predict_ms")


def rows_to_csv(rows: list[dict]) -> str:
    """Per-scan CSV text; list-valued metrics are written space-separated, one value per part/joint."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(_CSV_COLUMNS)
    for row in rows:
        writer.writerow(_csv_cell(row[c]) for c in _CSV_COLUMNS)
    return buf.getvalue()


def _csv_cell(value) -> str:
    if isinstance(value, list):
        return " ".join(_csv_cell(v) for v in value)
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def write_evaluation(result: Evaluation, out_dir: str) -> tuple[str, str]:
    """Write ``per_scan.csv`` and ``summary.json`` into ``out_dir`` (created), atomically."""
    os.makedirs(out_dir, exist_ok=True)
    summary = dict(result.summary, failures=[{"scan": p, "error": e} for p, e in result.failures])
    written = []
    for name, text in (("per_scan.csv", rows_to_csv(result.rows)),
                       ("summary.json", json.dumps(summary, indent=2, default=_json_default))):
        target = os.path.join(out_dir, name)
        with atomic_output(target, "w") as fh:
            fh.write(text)
        written.append(target)
    return written[0], written[1]


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _fmt(value, scale=1.0, digits=2) -> str:
    return "-" if value is None else f"{value * scale:.{digits}f}"


def format_summary(summaries: list[dict]) -> str:
    """A markdown table shaped like the paper's Table 2 (errors, FPS) and Table 3 (rates)."""
    head = ("| category | method | scans | IoU % | rotation deg | translation cm | pivot cm "
            "| direction deg | FPS |\n|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for s in summaries:
        lines.append(
            f"| {s['category']} | {s['method']} | {s['num_scans']} | {_fmt(s['miou_pct'], 1, 1)} "
            f"| {_fmt(s['rot_err_deg'])} | {_fmt(s['trans_err_m'], 100)} | {_fmt(s['pivot_err_m'], 100)} "
            f"| {_fmt(s['dir_err_deg'])} | {_fmt(s['fps'], 1, 1)} |"
        )
    lines.append("")
    lines.append("| category | method | part 5deg5cm | part 10deg10cm | part 15deg15cm | joint 5deg5cm "
                 "| joint 10deg10cm | joint 15deg15cm | IoU>=75 | IoU>=50 |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|")
    for s in summaries:
        rates = [s[f"part_rate_{x}"] for x in (5, 10, 15)] + [s[f"joint_rate_{x}"] for x in (5, 10, 15)]
        rates += [s["iou_rate_75"], s["iou_rate_50"]]
        lines.append(f"| {s['category']} | {s['method']} | " + " | ".join(_fmt(r, 100, 1) for r in rates) + " |")
    return "\n".join(lines)

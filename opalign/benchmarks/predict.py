"""Prediction speed and memory of every method, measured in one run.

Throughput is measured with the model loaded (what a robot loop sees): the same 1024-point
clouds of generated test scans go to each method in turn. Peak memory is that of a whole
``opalign predict`` process on the shipped sample scan (the resident set at its peak,
interpreter and libraries included), read from the child's resource usage.

Each method's shipped model of the category is used.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def _clouds(category: str, num: int, num_points: int, seed: int) -> list[np.ndarray]:
    from ..data.generate import generate_scans
    from ..data.io import scan_from_arrays
    from ..data.normalise import sample_indices

    clouds = []
    for record in generate_scans(category, num, seed=seed, split="test"):
        points = scan_from_arrays(record).points
        clouds.append(points[sample_indices(points.shape[0], num_points, seed)])
    return clouds


# Linux carries a process's peak resident set across exec: a child forked from this (large)
# process would report at least our own peak. A bare interpreter in between forks the measured
# command from its own small image and reports that grandchild's peak (KiB) and exit status.
_MEASURE_CHILD = """
import os, sys
pid = os.fork()
if pid == 0:
    os.execv(sys.argv[1], sys.argv[1:])
_, status, usage = os.wait4(pid, 0)
print(usage.ru_maxrss, os.waitstatus_to_exitcode(status))
"""


def _peak_rss_mib(method: str, category: str, model: str) -> float:
    """Peak resident memory (MiB) of one ``opalign predict`` process on the sample scan;
    model: a category name (shipped model) or a checkpoint path."""
    from ..data import sample_scan

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [os.path.join(os.path.dirname(sys.executable), "opalign"), "predict",
               sample_scan("suitcase" if category == "suitcase" else "laptop"), "--model", model,
               "--method", method, "--out", os.path.join(tmp, "p.json")]
        proc = subprocess.run([sys.executable, "-S", "-c", _MEASURE_CHILD, *cmd], capture_output=True, text=True)
        peak_kib, status = (int(v) for v in proc.stdout.split()[-2:])
        if status != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr[-300:]}")
    return peak_kib / 1024.0  # Linux reports KiB


def run_predict_bench(category: str = "suitcase", num_scans: int = 10, num_points: int = 1024,
                      repeats: int = 3, seed: int = 0) -> list[dict]:
    """One row per method with a shipped ``category`` model: median latency (ms), throughput
    (predictions per second, sequential, model loaded), peak process memory (MiB)."""
    from ..methods.registry import shipped_models

    clouds = _clouds(category, num_scans, num_points, seed)
    return [_measure(method, category, "shipped", clouds, category, repeats)
            for method, model_category, _ in shipped_models() if model_category == category]


def _measure(method: str, model: str, kind: str, clouds: list[np.ndarray], category: str, repeats: int) -> dict:
    """The bench row of one method's model (a category name or a checkpoint path)."""
    from ..methods.registry import load_model

    estimator = load_model(method, model)
    estimator.predict(clouds[0])  # warm-up: compiled kernels, caches
    latencies = []
    start = time.perf_counter()
    for _ in range(repeats):
        for cloud in clouds:
            t0 = time.perf_counter()
            estimator.predict(cloud)
            latencies.append(time.perf_counter() - t0)
    wall = time.perf_counter() - start
    return {
        "method": method,
        "model": kind,
        "category": category,
        "num_points": int(clouds[0].shape[0]),
        "predictions": len(latencies),
        "median_ms": 1e3 * float(np.median(latencies)),
        "per_second": len(latencies) / wall,
        "peak_rss_mib": _peak_rss_mib(method, category, model),
    }


def format_predict_table(rows: list[dict]) -> str:
    """Markdown: one line per method, and each method's speed as a ratio against the slowest."""
    slowest = min(r["per_second"] for r in rows) if rows else 1.0
    lines = ["| method | model | category | points | median latency ms | predictions/s | x slowest "
             "| peak memory MiB |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['method']} | {r['model']} | {r['category']} | {r['num_points']} | {r['median_ms']:.1f} "
                     f"| {r['per_second']:.1f} | {r['per_second'] / slowest:.1f} | {r['peak_rss_mib']:.0f} |")
    return "\n".join(lines)

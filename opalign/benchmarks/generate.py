"""Throughput of the synthetic scan generator (``opalign generate``), files included.

Target (issue 3): at least 10 scans per second with 2 worker processes on 2 cores.
"""

from __future__ import annotations

import resource
import tempfile
import time
from pathlib import Path


def _cpu_seconds() -> float:
    """CPU time (user + system) of this process and of its finished child processes."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def run_generate_bench(category: str = "laptop", num: int = 40, workers: int = 2, seed: int = 0,
                       split: str = "train") -> dict:
    """Generate ``num`` scans of ``split`` into a temporary folder and time it.

    Returns a dict: category, split, num, workers; seconds (wall clock, worker start-up included);
    scans_per_second (num / seconds); steady_scans_per_second (after the first file is written,
    so without process start-up and first imports); cpu_seconds_per_scan (CPU time of this
    process and its workers, start-up included: unlike wall time it does not grow when other
    programs share the cores); mb_per_scan (file size).
    """
    from opalign.data.generate import generate_dataset

    stamps = []
    with tempfile.TemporaryDirectory(prefix="opalign-bench-generate-") as tmp:
        cpu0 = _cpu_seconds()
        start = time.perf_counter()
        paths = generate_dataset(category, num, tmp, seed=seed, split=split, workers=workers,
                                 on_progress=lambda _: stamps.append(time.perf_counter()))
        seconds = time.perf_counter() - start
        cpu = _cpu_seconds() - cpu0
        size = sum(Path(p).stat().st_size for p in paths) / max(len(paths), 1)
    steady = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 and stamps[-1] > stamps[0] else float("nan")
    return {
        "category": category,
        "split": split,
        "num": num,
        "workers": workers,
        "seconds": seconds,
        "scans_per_second": num / seconds,
        "steady_scans_per_second": steady,
        "cpu_seconds_per_scan": cpu / num,
        "mb_per_scan": size / 1e6,
    }

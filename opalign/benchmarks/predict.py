"""Prediction speed and memory of every method, measured in one run.

Throughput is measured with the model loaded (what a robot loop sees), file reading excluded:
the same clouds of generated test scans go to each method in turn, first 1024-point samples of
them, then the full scans (every object point, tens of thousands). They go in one process (the
latency of one prediction after another) and, by default, in 2 processes at once, one per core
of the design's budget (what a machine predicting for two cameras, or a folder of scans split
in two, gets from them), each process with its share of the cores' threads. Peak memory is
that of a whole ``opalign predict`` process on the shipped sample scan (the resident set at its
peak, interpreter and libraries included), read from the child's resource usage.

Each method's shipped model of the category is used.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import subprocess
import sys
import tempfile
import time
from typing import Sequence

import numpy as np


#: Seconds a bench worker process may take to load its model and predict before it counts as hung.
_WORKER_TIMEOUT_S = 600


def _clouds(category: str, num: int, num_points: int | None, seed: int) -> list[np.ndarray]:
    """The object points of ``num`` generated test scans: all of them (``num_points`` None), or
    a seeded sample of ``num_points``."""
    from ..data.generate import generate_scans
    from ..data.io import scan_from_arrays
    from ..data.normalise import sample_indices

    clouds = []
    for record in generate_scans(category, num, seed=seed, split="test"):
        points = scan_from_arrays(record).points
        clouds.append(points if num_points is None else points[sample_indices(points.shape[0], num_points, seed)])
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


def run_predict_bench(category: str = "suitcase", num_scans: int = 10, sizes: Sequence[int | None] = (1024, None),
                      repeats: int = 3, seed: int = 0, processes: Sequence[int] = (1, 2)) -> list[dict]:
    """One row per cloud size of ``sizes`` (a sample of that many points, or None: the whole
    scan, file reading excluded), method with a shipped ``category`` model, and number of
    ``processes`` predicting at once, each with its own loaded model and every cloud ``repeats``
    times: median latency (ms), throughput (predictions per second of them all), the clouds'
    median point count, peak memory of one predict process (MiB)."""
    from ..methods.registry import shipped_models

    methods = [method for method, model_category, _ in shipped_models() if model_category == category]
    peaks = {method: _peak_rss_mib(method, category, category) for method in methods}
    # opalign also as its fastest consensus rule, one sample (its model's own reads three).
    rows = []
    for size in sizes:
        clouds = _clouds(category, num_scans, size, seed)
        points = int(np.median([len(cloud) for cloud in clouds]))
        # A sample is read once whatever the rule: the variant differs on full scans only.
        variants = [(method, None) for method in methods] + [("opalign", "one")] * ("opalign" in methods and not size)
        rows += [{"method": method + (f" --consensus {consensus}" if consensus else ""), "model": "shipped",
                  "category": category, "num_points": points, "cloud": "sample" if size else "full scan",
                  "processes": n, **_throughput(method, category, clouds, repeats, n, consensus),
                  "peak_rss_mib": peaks[method]}
                 for method, consensus in variants for n in processes]
    return rows


def _timed_predictions(method: str, model: str, clouds: list[np.ndarray], repeats: int,
                       barrier=None, consensus: str | None = None) -> tuple[float, float, list[float]]:
    """(start, end: :func:`time.monotonic`, each prediction's latency, s) of predicting every
    cloud ``repeats`` times with the model loaded and warmed up (compiled kernels, caches);
    ``barrier``: waited on once warm, so that processes measured together start together;
    ``consensus``: the opalign method's consensus rule, where not its model's own."""
    from ..methods.registry import load_model

    estimator = load_model(method, model)
    if consensus:
        estimator.consensus = consensus
    estimator.predict(clouds[0])
    if barrier is not None:
        barrier.wait()
    latencies = []
    start = time.monotonic()
    for _ in range(repeats):
        for cloud in clouds:
            t0 = time.monotonic()
            estimator.predict(cloud)
            latencies.append(time.monotonic() - t0)
    return start, time.monotonic(), latencies


def _worker(method: str, model: str, clouds: list[np.ndarray], repeats: int, barrier, results,
            consensus: str | None, threads: int) -> None:
    try:
        from ..runtime import quiet_runtime

        quiet_runtime()  # a spawned interpreter starts with none of the command line's settings
        # Each process its share of the cores: as many threads as cores in each would
        # oversubscribe them.
        import numba
        import torch

        torch.set_num_threads(threads)
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        results.put(_timed_predictions(method, model, clouds, repeats, barrier, consensus))
    except BaseException as error:  # the parent raises it: a worker has no one to tell
        barrier.abort()
        results.put(f"{type(error).__name__}: {error}")


def _throughput(method: str, model: str, clouds: list[np.ndarray], repeats: int, processes: int,
                consensus: str | None = None) -> dict:
    """{"predictions", "median_ms", "per_second"} of ``processes`` processes (spawned, each with
    its own model; 1: this process) predicting at once (:func:`_timed_predictions`); the time
    runs from the first one's start to the last one's end."""
    if processes == 1:
        timed = [_timed_predictions(method, model, clouds, repeats, None, consensus)]
    else:
        # Spawned, not forked: a forked torch or OpenMP runtime may hang in the child.
        ctx = multiprocessing.get_context("spawn")
        barrier, results = ctx.Barrier(processes), ctx.Queue()
        workers = [ctx.Process(target=_worker, args=(method, model, clouds, repeats, barrier, results, consensus,
                                                   max(1, len(os.sched_getaffinity(0)) // processes)))
                   for _ in range(processes)]
        for worker in workers:
            worker.start()
        try:
            timed = [results.get(timeout=_WORKER_TIMEOUT_S) for _ in workers]
        except queue.Empty:
            for worker in workers:
                worker.kill()
            raise RuntimeError(f"{method} bench worker gave no result in {_WORKER_TIMEOUT_S} s") from None
        for worker in workers:
            worker.join()
        failed = [t for t in timed if isinstance(t, str)]
        if failed:
            raise RuntimeError(f"{method} bench worker failed: {failed[0]}")
    latencies = [lat for *_, lats in timed for lat in lats]
    wall = max(end for _, end, _ in timed) - min(start for start, _, _ in timed)
    return {"predictions": len(latencies), "median_ms": 1e3 * float(np.median(latencies)),
            "per_second": len(latencies) / wall}


def format_predict_table(rows: list[dict]) -> str:
    """Markdown: one line per cloud, method and number of processes, each method's throughput as
    a ratio against the slowest on the same clouds at as many processes."""
    slowest = {}
    for r in rows:
        key = (r["cloud"], r["processes"])
        slowest[key] = min(slowest.get(key, np.inf), r["per_second"])
    lines = ["| cloud | points (median) | method | category | processes | median latency ms | predictions/s "
             "| x slowest | peak memory MiB |", "|---|---:|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['cloud']} | {r['num_points']} | {r['method']} | {r['category']} | {r['processes']} "
                     f"| {r['median_ms']:.1f} | {r['per_second']:.1f} "
                     f"| {r['per_second'] / slowest[(r['cloud'], r['processes'])]:.1f} | {r['peak_rss_mib']:.0f} |")
    return "\n".join(lines)

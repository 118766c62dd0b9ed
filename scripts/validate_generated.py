"""Generate N scans per category and validate each one's ground truth independently.

    .venv/bin/python scripts/validate_generated.py [--num 200] [--workers 2] [--seed 0] [CATEGORY...]

Scans are made in memory (train split, one instance per 10 scans, plus a tenth of them from the
test split's instances and a tenth from the test-families split's) and checked with
``opalign.data.generate.validate``. Prints one line per category and exits 1 if any scan fails.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from opalign.categories import CATEGORIES  # noqa: E402


def _check(args):
    category, split, index, seed, instances = args
    from opalign.data.generate import generate_scan, validate

    rec = generate_scan(category, index, instances=instances, seed=seed, split=split, nthreads=1)
    rep = validate(rec)
    return (category, split, index, rep.ok, rep.problems, rep.median_distance / rep.tolerance,
            rep.visible.min(), rep.joint_errors.max(axis=0))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("categories", nargs="*", default=sorted(CATEGORIES))
    parser.add_argument("--num", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    failures = 0
    import multiprocessing as mp

    with ProcessPoolExecutor(args.workers, mp_context=mp.get_context("spawn")) as pool:
        for category in args.categories:
            n_test = args.num // 10
            jobs = [(category, "train", i, args.seed, max(1, args.num // 10)) for i in range(args.num - 2 * n_test)]
            jobs += [(category, split, i, args.seed, max(1, n_test // 10)) for split in ("test", "test-families")
                     for i in range(n_test)]
            start = time.perf_counter()
            results = list(pool.map(_check, jobs, chunksize=4))
            bad = [r for r in results if not r[3]]
            failures += len(bad)
            ratio = np.concatenate([r[5] for r in results])
            vis = np.array([r[6] for r in results])
            kin = np.array([r[7] for r in results]).max(axis=0)
            print(f"{category:10s} {len(results)} scans, {len(results) - len(bad)} valid; "
                  f"median-distance / tolerance: median {np.median(ratio):.2f} max {ratio.max():.2f}; "
                  f"fewest points of a part: min {vis.min()} median {int(np.median(vis))}; "
                  f"kinematic error max {np.degrees(kin[0]):.1e} deg / {kin[1] * 1e3:.1e} mm; "
                  f"{time.perf_counter() - start:.0f} s", flush=True)
            for r in bad[:5]:
                print(f"    {r[1]} scan {r[2]}: {'; '.join(r[4])}", flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

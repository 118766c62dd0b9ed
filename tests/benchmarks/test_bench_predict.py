"""The predict benchmark measures icp and opalign in one run and reports a well-formed table
(speed itself is not tested)."""

import math

import numpy as np
import pytest

from opalign.benchmarks.predict import format_predict_table, run_predict_bench


def test_predict_bench_measures_both_methods_in_one_run():
    # 1.5 GiB resident here: a child forked from this process would inherit it as its peak on
    # Linux, so the measured peaks below (a predict process holds about 400 MiB) show they are
    # the predict process's own.
    ballast = np.ones(3 << 26)
    rows = run_predict_bench(num_scans=2, repeats=1)
    del ballast
    # The fastest consensus rule only on full scans: a sample is read once whatever the rule.
    assert [(r["cloud"], r["method"], r["processes"]) for r in rows] == [
        (c, m, n) for c, methods in (("sample", ("icp", "opalign")), ("full scan", ("icp", "opalign", "opalign --consensus one")))
        for m in methods for n in (1, 2)]
    for r in rows:
        assert r["model"] == "shipped" and r["category"] == "suitcase"
        # A generated suitcase scan holds tens of thousands of object points.
        assert r["num_points"] == 1024 if r["cloud"] == "sample" else r["num_points"] > 20_000
        # Each process predicts both clouds once.
        assert r["predictions"] == 2 * r["processes"]
        for key in ("median_ms", "per_second", "peak_rss_mib"):
            assert math.isfinite(r[key]) and r[key] > 0, key
        # A whole predict process holds at least the interpreter, numpy and torch, and less
        # than the ballast.
        assert 50 < r["peak_rss_mib"] < 1400
    table = format_predict_table(rows).splitlines()
    assert table[0].split("|")[1:-1] == [
        " cloud ", " points (median) ", " method ", " category ", " processes ", " median latency ms ",
        " predictions/s ", " x slowest ", " peak memory MiB "]
    assert len(table) == 2 + len(rows)
    for cloud, n in [(c, n) for c in ("sample", "full scan") for n in (1, 2)]:
        # The ratio is against the slowest method on the same clouds at as many processes.
        at_n = [r for r in rows if r["processes"] == n and r["cloud"] == cloud]
        slowest = min(at_n, key=lambda r: r["per_second"])
        assert table[2 + rows.index(slowest)].split("|")[8].strip() == "1.0"
        other = max(at_n, key=lambda r: r["per_second"])
        ratio = float(table[2 + rows.index(other)].split("|")[8])
        assert ratio == pytest.approx(other["per_second"] / slowest["per_second"], abs=0.05)


def test_a_worker_that_fails_is_reported_not_waited_for():
    from opalign.benchmarks.predict import _throughput

    with pytest.raises(RuntimeError, match="bench worker failed: .*no-such-category"):
        _throughput("opalign", "no-such-category", [np.zeros((16, 3))], 1, 2)

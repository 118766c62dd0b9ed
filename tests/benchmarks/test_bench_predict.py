"""The predict benchmark measures icp and opalign in one run and reports a well-formed table
(speed itself is not tested)."""

import math

import numpy as np

from opalign.benchmarks.predict import format_predict_table, run_predict_bench


def test_predict_bench_measures_both_methods_in_one_run():
    # 1.5 GiB resident here: a child forked from this process would inherit it as its peak on
    # Linux, so the measured peaks below (a predict process holds about 400 MiB) show they are
    # the predict process's own.
    ballast = np.ones(3 << 26)
    rows = run_predict_bench(num_scans=2, repeats=1)
    del ballast
    by_method = {r["method"]: r for r in rows}
    assert set(by_method) == {"icp", "opalign"}
    assert by_method["icp"]["model"] == by_method["opalign"]["model"] == "shipped"
    for r in rows:
        assert r["predictions"] == 2 and r["num_points"] == 1024 and r["category"] == "suitcase"
        for key in ("median_ms", "per_second", "peak_rss_mib"):
            assert math.isfinite(r[key]) and r[key] > 0, key
        # A whole predict process holds at least the interpreter, numpy and torch, and less
        # than the ballast.
        assert 50 < r["peak_rss_mib"] < 1400
    table = format_predict_table(rows).splitlines()
    assert table[0].split("|")[1:-1] == [
        " method ", " model ", " category ", " points ", " median latency ms ", " predictions/s ",
        " x slowest ", " peak memory MiB "]
    assert len(table) == 2 + len(rows)
    slowest = min(rows, key=lambda r: r["per_second"])
    assert table[2 + rows.index(slowest)].split("|")[7].strip() == "1.0"

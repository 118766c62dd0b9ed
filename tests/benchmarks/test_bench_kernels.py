"""The kernel benchmark runs and reports a well-formed table (speed itself is not tested)."""

import math

from opalign.benchmarks.kernels import format_kernel_table, run_kernel_bench


def test_kernel_bench_rows_and_table():
    rows = run_kernel_bench(repeats=2)
    kernels = {r["kernel"] for r in rows}
    assert any(k.startswith("nearest neighbour 1024 x 1024") for k in kernels)
    assert any(k.startswith("anchor selection 60 x 1024 x 1024") for k in kernels)
    assert any(k.startswith("knn k=64") for k in kernels)
    assert any(k.startswith("articulation costs 32 states") for k in kernels)
    assert any(k.startswith("pair costs 32 x 32 states") for k in kernels)
    peers = {r["peer"] for r in rows}
    for peer in ("open3d", "cKDTree, 60 queries", "torch.cdist batched", "query(k=65)", "torch.cdist + min",
                 "numpy broadcast"):
        assert any(peer in p for p in peers), peer
    for r in rows:
        assert set(r) == {"kernel", "opalign_ms", "peer", "peer_ms", "ratio"}
        assert all(math.isfinite(r[k]) and r[k] > 0 for k in ("opalign_ms", "peer_ms", "ratio"))
        assert math.isclose(r["ratio"], r["peer_ms"] / r["opalign_ms"])
    table = format_kernel_table(rows).splitlines()
    assert table[0].split("|")[1:-1] == [
        " kernel ", " opalign median ms ", " peer ", " peer median ms ", " ratio peer/opalign "
    ]
    assert len(table) == 2 + len(rows)
    assert all(line.count("|") == 6 for line in table)

"""Bad input through the command line: one stderr line naming the file and the problem, exit 2,
no traceback, no partial output, and the other scans of a multi-scan call still processed."""

import json
import zipfile

import numpy as np
import pytest


def good_cloud(n=400, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)) * [0.2, 0.1, 0.15] + [0, 0, 1.0]


def write(tmp_path, name, content):
    path = tmp_path / name
    if isinstance(content, np.ndarray):
        np.save(path, content)
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


def truncated_npz(tmp_path):
    path = tmp_path / "trunc.npz"
    np.savez(path, pc=good_cloud(1000))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def no_pc_npz(tmp_path):
    path = tmp_path / "nopc.npz"
    np.savez(path, color=np.zeros((10, 3)))
    return path


def no_object_npz(tmp_path):
    path = tmp_path / "noobj.npz"
    np.savez(path, pc=good_cloud(100), detection=np.zeros(100, np.uint8))
    return path


BAD = {
    "empty file": (lambda t: write(t, "empty.ply", ""), "empty"),
    "not a point cloud": (lambda t: write(t, "junk.ply", "hello, I am not a ply\n" * 20), "junk.ply"),
    "header without points": (
        lambda t: write(t, "hdr.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                        "property float y\nproperty float z\nend_header\n"), "hdr.ply"),
    "NaN coordinates": (lambda t: write(t, "nan.npy", np.where(np.arange(400)[:, None] < 3, np.nan,
                                                                 good_cloud())), "NaN"),
    "infinite coordinates": (lambda t: write(t, "inf.npy", np.where(np.arange(400)[:, None] < 1, np.inf,
                                                                      good_cloud())), "infinite"),
    "wrong shape": (lambda t: write(t, "shape.npy", np.zeros((50, 4))), "shape"),
    "wrong dtype": (lambda t: write(t, "dtype.npy", np.array([["a", "b", "c"]] * 50)), "dtype"),
    "all duplicate": (lambda t: write(t, "dup.npy", np.ones((400, 3))), "same point"),
    "collinear": (lambda t: write(t, "line.npy", np.outer(np.linspace(0, 1, 400), [1.0, 2.0, 3.0])), "one line"),
    "too few points": (lambda t: write(t, "few.npy", good_cloud(10)), "too few points"),
    "truncated archive": (truncated_npz, "trunc.npz"),
    "missing key": (no_pc_npz, "'pc'"),
    "no object points": (no_object_npz, "no object points"),
    "unsupported extension": (lambda t: write(t, "scan.obj", "v 0 0 0\n"), "unsupported"),
    "directory": (lambda t: (t / "adir").mkdir() or (t / "adir"), "directory"),
    "missing path": (lambda t: t / "missing.ply", "no such file"),
}


def one_line(proc):
    lines = [l for l in proc.stderr.splitlines() if l.strip() and not l.startswith("warning:")]
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    assert len(lines) == 1, proc.stderr
    return lines[0]


@pytest.mark.parametrize("kind", list(BAD))
def test_bad_scan_gives_one_line_and_exit_2(cli, tmp_path, icp_laptop, kind):
    make, phrase = BAD[kind]
    path = make(tmp_path)
    out = tmp_path / "out.json"
    line = one_line(cli("predict", path, "--model", icp_laptop, "--method", "icp", "--out", out))
    assert path.name in line and phrase in line, line
    # The only scan failed: the output holds its error entry, written whole.
    assert json.loads(out.read_text())["scan"] == str(path)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_other_scans_still_processed(cli, tmp_path, icp_laptop, laptop_test_dir):
    good = sorted(laptop_test_dir.rglob("*.npz"))[0]
    bad = write(tmp_path, "dup.npy", np.ones((400, 3)))
    out = tmp_path / "res.jsonl"
    proc = cli("predict", bad, good, "--model", icp_laptop, "--method", "icp", "--out", out)
    assert "dup.npy" in one_line(proc)
    rows = [json.loads(l) for l in out.read_text().splitlines()]
    assert [r["scan"] for r in rows] == [str(bad), str(good)]
    assert "error" in rows[0] and len(rows[1]["segmentation"]) == rows[1]["num_input_points"]


def test_million_point_cloud_works(cli, tmp_path, icp_laptop, laptop_test):
    """A dense cloud is subsampled for the method, and every input point still gets a label."""
    base = laptop_test[0].points
    rng = np.random.default_rng(0)
    dense = base[rng.integers(0, base.shape[0], 1_200_000)] + rng.normal(scale=1e-3, size=(1_200_000, 3))
    path = write(tmp_path, "dense.npy", dense.astype(np.float32))
    out = tmp_path / "dense.json"
    proc = cli("predict", path, "--model", icp_laptop, "--method", "icp", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(out.read_text())["segmentation"]) == 1_200_000


def test_corrupted_checkpoint(cli, tmp_path, laptop_test_dir):
    scan = sorted(laptop_test_dir.rglob("*.npz"))[0]
    ckpt = write(tmp_path, "broken.npz", b"PK\x03\x04 definitely not a model")
    line = one_line(cli("predict", scan, "--model", ckpt, "--method", "icp"))
    assert "broken.npz" in line and "not a readable icp model" in line


def test_checkpoint_of_wrong_kind(cli, tmp_path, laptop_test_dir):
    scan = sorted(laptop_test_dir.rglob("*.npz"))[0]
    line = one_line(cli("predict", scan, "--model", scan, "--method", "icp"))
    assert scan.name in line and "icp model" in line


def test_unknown_model_name(cli, laptop_test_dir):
    scan = sorted(laptop_test_dir.rglob("*.npz"))[0]
    line = one_line(cli("predict", scan, "--model", "toaster", "--method", "icp"))
    assert "toaster" in line


def test_failed_write_leaves_no_partial_file(cli, tmp_path, icp_laptop, laptop_test_dir):
    scan = sorted(laptop_test_dir.rglob("*.npz"))[0]
    out = tmp_path / "no_such_dir" / "out.json"
    line = one_line(cli("predict", scan, "--model", icp_laptop, "--method", "icp", "--out", out))
    assert "no_such_dir" in line and not out.exists()


@pytest.mark.parametrize("config, problem", [
    ("{not json", "neither a file nor a JSON object"),
    ("[1, 2]", "expected a JSON object"),
    ('{"seed": 3}', "give seed with --seed"),
    ('{"loss": {"w_regX": 1}}', "w_regX"),
    ('{"net": {"widths": 3}}', "widths"),
    ('{"batch_size": 0}', "batch_size"),
])
def test_bad_training_config_fails_before_any_work(cli, tmp_path, config, problem):
    out = tmp_path / "m.pt"
    run = cli("train", "--category", "laptop", "--config", config, "--out", out, cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and problem in lines[0], run.stderr
    assert list(tmp_path.iterdir()) == []


def test_bad_training_config_file_is_named(cli, tmp_path):
    config = write(tmp_path, "train.json", '{"loss": ')
    run = cli("train", "--category", "laptop", "--config", config, "--out", tmp_path / "m.pt")
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip().startswith(f"error: {config}: --config: not valid JSON"), run.stderr

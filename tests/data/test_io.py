"""Scan I/O (SPEC section 2): every supported format read against an obvious reference, the
restricted unpickler, bounded memory on big clouds, and one test per kind of bad input."""

from __future__ import annotations

import builtins
import io
import os
import pickle
import re
import struct
import subprocess
import tracemalloc
import warnings
import zipfile

import numpy as np
import open3d as o3d
import pytest

from opalign.data import _checks
from opalign.data import io as scan_io
from opalign.data.io import (
    MAX_POINTS,
    SUPPORTED_EXTENSIONS,
    read_scan,
    validate_points,
    write_scan_npz,
)
from opalign.errors import BadInputError

GARBAGE = b"hello world\nthis is not a point cloud\n"


def _npy_file_bytes(array) -> bytes:
    """What np.save writes for ``array`` (object arrays pickled, as numpy does)."""
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=True)
    return buffer.getvalue()


def assert_bad(path, *phrases, **kwargs) -> str:
    """read_scan(path) raises one line "<path>: <problem>" holding every phrase."""
    with pytest.raises(BadInputError) as info:
        read_scan(path, **kwargs)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert "\n" not in message
    for phrase in phrases:
        assert phrase in message, message
    return message


def expected_scan(fields: dict) -> dict:
    """What read_scan must return for ``fields``, computed pixel by pixel."""
    pixels = [
        i
        for i, xyz in enumerate(fields["pc"])
        if any(v != 0 for v in xyz) and ("detection" not in fields or fields["detection"][i] != 0)
    ]
    num_parts = len(fields["part"])
    part = np.asarray(fields["part"], dtype=np.float64)
    joint = np.asarray(fields["joint"], dtype=np.float64)
    return {
        "pixels": np.array(pixels),
        "points": np.array([fields["pc"][i] for i in pixels], dtype=np.float64),
        "colors": np.array([fields["color"][i] for i in pixels]) / 255.0,
        "labels": np.array([fields["segmentation"][i] - 1 for i in pixels]),
        "R": part[:, :9].reshape(num_parts, 3, 3),
        "t": part[:, 9:12],
        "scale": part[:, 12:15],
        "pivot": joint[:, :3],
        "direction": joint[:, 3:] / np.linalg.norm(joint[:, 3:], axis=1, keepdims=True),
    }


def assert_scan_matches(scan, fields: dict) -> None:
    want = expected_scan(fields)
    np.testing.assert_array_equal(scan.pixels, want["pixels"])
    assert scan.pixels.dtype == np.int64
    np.testing.assert_array_equal(scan.points, want["points"])
    assert scan.points.dtype == np.float64 and scan.points.flags.c_contiguous
    np.testing.assert_allclose(scan.colors, want["colors"])
    assert scan.hw == tuple(fields["hw"])
    assert scan.category == str(fields["category"])
    gt = scan.gt
    np.testing.assert_array_equal(gt.labels, want["labels"])
    assert gt.labels.dtype == np.int64 and gt.labels.min() >= -1
    np.testing.assert_allclose(gt.part_rotations, want["R"])
    np.testing.assert_allclose(gt.part_translations, want["t"])
    np.testing.assert_allclose(gt.part_scales, want["scale"])
    np.testing.assert_allclose(gt.joint_pivots, want["pivot"])
    np.testing.assert_allclose(gt.joint_directions, want["direction"], rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(gt.joint_directions, axis=1), 1.0)
    np.testing.assert_allclose(gt.joint_states, fields["joint_state"])
    assert gt.joint_types == tuple(fields["joint_type"])
    assert scan.extras == {"num_object_points": len(want["pixels"]), "mask": "detection" in fields}


# ----------------------------------------------------------------------------- reading


def test_public_api():
    assert sorted(scan_io.__all__) == sorted(
        ["MAX_POINTS", "SUPPORTED_EXTENSIONS", "read_scan", "scan_from_arrays", "validate_points",
         "write_scan_npz"]
    )
    assert SUPPORTED_EXTENSIONS == (".ply", ".pcd", ".xyz", ".xyzn", ".pts", ".npy", ".npz")


@pytest.mark.parametrize("pickled", [False, True], ids=["plain", "pickled"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_npz_layout_read_pixel_by_pixel(tmp_path, scan_fields, reference_npz, pickled, seed):
    fields = scan_fields(seed)
    path = tmp_path / "scan.npz"
    reference_npz(path, fields, pickled)
    scan = read_scan(path)
    assert scan.path == str(path)
    assert_scan_matches(scan, fields)


def test_npz_outliers_among_object_points_get_label_minus_one(tmp_path, scan_fields, reference_npz):
    fields = scan_fields()
    reference_npz(tmp_path / "s.npz", fields)
    scan = read_scan(tmp_path / "s.npz")
    outliers = fields["segmentation"][scan.pixels] == 0
    assert outliers.any() and (~outliers).any()
    np.testing.assert_array_equal(scan.gt.labels[outliers], -1)


def test_npz_without_detection_takes_every_valid_pixel(tmp_path, scan_fields, reference_npz):
    fields = scan_fields()
    del fields["detection"]
    reference_npz(tmp_path / "s.npz", fields)
    scan = read_scan(tmp_path / "s.npz")
    np.testing.assert_array_equal(scan.pixels, np.flatnonzero(np.any(fields["pc"] != 0, axis=1)))


def test_npz_with_only_pc(tmp_path, scan_fields, reference_npz):
    fields = scan_fields()
    reference_npz(tmp_path / "s.npz", {"pc": fields["pc"]})
    scan = read_scan(tmp_path / "s.npz")
    assert scan.gt is None and scan.colors is None and scan.hw is None and scan.category is None
    assert scan.num_points == np.count_nonzero(np.any(fields["pc"] != 0, axis=1))


@pytest.mark.parametrize("pickled", [False, True], ids=["plain", "pickled"])
def test_npz_instance_id_is_kept_and_a_bad_one_refused(tmp_path, scan_fields, reference_npz, pickled):
    fields = scan_fields()
    reference_npz(tmp_path / "s.npz", {**fields, "instance": np.array(1000007, np.int64)}, pickled)
    assert read_scan(tmp_path / "s.npz").extras["instance"] == 1000007
    reference_npz(tmp_path / "none.npz", fields, pickled)
    assert "instance" not in read_scan(tmp_path / "none.npz").extras
    reference_npz(tmp_path / "bad.npz", {**fields, "instance": np.array([1.5, 2.0])}, pickled)
    with pytest.raises(BadInputError, match="instance"):
        read_scan(tmp_path / "bad.npz")


def test_npz_float_colors_in_unit_range_are_kept(tmp_path, scan_fields, reference_npz):
    fields = scan_fields()
    fields["color"] = np.random.default_rng(0).random(fields["pc"].shape).astype(np.float32)
    reference_npz(tmp_path / "s.npz", fields)
    scan = read_scan(tmp_path / "s.npz")
    np.testing.assert_allclose(scan.colors, fields["color"][scan.pixels])


def test_npz_compressed_archive(tmp_path, scan_fields):
    fields = scan_fields()
    np.savez_compressed(tmp_path / "s.npz", **fields)
    assert_scan_matches(read_scan(tmp_path / "s.npz"), fields)


@pytest.mark.parametrize("core", ["core", "_core"], ids=["numpy1", "numpy2"])
def test_pickles_naming_numpy_1_or_2_modules_both_load(
    tmp_path, scan_fields, object_pickle, pickled_npz, core
):
    fields = scan_fields()
    fields["joint_state"] = [np.float64(0.7)]  # a numpy scalar: pickled through `scalar`
    # Protocol 3 (numpy 1.x's np.save) writes module names as text lines: rename them freely.
    payload, count = re.subn(
        rb"cnumpy\.(_core|core)\.multiarray\n",
        f"cnumpy.{core}.multiarray\n".encode(),
        object_pickle(fields, protocol=3),
    )
    assert count >= 2  # _reconstruct and scalar
    assert payload.count(f"numpy.{core}.multiarray".encode()) == count
    pickled_npz(tmp_path / "s.npz", payload)
    assert_scan_matches(read_scan(tmp_path / "s.npz"), fields)


def test_pickled_dict_may_hold_lists_and_python_strings(tmp_path, scan_fields, reference_npz):
    fields = scan_fields()
    fields["category"] = "Laptop"
    fields["joint_type"] = ["revolute"]
    fields["hw"] = [int(v) for v in fields["hw"]]
    reference_npz(tmp_path / "s.npz", fields, pickled=True)
    scan = read_scan(tmp_path / "s.npz")
    assert scan.category == "laptop" and scan.gt.joint_types == ("revolute",)


def test_open3d_formats_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    points = rng.normal(size=(200, 3))
    colors = rng.integers(0, 256, size=(200, 3)) / 255.0
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.colors = o3d.utility.Vector3dVector(colors)
    cloud.normals = o3d.utility.Vector3dVector(rng.normal(size=(200, 3)))
    has_colors = {".ply": True, ".pcd": True, ".xyz": False, ".xyzn": False, ".pts": True}
    for extension in has_colors:
        path = tmp_path / f"cloud{extension}"
        assert o3d.io.write_point_cloud(str(path), cloud)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # .pts: Open3D notes it skips the intensity column
            scan = read_scan(path)
        np.testing.assert_allclose(scan.points, points, atol=1e-6, err_msg=extension)
        assert scan.pixels is None and scan.gt is None
        assert scan.extras == {"num_object_points": 200}
        if has_colors[extension]:
            np.testing.assert_allclose(scan.colors, colors, atol=1e-6, err_msg=extension)
        else:
            assert scan.colors is None


def test_extension_is_case_insensitive(tmp_path):
    points = np.random.default_rng(0).normal(size=(50, 3))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    o3d.io.write_point_cloud(str(tmp_path / "A.PLY"), cloud)
    np.testing.assert_allclose(read_scan(tmp_path / "A.PLY").points, points)


@pytest.mark.parametrize(
    "rgb, expected",
    [
        (np.array([[0.0, 0.5, 1.0]]), np.array([[0.0, 0.5, 1.0]])),
        (np.array([[0.0, 127.5, 255.0]]), np.array([[0.0, 0.5, 1.0]])),
    ],
    ids=["unit", "0-255"],
)
def test_npy_xyz_rgb(tmp_path, rgb, expected):
    xyz = np.random.default_rng(0).normal(size=(30, 3))
    np.save(tmp_path / "c.npy", np.concatenate([xyz, np.repeat(rgb, 30, axis=0)], axis=1))
    scan = read_scan(tmp_path / "c.npy")
    np.testing.assert_array_equal(scan.points, xyz)
    np.testing.assert_allclose(scan.colors, np.repeat(expected, 30, axis=0))


def test_npy_integer_and_float32_arrays(tmp_path):
    rng = np.random.default_rng(0)
    for high in (256, 2):  # integer colours are 0..255 even when none exceeds 1
        as_uint8 = rng.integers(0, high, size=(40, 6), dtype=np.uint8)
        np.save(tmp_path / "u8.npy", as_uint8)
        scan = read_scan(tmp_path / "u8.npy")
        np.testing.assert_array_equal(scan.points, as_uint8[:, :3].astype(np.float64))
        np.testing.assert_allclose(scan.colors, as_uint8[:, 3:] / 255.0)
        with pytest.warns(UserWarning, match="max_points"):
            kept = read_scan(tmp_path / "u8.npy", max_points=10)
        np.testing.assert_allclose(kept.colors, scan.colors[kept.extras["kept_indices"]])
    as_float32 = rng.normal(size=(40, 3)).astype(np.float32)
    np.save(tmp_path / "f32.npy", np.asfortranarray(as_float32))
    np.testing.assert_array_equal(read_scan(tmp_path / "f32.npy").points, as_float32)


def test_large_npy_is_read_memory_mapped_in_bounded_memory(tmp_path):
    n, keep = 3_000_000, 100_000
    path = tmp_path / "big.npy"
    array = np.lib.format.open_memmap(path, mode="w+", dtype=np.float64, shape=(n, 3))
    rng = np.random.default_rng(0)
    for start in range(0, n, 500_000):
        array[start : start + 500_000] = rng.normal(size=(500_000, 3))
    array.flush()
    del array
    tracemalloc.start()
    try:
        with pytest.warns(UserWarning, match="max_points=100000"):
            scan = read_scan(path, max_points=keep)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # the whole cloud in memory would be 72 MB; the kept points are 2.4 MB
    assert peak < n * 3 * 8 / 4, f"peak traced allocation {peak / 1e6:.1f} MB"
    kept = scan.extras["kept_indices"]
    assert kept.shape == (keep,) and kept.dtype == np.int64
    assert np.all(np.diff(kept) > 0) and 0 <= kept[0] and kept[-1] < n
    np.testing.assert_array_equal(scan.points, np.load(path, mmap_mode="r")[kept])
    assert scan.extras["num_object_points"] == n


def test_subsampling_is_seeded_and_keeps_labels_with_their_points(
    tmp_path, scan_fields, reference_npz
):
    fields = scan_fields(height=40, width=50)
    reference_npz(tmp_path / "s.npz", fields)
    full = read_scan(tmp_path / "s.npz")
    with pytest.warns(UserWarning, match="max_points"):
        first = read_scan(tmp_path / "s.npz", max_points=100, seed=3)
        again = read_scan(tmp_path / "s.npz", max_points=100, seed=3)
        other = read_scan(tmp_path / "s.npz", max_points=100, seed=4)
    kept = first.extras["kept_indices"]
    np.testing.assert_array_equal(kept, again.extras["kept_indices"])
    assert not np.array_equal(kept, other.extras["kept_indices"])
    assert first.extras["num_object_points"] == full.num_points
    np.testing.assert_array_equal(first.points, full.points[kept])
    np.testing.assert_array_equal(first.pixels, full.pixels[kept])
    np.testing.assert_array_equal(first.colors, full.colors[kept])
    np.testing.assert_array_equal(first.gt.labels, full.gt.labels[kept])


def test_default_cap_is_five_million():
    assert MAX_POINTS == 5_000_000


# ----------------------------------------------------------------------------- writing


@pytest.mark.parametrize("pickled", [False, True], ids=["plain", "pickled"])
def test_write_scan_npz_round_trip(tmp_path, scan_fields, pickled):
    fields = scan_fields()
    path = tmp_path / "s.npz"
    write_scan_npz(path, fields, pickled=pickled)
    assert_scan_matches(read_scan(path), fields)
    assert os.listdir(tmp_path) == ["s.npz"]


def test_write_scan_npz_pickled_form_is_the_dataset_layout(tmp_path, scan_fields):
    write_scan_npz(tmp_path / "s.npz", scan_fields(), pickled=True)
    with zipfile.ZipFile(tmp_path / "s.npz") as archive:
        assert archive.namelist() == ["arr_0.npy"]
        with archive.open("arr_0.npy") as fh:
            np.lib.format.read_magic(fh)
            shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
    assert shape == () and dtype == np.dtype(object)


def test_write_scan_npz_plain_keys_load_without_pickle(tmp_path, scan_fields):
    fields = scan_fields()
    write_scan_npz(tmp_path / "s.npz", fields)
    with np.load(tmp_path / "s.npz", allow_pickle=False) as stored:
        assert sorted(stored.files) == sorted(fields)
        for key, value in fields.items():
            np.testing.assert_array_equal(stored[key], value)


def test_write_scan_npz_failure_leaves_nothing(tmp_path, scan_fields, monkeypatch):
    path = tmp_path / "s.npz"
    path.write_bytes(b"old content")

    def broken_savez(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken_savez)
    with pytest.raises(OSError, match="disk full"):
        write_scan_npz(path, scan_fields())
    assert path.read_bytes() == b"old content"
    assert os.listdir(tmp_path) == ["s.npz"]


@pytest.mark.parametrize("pickled", [False, True], ids=["plain", "pickled"])
@pytest.mark.parametrize(
    "name, arrays, phrase",
    [
        ("s.npy", {"pc": np.zeros((3, 3))}, "must end in .npz"),
        ("s.npz", {"color": np.zeros((3, 3))}, "needs a 'pc'"),
        ("s.npz", {"pc": np.ones((3, 3)), "extra": np.array([object()])}, "extra hold Python obj"),
    ],
)
def test_write_scan_npz_refuses_bad_arguments(tmp_path, name, arrays, phrase, pickled):
    with pytest.raises(BadInputError, match=re.escape(phrase)):
        write_scan_npz(tmp_path / name, arrays, pickled=pickled)
    assert os.listdir(tmp_path) == []


def test_write_scan_npz_into_missing_folder(tmp_path):
    with pytest.raises(BadInputError, match="folder to write into does not exist"):
        write_scan_npz(tmp_path / "nowhere" / "s.npz", {"pc": np.ones((3, 3))})


# ----------------------------------------------------------------------------- restricted unpickler


class _Payload:
    """Pickles as ``func(*args)``: what a malicious file would run on unpickling."""

    def __init__(self, func, *args):
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def _payloads(marker: str):
    return {
        "os.system": _Payload(os.system, f"touch '{marker}'"),
        "builtins.exec": _Payload(builtins.exec, f"open({marker!r}, 'w').close()"),
        "subprocess.call": _Payload(subprocess.call, ["touch", marker]),
        "numpy.save": _Payload(np.save, marker, np.zeros(1)),
    }


@pytest.mark.parametrize("kind", ["os.system", "builtins.exec", "subprocess.call", "numpy.save"])
def test_pickle_that_would_run_code_is_refused_and_nothing_runs(
    tmp_path, scan_fields, reference_npz, kind
):
    marker = str(tmp_path / "marker.npy")
    fields = scan_fields()
    fields["evil"] = [_payloads(marker)[kind]]
    path = tmp_path / "s.npz"
    reference_npz(path, fields, pickled=True)
    func = _payloads(marker)[kind].func
    name = f"{func.__module__}.{func.__name__}"
    message = assert_bad(path, f"refuses to load pickled object {name}")
    assert "only numpy arrays, dicts, lists, strings and numbers" in message
    assert not os.path.exists(marker)

    # the same bytes, loaded by the ordinary unpickler, do run the payload: the test can fail
    with zipfile.ZipFile(path) as archive, archive.open("arr_0.npy") as fh:
        np.lib.format.read_magic(fh)
        np.lib.format.read_array_header_1_0(fh)
        pickle.loads(fh.read())
    assert os.path.exists(marker)


def test_object_member_under_plain_keys_is_also_restricted(
    tmp_path, scan_fields, object_pickle, raw_npz, pickle_member
):
    marker = str(tmp_path / "marker")
    members = {f"{key}.npy": value for key, value in scan_fields().items()}
    members["category.npy"] = pickle_member(object_pickle(_payloads(marker)["os.system"]))
    raw_npz(tmp_path / "s.npz", members)
    assert_bad(tmp_path / "s.npz", "refuses to load pickled object posix.system")
    assert not os.path.exists(marker)


def test_object_member_under_plain_keys_holding_strings_loads(tmp_path, scan_fields, raw_npz):
    fields = scan_fields()
    members = {f"{key}.npy": value for key, value in fields.items()}
    members["joint_type.npy"] = _npy_file_bytes(np.array(["revolute"], dtype=object))
    raw_npz(tmp_path / "s.npz", members)
    assert_scan_matches(read_scan(tmp_path / "s.npz"), fields)


def test_corrupted_pickle_is_a_clear_error(tmp_path, scan_fields, object_pickle, pickled_npz):
    payload = object_pickle(scan_fields())
    pickled_npz(tmp_path / "s.npz", payload[: len(payload) // 2])
    assert_bad(tmp_path / "s.npz", "member 'arr_0.npy' holds corrupted pickled data")


def test_arr_0_that_is_not_a_dict(tmp_path, object_pickle, pickled_npz):
    pickled_npz(tmp_path / "list.npz", object_pickle([np.ones((5, 3))]))
    assert_bad(tmp_path / "list.npz", "arr_0 is not the pickled dict")
    np.savez(tmp_path / "numeric.npz", np.random.default_rng(0).normal(size=(10, 3)))
    assert_bad(tmp_path / "numeric.npz", "arr_0 is not the pickled dict")


# ----------------------------------------------------------------------------- bad input, by kind


def test_missing_path(tmp_path):
    assert_bad(tmp_path / "nope.ply", "no such file")


def test_directory(tmp_path):
    (tmp_path / "d.ply").mkdir()
    assert_bad(tmp_path, "is a directory")
    assert_bad(tmp_path / "d.ply", "is a directory")


@pytest.mark.parametrize("name", ["scan.txt", "scan.obj", "scan"])
def test_unsupported_extension(tmp_path, name):
    (tmp_path / name).write_bytes(b"0 0 0\n1 0 0\n0 1 0\n")
    assert_bad(
        tmp_path / name, "unsupported file type", "supported: .ply .pcd .xyz .xyzn .pts .npy .npz"
    )


@pytest.mark.parametrize("extension", SUPPORTED_EXTENSIONS)
def test_empty_file(tmp_path, extension):
    (tmp_path / f"e{extension}").write_bytes(b"")
    assert_bad(tmp_path / f"e{extension}", "is empty")


@pytest.mark.parametrize(
    "extension, phrase",
    [
        (".ply", "is not a readable .ply point cloud"),
        (".pcd", "is not a readable .pcd point cloud"),
        (".pts", "is not a readable .pts point cloud"),
        (".xyz", "holds no points"),
        (".xyzn", "holds no points"),
        (".npy", "is not a .npy array"),
        (".npz", "is not a valid .npz archive"),
    ],
)
def test_not_a_point_cloud(tmp_path, capfd, extension, phrase):
    path = tmp_path / f"g{extension}"
    path.write_bytes(GARBAGE)
    message = assert_bad(path, phrase)
    if extension == ".ply":
        assert "RPly: Wrong magic number" in message
    # what Open3D and RPly print is folded into the error, never left on the terminal
    assert capfd.readouterr() == ("", "")


_PLY_HEADER = (
    "ply\nformat ascii 1.0\nelement vertex {}\n"
    "property float x\nproperty float y\nproperty float z\nend_header\n"
)


def test_header_without_points(tmp_path):
    (tmp_path / "h.ply").write_text(_PLY_HEADER.format(0))
    assert_bad(tmp_path / "h.ply", "number of vertex <= 0")
    (tmp_path / "h.pcd").write_text(
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\nHEIGHT 1\n"
        "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n"
    )
    assert_bad(tmp_path / "h.pcd", "is not a readable .pcd point cloud")
    np.save(tmp_path / "h.npy", np.zeros((0, 3)))
    assert_bad(tmp_path / "h.npy", "holds no points")
    np.savez(tmp_path / "h.npz", pc=np.zeros((0, 3)))
    assert_bad(tmp_path / "h.npz", "has no object points (0 pixels")


def test_truncated_files(tmp_path, scan_fields, reference_npz):
    rng = np.random.default_rng(0)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(rng.normal(size=(100, 3))))
    for extension, ascii_ in [(".ply", False), (".ply", True), (".pcd", False)]:
        whole = tmp_path / f"whole{extension}"
        o3d.io.write_point_cloud(str(whole), cloud, write_ascii=ascii_)
        data = whole.read_bytes()
        cut = tmp_path / f"cut{extension}"
        cut.write_bytes(data[: len(data) * 2 // 3 - 1])
        assert_bad(cut, f"is not a readable {extension} point cloud")
    (tmp_path / "short.ply").write_text(_PLY_HEADER.format(5) + "0 0 0\n1 1 1\n")
    assert_bad(tmp_path / "short.ply", "Unexpected end of file")

    np.save(tmp_path / "whole.npy", rng.normal(size=(100, 3)))
    data = (tmp_path / "whole.npy").read_bytes()
    (tmp_path / "cut.npy").write_bytes(data[:-10])
    assert_bad(tmp_path / "cut.npy", "is truncated: its header promises")

    reference_npz(tmp_path / "whole.npz", scan_fields())
    data = (tmp_path / "whole.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    assert_bad(tmp_path / "cut.npz", "is not a valid .npz archive")


@pytest.mark.parametrize("trailing", [b"", b"\0" * 100_000], ids=["exact", "trailing-bytes"])
def test_corrupted_archive_member_fails_its_crc(tmp_path, scan_fields, raw_npz, trailing):
    members = {f"{key}.npy": value for key, value in scan_fields().items()}
    members["pc.npy"] = _npy_file_bytes(members["pc.npy"]) + trailing  # checked too
    raw_npz(tmp_path / "s.npz", members)
    data = bytearray((tmp_path / "s.npz").read_bytes())
    with zipfile.ZipFile(tmp_path / "s.npz") as archive:
        offset = archive.getinfo("pc.npy").header_offset
    name_length, extra_length = struct.unpack("<HH", data[offset + 26 : offset + 30])
    data[offset + 30 + name_length + extra_length + 1000] ^= 0xFF  # inside pc's float data
    (tmp_path / "s.npz").write_bytes(bytes(data))
    assert_bad(tmp_path / "s.npz", "is not a valid .npz archive", "CRC")


def test_corrupted_npy_header(tmp_path):
    data = bytearray(_npy_file_bytes(np.ones((10, 3))))
    data[12:20] = b"@@@@@@@@"  # inside the header's dict literal
    (tmp_path / "h.npy").write_bytes(bytes(data))
    assert_bad(tmp_path / "h.npy", "has a corrupted .npy header")
    huge = b"\x93NUMPY\x01\x00" + (60000).to_bytes(2, "little") + b" " * 60000
    (tmp_path / "huge.npy").write_bytes(huge)  # numpy's own message spans several lines
    assert_bad(tmp_path / "huge.npy", "has a corrupted .npy header")


def test_archive_member_shorter_than_its_header(tmp_path, raw_npz):
    member = np.ones((10, 3), dtype=np.float32)
    raw_npz(tmp_path / "whole.npz", {"pc.npy": member})
    with zipfile.ZipFile(tmp_path / "whole.npz") as archive:
        data = archive.read("pc.npy")
    raw_npz(tmp_path / "s.npz", {"pc.npy": data[:-8]})
    assert_bad(tmp_path / "s.npz", "member 'pc.npy' is truncated: 112 of 120 bytes")


def test_nan_or_infinite_coordinates(tmp_path, scan_fields, reference_npz):
    points = np.random.default_rng(0).normal(size=(20, 3))
    points[3, 0], points[7, 2], points[8, 1] = np.nan, np.inf, -np.inf
    np.save(tmp_path / "n.npy", points)
    assert_bad(tmp_path / "n.npy", "3 of 20 points have NaN or infinite coordinates")
    (tmp_path / "n.xyz").write_text("\n".join(" ".join(map(str, p)) for p in points) + "\n")
    assert_bad(tmp_path / "n.xyz", "3 of 20 points have NaN or infinite coordinates")

    fields = scan_fields()
    scan = expected_scan(fields)
    fields["pc"][scan["pixels"][:2]] = np.nan
    fields["pc"][np.flatnonzero(fields["detection"] == 0)[0]] = np.nan  # not an object point
    reference_npz(tmp_path / "n.npz", fields)
    assert_bad(tmp_path / "n.npz", f"2 of {len(scan['pixels'])} points have NaN or infinite")


@pytest.mark.parametrize(
    "array, phrase",
    [
        (np.zeros((10, 4)), "must have shape (N, 3) or (N, 6), got (10, 4)"),
        (np.zeros(30), "must have shape (N, 3) or (N, 6), got (30,)"),
        (np.zeros((10, 3, 1)), "must have shape (N, 3) or (N, 6), got (10, 3, 1)"),
        (np.zeros((10, 3), dtype=complex), "has dtype complex128"),
        (np.full((10, 3), "1.0"), "has dtype <U3"),
        (np.zeros((10, 3), dtype=bool), "has dtype bool"),
        (np.zeros((10, 3), dtype=object), "holds Python objects"),
        (np.zeros(10, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")]), "has dtype"),
    ],
    ids=["n4", "flat", "3d", "complex", "strings", "bool", "object", "structured"],
)
def test_npy_wrong_shape_or_dtype(tmp_path, array, phrase):
    np.save(tmp_path / "w.npy", array, allow_pickle=True)
    assert_bad(tmp_path / "w.npy", phrase)


@pytest.mark.parametrize(
    "key, value, phrase",
    [
        ("pc", np.zeros((192, 2)), "pc must have shape (N, 3), got (192, 2)"),
        ("pc", np.full((192, 3), "x"), "pc has dtype <U1"),
        ("detection", np.ones(191), "detection must have shape (192,), got (191,)"),
        ("color", np.ones((192, 4)), "color must have shape (192, 3), got (192, 4)"),
        ("color", np.full((192, 3), 300.0), "colours must lie in 0..1 or 0..255"),
        ("segmentation", np.ones((192, 1)), "segmentation must have shape (192,)"),
        ("segmentation", np.full(192, 0.5), "segmentation must hold whole numbers"),
        ("segmentation", np.full(192, -1), "segmentation must be >= 0"),
        ("segmentation", np.full(192, 3), "segmentation holds part label 3 but part has 2 rows"),
        ("part", np.ones((2, 14)), "part must have shape (N, 15), got (2, 14)"),
        ("part", np.ones((2, 15)), "part 0's rotation is not a proper rotation"),
        ("part", np.tile(np.r_[-np.eye(3).ravel(), np.zeros(6)], (2, 1)), "not a proper rotation"),
        ("joint", np.ones((1, 5)), "joint must have shape (N, 6), got (1, 5)"),
        ("joint", np.zeros((1, 6)), "joint 0 has a zero direction"),
        ("joint", np.full((1, 6), np.nan), "joint has NaN or infinite values"),
        ("joint_state", np.ones(2), "joint_state must have shape (1,), got (2,)"),
        ("joint_type", np.array(["hinge"]), "joint_type must list 1 of revolute, prismatic"),
        ("hw", np.array([10, 10]), "hw says 10 x 10 pixels but pc has 192 rows"),
        ("category", np.asarray("chair"), "unknown category 'chair'"),
        ("category", np.array(["laptop", "oven"]), "category must be one name"),
    ],
)
def test_npz_wrong_shape_dtype_or_value(tmp_path, scan_fields, reference_npz, key, value, phrase):
    fields = scan_fields()  # 12 x 16 = 192 pixels, 2 parts, 1 joint
    fields[key] = value
    reference_npz(tmp_path / "w.npz", fields)
    assert_bad(tmp_path / "w.npz", phrase)


@pytest.mark.parametrize("pickled", [False, True], ids=["plain", "pickled"])
def test_missing_pc_key(tmp_path, scan_fields, reference_npz, pickled):
    fields = scan_fields()
    del fields["pc"]
    reference_npz(tmp_path / "m.npz", fields, pickled)
    assert_bad(tmp_path / "m.npz", "no 'pc'", "color, " if pickled else "keys: category, color")


def test_partial_ground_truth_is_ignored_with_a_warning(tmp_path, scan_fields, reference_npz):
    fields = scan_fields()
    del fields["joint"]
    reference_npz(tmp_path / "p.npz", fields)
    with pytest.warns(UserWarning, match="has segmentation, part but no joint: ground truth ig"):
        scan = read_scan(tmp_path / "p.npz")
    assert scan.gt is None


def test_scan_with_no_object_points(tmp_path, scan_fields, reference_npz):
    fields = scan_fields()
    fields["pc"][:] = 0
    reference_npz(tmp_path / "zero.npz", fields)
    assert_bad(tmp_path / "zero.npz", "has no object points (192 pixels, 0 with nonzero xyz")
    fields = scan_fields()
    fields["detection"][:] = 0
    reference_npz(tmp_path / "undetected.npz", fields)
    assert_bad(tmp_path / "undetected.npz", "has no object points", "0 detected")


def test_all_duplicate_points(tmp_path, scan_fields, reference_npz):
    np.save(tmp_path / "d.npy", np.tile([0.1, 0.2, 0.7], (50, 1)))
    assert_bad(tmp_path / "d.npy", "all 50 points are the same point")
    fields = scan_fields()
    fields["pc"][np.any(fields["pc"] != 0, axis=1)] = [0.1, 0.2, 0.7]
    reference_npz(tmp_path / "d.npz", fields)
    assert_bad(tmp_path / "d.npz", "are the same point")


def test_collinear_points(tmp_path):
    rng = np.random.default_rng(0)
    line = rng.random((500, 1)) * [0.3, -0.2, 0.1] + [0.0, 0.1, 1.2]
    np.save(tmp_path / "l.npy", line)
    assert_bad(tmp_path / "l.npy", "all 500 points lie on one line")
    np.save(tmp_path / "l32.npy", line.astype(np.float32))  # rounding leaves it a line
    assert_bad(tmp_path / "l32.npy", "lie on one line")


def test_too_few_points(tmp_path):
    np.save(tmp_path / "two.npy", np.eye(3)[:2])
    assert_bad(tmp_path / "two.npy", "too few points: 2, need at least 3")
    with pytest.raises(BadInputError, match=r"^s\.ply: too few points: 10, need at least 16$"):
        validate_points(np.random.default_rng(0).normal(size=(10, 3)), 16, "s.ply")


def test_max_points_below_three_is_refused(tmp_path):
    with pytest.raises(BadInputError, match="max_points must be at least 3"):
        read_scan(tmp_path / "x.npy", max_points=2)


# ----------------------------------------------------------------------------- validate_points


def test_validate_points_accepts_usable_clouds():
    rng = np.random.default_rng(0)
    validate_points(rng.normal(size=(100, 3)), 16, "a.ply")
    plane = np.c_[rng.normal(size=(100, 2)), np.zeros(100)]
    validate_points(plane, 3)  # flat parts (a closed laptop) are fine
    thin = rng.random((100, 1)) * [1.0, 0.0, 0.0] + rng.normal(size=(100, 3)) * 1e-3
    validate_points(thin, 3)  # a thin rod is not yet a line
    validate_points(rng.integers(-5, 5, size=(20, 3)).tolist(), 3)


def test_validate_points_chunks_agree_with_one_pass(monkeypatch, tmp_path):
    points = np.random.default_rng(0).normal(size=(1000, 3))
    points[[0, 6, 7, 500, 999]] = np.nan
    memmap = np.lib.format.open_memmap(
        tmp_path / "p.npy", mode="w+", dtype=np.float32, shape=points.shape
    )
    memmap[:] = points
    monkeypatch.setattr(_checks, "_CHUNK", 7)
    for cloud in (points, memmap):
        with pytest.raises(BadInputError, match="5 of 1000 points have NaN"):
            validate_points(cloud, 3, "p")
    line = np.outer(np.linspace(-1, 1, 1000), [0.2, 0.3, 0.4]) + 3.0
    with pytest.raises(BadInputError, match="lie on one line"):
        validate_points(line, 3)
    validate_points(np.nan_to_num(points), 3)


@pytest.mark.parametrize(
    "points, phrase",
    [
        (np.zeros((5, 2)), "points must have shape (N, 3), got (5, 2)"),
        (np.zeros((5, 3), dtype=complex), "points has dtype complex128"),
        ([[1, 2, 3], [4, 5]], "points is not an array"),
        (np.zeros((0, 3)), "too few points: 0"),
    ],
)
def test_validate_points_wrong_input(points, phrase):
    with pytest.raises(BadInputError, match=re.escape(phrase)):
        validate_points(points, 3, "p.npy")


def test_scan_from_arrays_matches_reading_the_file(tmp_path, scan_fields):
    """In-memory arrays and the file written from them give the same Scan."""
    fields = scan_fields()
    path = tmp_path / "s.npz"
    np.savez(path, **fields)
    a, b = scan_io.scan_from_arrays(fields), read_scan(path)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.gt.labels, b.gt.labels)
    np.testing.assert_array_equal(a.gt.part_rotations, b.gt.part_rotations)
    assert a.path is None and b.path == str(path)

"""RGB-D frames (opalign.data.rgbd): the projection against a per-pixel loop, both intrinsics
layouts, masks and instance ids, a generated scan's frame read back, and each bad input."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from opalign.data.generate.dataset import generate_scan
from opalign.data.generate.frames import write_frame
from opalign.data.io import scan_from_arrays
from opalign.data.rgbd import cloud_from_depth, intrinsics_from_fields, intrinsics_from_json, read_frame, read_mask
from opalign.errors import BadInputError

SETTINGS = settings(max_examples=30, deadline=None, derandomize=True)
CAMERA = {"fx": 50.0, "fy": 55.0, "cx": 7.5, "cy": 5.0, "width": 16, "height": 12}


def naive_cloud(depth, fx, fy, cx, cy, scale, mask):
    """(points (N, 3), pixels (N,)) by the pinhole formula, one pixel at a time."""
    points, pixels = [], []
    height, width = depth.shape
    for v in range(height):
        for u in range(width):
            if depth[v, u] > 0 and (mask is None or mask[v, u]):
                z = depth[v, u] / scale
                points.append(((u - cx) * z / fx, (v - cy) * z / fy, z))
                pixels.append(v * width + u)
    return np.array(points), np.array(pixels)


def write_image(path, array):
    o3d.io.write_image(str(path), o3d.geometry.Image(np.ascontiguousarray(array)))
    return path


def write_json(path, obj):
    path.write_text(json.dumps(obj))
    return path


@SETTINGS
@given(st.integers(0, 2**32 - 1), st.floats(20.0, 900.0), st.floats(-5.0, 20.0), st.sampled_from([1000.0, 5000.0]),
       st.booleans())
def test_cloud_from_depth_is_the_pinhole_projection_pixel_by_pixel(seed, fx, cx, scale, masked):
    rng = np.random.default_rng(seed)
    depth = rng.integers(300, 4000, (6, 9)).astype(np.uint16)
    depth[rng.random(depth.shape) < 0.3] = 0
    depth[0, 0] = depth[5, 8] = 1000  # never a line of points
    depth[2, 4] = 1500
    mask = (rng.random(depth.shape) < 0.7) | (depth == 1000) | (depth == 1500) if masked else None
    rgb = rng.integers(0, 256, (6, 9, 3)).astype(np.uint8)
    fy = fx * 1.1
    camera = o3d.camera.PinholeCameraIntrinsic(9, 6, fx, fy, cx, 3.0)
    scan = cloud_from_depth(depth, camera, mask, scale, rgb)
    points, pixels = naive_cloud(depth, fx, fy, cx, 3.0, scale, mask)
    np.testing.assert_array_equal(scan.pixels, pixels)
    np.testing.assert_allclose(scan.points, points, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(scan.colors, rgb.reshape(-1, 3)[pixels] / 255.0, atol=1e-6)
    assert scan.hw == (6, 9) and scan.extras == {"num_object_points": len(pixels), "mask": masked}


def test_both_intrinsics_layouts_give_the_same_camera(tmp_path):
    plain = intrinsics_from_json(write_json(tmp_path / "cam.json", CAMERA))
    written = tmp_path / "open3d.json"
    o3d.io.write_pinhole_camera_intrinsic(str(written), plain)
    theirs = intrinsics_from_json(written)
    assert "intrinsic_matrix" in json.loads(written.read_text())
    np.testing.assert_array_equal(theirs.intrinsic_matrix, plain.intrinsic_matrix)
    assert (theirs.width, theirs.height) == (16, 12)
    np.testing.assert_array_equal(plain.intrinsic_matrix, [[50.0, 0, 7.5], [0, 55.0, 5.0], [0, 0, 1]])


@pytest.mark.parametrize("fields, phrase", [
    ({**CAMERA, "k1": 0.1}, "unknown intrinsics key 'k1'"),
    ({k: v for k, v in CAMERA.items() if k != "cy"}, "lack the key 'cy'"),
    ({**CAMERA, "fx": "570"}, "fx must be a finite number"),
    ({**CAMERA, "fy": True}, "fy must be a finite number"),
    ({**CAMERA, "fx": -1.0}, "fx must be > 0"),
    ({**CAMERA, "width": 640.5}, "width must be a whole number"),
    ({**CAMERA, "height": 0}, "height must be a whole number >= 1"),
    ({"width": 4, "height": 3, "intrinsic_matrix": [1, 0, 0]}, "9 numbers"),
    ({"width": 4, "height": 3, "intrinsic_matrix": [5, 0.1, 0, 0, 5, 0, 2, 1, 1]}, "not a pinhole"),
    ([1, 2, 3], "expected a JSON object"),
])
def test_bad_intrinsics_name_the_problem(fields, phrase):
    with pytest.raises(BadInputError, match=phrase) as err:
        intrinsics_from_fields(fields, "cam.json")
    assert str(err.value).startswith("cam.json: ")


def test_intrinsics_file_not_json_or_missing(tmp_path):
    bad = tmp_path / "cam.json"
    bad.write_text("{fx: 570")
    with pytest.raises(BadInputError, match="cam.json: is not valid JSON"):
        intrinsics_from_json(bad)
    with pytest.raises(BadInputError, match="no such file"):
        intrinsics_from_json(tmp_path / "none.json")


def test_masks_binary_and_instance_ids(tmp_path):
    ids = np.zeros((12, 16), np.uint16)
    ids[2:5, 3:7], ids[6:9, 8:12] = 3, 700
    for k in (3, 700):
        np.testing.assert_array_equal(read_mask(write_image(tmp_path / "ids.png", ids), k), ids == k)
    binary = write_image(tmp_path / "m.png", np.where(ids > 0, 255, 0).astype(np.uint8))
    np.testing.assert_array_equal(read_mask(binary), ids > 0)
    with pytest.raises(BadInputError, match="no pixel of id 5 \\(ids in it: 0, 3, 700\\)"):
        read_mask(tmp_path / "ids.png", 5)
    with pytest.raises(BadInputError, match="16-bit image; an object mask is 8-bit"):
        read_mask(tmp_path / "ids.png")


@pytest.fixture(scope="module")
def laptop_record():
    return generate_scan("laptop", 0, instances=1, seed=0, split="test")


@pytest.mark.parametrize("scale", [1000.0, 10000.0])
def test_a_generated_scans_frame_reads_back_as_the_scan(tmp_path, laptop_record, scale):
    """Same pixels in the same order, each point within half a depth unit along its ray."""
    paths = write_frame(laptop_record, tmp_path, depth_scale=scale)
    frame = read_frame(paths["depth"], paths["intrinsics"], paths["mask"], rgb=paths["rgb"], depth_scale=scale)
    scan = scan_from_arrays(laptop_record)
    np.testing.assert_array_equal(frame.pixels, scan.pixels)
    ratio = frame.points[:, 2] / scan.points[:, 2]
    np.testing.assert_allclose(frame.points, scan.points * ratio[:, None], rtol=1e-5, atol=1e-7)
    assert np.abs(frame.points[:, 2] - scan.points[:, 2]).max() <= 0.5 / scale + 1e-6
    np.testing.assert_allclose(frame.colors, scan.colors, atol=1e-6)
    assert frame.extras["mask"] and scan.extras["mask"] and frame.path == str(paths["depth"])
    whole = read_frame(paths["depth"], paths["intrinsics"], depth_scale=scale)
    assert not whole.extras["mask"] and whole.num_points == int((laptop_record["pc"][:, 2] > 0).sum())


def frame_files(tmp_path):
    depth = np.full((12, 16), 900, np.uint16)
    depth[::3, ::4] = 1200
    mask = np.zeros((12, 16), np.uint8)
    mask[3:9, 4:12] = 255
    return {"depth": write_image(tmp_path / "d.png", depth), "intrinsics": write_json(tmp_path / "cam.json", CAMERA),
            "mask": write_image(tmp_path / "m.png", mask)}


def test_bad_frames_name_the_file(tmp_path):
    files = frame_files(tmp_path)
    depth, cam = files["depth"], files["intrinsics"]
    assert read_frame(depth, cam, files["mask"]).num_points == 48
    small = write_image(tmp_path / "small.png", np.full((6, 8), 255, np.uint8))
    cases = [
        (dict(mask=small), "small.png: has 8 x 6 pixels, but the depth image"),
        (dict(rgb=write_image(tmp_path / "c.png", np.zeros((6, 8, 3), np.uint8))), "c.png: has 8 x 6 pixels"),
        (dict(intrinsics=write_json(tmp_path / "c2.json", {**CAMERA, "width": 20})), "c2.json: is for 20 x 12"),
        (dict(depth=write_image(tmp_path / "d8.png", np.full((12, 16), 9, np.uint8))), "d8.png: is a 8-bit image"),
        (dict(depth=write_image(tmp_path / "d3.png", np.zeros((12, 16, 3), np.uint8))), "d3.png: is a 3-channel"),
        (dict(depth=write_image(tmp_path / "d0.png", np.zeros((12, 16), np.uint16))), "d0.png: has no pixel"),
        (dict(mask=write_image(tmp_path / "m0.png", np.zeros((12, 16), np.uint8))), "m0.png: selects no pixel"),
        (dict(mask=files["mask"], mask_id=4), "m.png: has no pixel of id 4"),
        (dict(mask_id=1), "give --mask too"),
        (dict(depth=tmp_path / "nothing.png"), "nothing.png: no such file"),
        (dict(depth=cam), "cam.json: is not a readable PNG or JPEG image"),
    ]
    for changes, phrase in cases:
        args = {"depth": depth, "intrinsics": cam, "mask": None, "mask_id": None, "rgb": None, **changes}
        with pytest.raises(BadInputError, match=phrase.replace("(", "\\(")):
            read_frame(**args)
    holes = np.zeros((12, 16), np.uint16)
    holes[:, :8] = 1000
    left_only = write_image(tmp_path / "half.png", holes)
    right = np.zeros((12, 16), np.uint8)
    right[:, 8:] = 1
    with pytest.raises(BadInputError, match="r.png: selects 96 pixels, none with a depth in"):
        read_frame(left_only, cam, write_image(tmp_path / "r.png", right))


def test_the_camera_modules_sit_at_the_bottom_of_the_imports():
    """opalign.data.rgbd and opalign.data.crop pull in neither torch nor the methods or training."""
    import subprocess
    import sys

    code = ("import sys, opalign.data.rgbd, opalign.data.crop; "
            "print(sorted(m for m in sys.modules if m == 'torch' or m.startswith(('opalign.methods', 'opalign.train'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_arrays_of_the_wrong_shape_or_dtype_are_refused():
    camera = o3d.camera.PinholeCameraIntrinsic(4, 3, 10.0, 10.0, 2.0, 1.5)
    depth = np.full((3, 4), 1000, np.uint16)
    depth[0, 0] = 1200
    for kwargs, phrase in [
        (dict(depth=depth.astype(np.float32)), "depth has dtype float32, expected uint16"),
        (dict(depth=depth[None]), "depth must have shape \\(H, W\\)"),
        (dict(rgb=np.zeros((3, 4, 3), np.float32)), "rgb has dtype float32, expected uint8"),
        (dict(mask=np.ones((4, 3), bool)), "mask must have shape \\(3, 4\\)"),
        (dict(depth_scale=0.0), "depth scale must be a number > 0"),
        (dict(intrinsics=o3d.camera.PinholeCameraIntrinsic(5, 3, 10.0, 10.0, 2.0, 1.5)), "intrinsics are for 5 x 3"),
    ]:
        args = {"depth": depth, "intrinsics": camera, **kwargs}
        with pytest.raises(BadInputError, match=phrase):
            cloud_from_depth(**args, path="d.png")

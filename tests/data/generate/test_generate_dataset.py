"""Generated scans: layout, ground truth re-derived independently, determinism, files, CLI."""

import hashlib

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from opalign.categories import CATEGORIES
from opalign.data.generate import (
    TEST_FIRST_INSTANCE,
    VAL_FIRST_INSTANCE,
    generate_dataset,
    generate_scan,
    generate_scans,
    scan_paths,
    validate,
    validate_file,
)
from opalign.data.generate import render
from opalign.data.generate.dataset import MIN_PART_POINTS, TEST_FAMILIES_FIRST_INSTANCE, scan_instance
from opalign.data.generate.objects import build_object, category_families, family_pool, instance_family
from opalign.data.io import read_scan
from opalign.errors import BadInputError

ALL = sorted(CATEGORIES)
N = 480 * 640


def _digest(path) -> str:
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


@pytest.fixture(scope="module")
def laptop_records():
    return [generate_scan("laptop", i, instances=2, seed=3) for i in range(3)]


def test_record_layout(laptop_records):
    rec = laptop_records[0]
    expected = {"pc": ((N, 3), np.float32), "color": ((N, 3), np.uint8), "detection": ((N,), np.uint8),
                "segmentation": ((N,), np.uint8), "part": ((2, 15), np.float64), "joint": ((1, 6), np.float64),
                "joint_state": ((1,), np.float64), "hw": ((2,), np.int64)}
    for key, (shape, dtype) in expected.items():
        assert rec[key].shape == shape and rec[key].dtype == dtype, key
    assert str(rec["category"]) == "laptop" and list(rec["joint_type"]) == ["revolute"]
    assert list(rec["hw"]) == [480, 640] and int(rec["instance"]) in (0, 1)
    assert str(rec["family"]) == build_object("laptop", int(rec["instance"])).family
    assert set(np.unique(rec["segmentation"])) <= {0, 1, 2}
    # Invalid pixels are all-zero rows; valid ones are in front of the camera.
    valid = np.any(rec["pc"] != 0, axis=1)
    assert (rec["pc"][valid, 2] > 0.2).all()
    # Some background (support plane) points leak into the detection: outliers with label 0.
    leaked = valid & (rec["detection"] != 0) & (rec["segmentation"] == 0)
    assert leaked.sum() > 50


@pytest.mark.parametrize("category", ALL)
def test_validation_passes(category):
    for i, split in enumerate(["train", "train", "train", "test", "test-families"]):
        rec = generate_scan(category, i, instances=3, seed=11, split=split)
        report = validate(rec)
        assert report.ok, report.problems
        assert (report.visible >= MIN_PART_POINTS).all()
        assert (report.median_distance <= report.tolerance).all()
        assert report.joint_errors.max() < 1e-6


def test_interior_points_exclude_silhouettes_and_depth_steps():
    from opalign.data.generate.validate import interior_points

    H, W = 20, 30
    z = np.zeros((H, W))
    z[5:15, 5:25] = 1.0
    z[5:15, 15:25] = 1.5  # a step of 0.5 m inside the object
    pixels = np.flatnonzero(z.reshape(-1) > 0)
    points = np.stack([np.zeros(pixels.size), np.zeros(pixels.size), z.reshape(-1)[pixels]], 1)
    inner = np.zeros(H * W, bool)
    inner[pixels[interior_points(points, pixels, (H, W))]] = True
    expected = np.zeros((H, W), bool)
    expected[6:14, 6:14] = True  # one pixel in from the silhouette and from the step
    expected[6:14, 16:24] = True
    np.testing.assert_array_equal(inner.reshape(H, W), expected)


def _perturbed(rec, key, fn):
    out = dict(rec)
    out[key] = fn(np.array(rec[key], copy=True))
    return out


def test_validation_catches_wrong_ground_truth(laptop_records):
    rec = laptop_records[1]
    assert validate(rec).ok

    def turn_lid(part):
        R = part[1, :9].reshape(3, 3)
        part[1, :9] = (Rotation.from_rotvec([0.0, 0.0, np.radians(3)]).as_matrix() @ R).reshape(-1)
        return part

    def shift_base(part):
        part[0, 9:12] *= 1 + 0.01 / np.linalg.norm(part[0, 9:12])  # 1 cm away from the camera
        return part

    def mirror_base(part):
        part[0, :9] = (part[0, :9].reshape(3, 3) @ np.diag([1.0, 1.0, -1.0])).reshape(-1)
        return part

    cases = {
        "lid rotated 3 degrees": ("part", turn_lid, "part 1"),
        "base moved 1 cm": ("part", shift_base, "part 0"),
        "base mirrored": ("part", mirror_base, "not proper"),
        "state off by 0.05": ("joint_state", lambda s: s + 0.05, "joint 0"),
        "direction flipped": ("joint", lambda j: np.concatenate([j[:, :3], -j[:, 3:]], 1), "direction"),
        "pivot off the axis": ("joint", lambda j: j + [[0, 0.02, 0.02, 0, 0, 0]], "pivot"),
        "scale wrong": ("part", lambda p: p + np.r_[np.zeros(12), 0.01, 0, 0], "scales"),
        "labels swapped": ("segmentation", lambda s: np.where(s > 0, 3 - s, 0).astype(s.dtype), "part"),
        "family wrong": ("family", lambda f: np.array("hinge_bar"), "family"),
    }
    for name, (key, fn, word) in cases.items():
        report = validate(_perturbed(rec, key, fn))
        assert not report.ok, name
        assert any(word in p for p in report.problems), (name, report.problems)


def test_instances_of_train_test_and_val_are_disjoint():
    train = {int(r["instance"]) for r in generate_scans("scissors", 4, instances=2, split="train")}
    test = {int(r["instance"]) for r in generate_scans("scissors", 4, instances=2, split="test")}
    val = {int(r["instance"]) for r in generate_scans("scissors", 4, instances=2, split="val")}
    assert train == {0, 1} and test == {TEST_FIRST_INSTANCE, TEST_FIRST_INSTANCE + 1}
    assert val == {VAL_FIRST_INSTANCE, VAL_FIRST_INSTANCE + 1}


@pytest.mark.parametrize("category", ALL)
def test_train_val_test_show_training_families_and_test_families_only_held_out(category):
    families = category_families(category)
    train = {f.name for f in family_pool(families, False)}
    held = {f.name for f in family_pool(families, True)}
    assert not train & held
    for split in ("train", "val", "test"):
        shown = {instance_family(category, scan_instance(split, i, 200)).name for i in range(2000)}
        assert shown == train, split
    shown = {instance_family(category, scan_instance("test-families", i, 20)).name for i in range(200)}
    assert shown == held


@pytest.mark.parametrize("category", ["drawer", "safe"])
def test_scans_record_their_family(category, tmp_path):
    held = {f.name for f in family_pool(category_families(category), True)}
    for split in ("train", "test-families"):
        paths = generate_dataset(category, 4, tmp_path, seed=1, split=split, instances=4)
        for path in paths:
            scan = read_scan(path)
            family = scan.extras["family"]
            assert (family in held) == (split == "test-families"), (split, family)
            assert family == build_object(category, scan.extras["instance"]).family
            assert (scan.extras["instance"] >= TEST_FAMILIES_FIRST_INSTANCE) == (split == "test-families")
            assert validate_file(path).ok


def test_flying_pixels_keep_the_label_of_the_nearer_surface():
    """A point far off the surface its label names lies behind that surface along its ray (pulled
    towards a farther surface, a flying pixel), never in front, and on a depth edge."""
    import open3d as o3d
    import open3d.core as o3c

    from opalign.data.generate.validate import interior_points

    behind = 0
    for index in range(3):
        rec = generate_scan("drawer", index, instances=3, seed=4)
        obj = build_object("drawer", int(rec["instance"]))
        pc, seg = rec["pc"].astype(np.float64), rec["segmentation"]
        pixels = np.flatnonzero(np.any(pc != 0, axis=1) & (rec["detection"] != 0))
        inner = interior_points(pc[pixels], pixels, (480, 640))
        for p in range(obj.num_parts):
            mine = seg[pixels] == p + 1
            R, t = rec["part"][p, :9].reshape(3, 3), rec["part"][p, 9:12]
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3c.Tensor((obj.parts[p].vertices @ R.T + t).astype(np.float32)),
                                o3c.Tensor(obj.parts[p].triangles.astype(np.uint32)))
            dirs = render.pixel_directions()[pixels[mine]]
            rays = np.concatenate([np.zeros_like(dirs), dirs], 1).astype(np.float32)
            z_surface = scene.cast_rays(o3c.Tensor(rays))["t_hit"].numpy()  # directions have z = 1
            z = pc[pixels[mine], 2]
            hit = np.isfinite(z_surface)
            # Noise grows with depth and, up to 2.5 times, at grazing incidence: allow 5 of its sigmas.
            tol = 0.005 + 5 * 2.5 * render.SensorParams().sigma(z)
            assert (z[hit] > z_surface[hit] - tol[hit]).all()  # never well in front of its own surface
            far = hit & (z > z_surface + tol)
            assert not (far & inner[mine]).any()  # flying pixels sit on depth edges
            behind += int(far.sum())
    assert behind > 20


def test_same_arguments_same_scan_and_seed_changes_it(laptop_records):
    again = generate_scan("laptop", 1, instances=2, seed=3)
    for key, value in laptop_records[1].items():
        np.testing.assert_array_equal(np.asarray(value), np.asarray(again[key]), err_msg=key)
    other_seed = generate_scan("laptop", 1, instances=2, seed=4)
    assert not np.array_equal(other_seed["pc"], again["pc"])
    assert int(other_seed["instance"]) == int(again["instance"])  # the seed changes views, not objects


def test_files_are_byte_identical_across_runs_and_workers(tmp_path):
    a = generate_dataset("basket", 4, tmp_path / "a", seed=5)
    b = generate_dataset("basket", 4, tmp_path / "b", seed=5)
    c = generate_dataset("basket", 4, tmp_path / "c", seed=5, workers=2)
    assert len(a) == 4 and [p.relative_to(tmp_path / "a") for p in a] == [p.relative_to(tmp_path / "c") for p in c]
    for pa, pb, pc in zip(a, b, c):
        assert _digest(pa) == _digest(pb) == _digest(pc)
    assert scan_paths(tmp_path / "a") == a and scan_paths(tmp_path / "a", "basket", "train") == a
    assert scan_paths(tmp_path / "a", "laptop") == []


def test_a_fresh_worker_process_writes_the_same_bytes(tmp_path):
    """What a helper process computes (a spawned interpreter, its own imports and caches) is
    byte for byte what this process computes."""
    import multiprocessing as mp

    from opalign.data.generate import dataset as D

    job = D._make_job("safe", 3, 7, "test", None, tmp_path / "spawned", False)
    with mp.get_context("spawn").Pool(1) as pool:
        spawned = pool.map(D._worker, [(job, i) for i in range(3)])
    here = generate_dataset("safe", 3, tmp_path / "here", seed=7, split="test")
    assert [_digest(p) for p in spawned] == [_digest(p) for p in here]


def test_in_memory_records_do_not_depend_on_workers():
    one = list(generate_scans("eyeglasses", 4, seed=1, workers=1))
    two = list(generate_scans("eyeglasses", 4, seed=1, workers=3))
    assert [int(r["instance"]) for r in two] == [0, 0, 0, 0]
    for a, b in zip(one, two, strict=True):
        for key in a:
            np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]), err_msg=key)


@pytest.mark.parametrize("pickled", [False, True])
def test_written_files_read_back_with_the_same_ground_truth(tmp_path, pickled):
    (path,) = generate_dataset("drawer", 1, tmp_path, seed=2, pickled=pickled)
    rec = generate_scan("drawer", 0, instances=1, seed=2)
    scan = read_scan(path)
    obj_px = np.flatnonzero(np.any(rec["pc"] != 0, axis=1) & (rec["detection"] != 0))
    np.testing.assert_array_equal(scan.pixels, obj_px)
    np.testing.assert_allclose(scan.points, rec["pc"][obj_px])
    np.testing.assert_array_equal(scan.gt.labels, rec["segmentation"][obj_px].astype(int) - 1)
    np.testing.assert_allclose(scan.gt.part_rotations, rec["part"][:, :9].reshape(-1, 3, 3))
    np.testing.assert_allclose(scan.gt.joint_directions, rec["joint"][:, 3:])
    assert scan.category == "drawer" and tuple(scan.gt.joint_types) == ("prismatic",)
    instance = None if not pickled else 0
    assert validate_file(path, instance=instance).ok


def test_camera_placement_ranges():
    """The camera sits on the front hemisphere within the azimuth / elevation ranges."""
    for i in range(6):
        rec = generate_scan("safe", i, instances=3, seed=9)
        R0, t0 = rec["part"][0, :9].reshape(3, 3), rec["part"][0, 9:12]
        cam_canon = -R0.T @ t0  # camera centre in the canonical frame of the box
        # The look-at point is jittered by ~3 % of the object's size: allow a few degrees.
        elevation = np.degrees(np.arcsin(cam_canon[1] / np.linalg.norm(cam_canon)))
        azimuth = np.degrees(np.arctan2(cam_canon[0], cam_canon[2]))
        assert -3 < elevation < 66 and abs(azimuth) < 82
        cols = np.flatnonzero(np.any(rec["segmentation"].reshape(480, 640) > 0, axis=0))
        assert 0.15 < (cols.max() - cols.min()) / 640 < 0.75


def test_bad_arguments(tmp_path):
    with pytest.raises(BadInputError, match="split"):
        generate_scan("laptop", 0, instances=1, split="validation")
    with pytest.raises(BadInputError, match="unknown category"):
        generate_dataset("toaster", 1, tmp_path)
    with pytest.raises(BadInputError):
        generate_dataset("laptop", 1, tmp_path, seed=-1)
    (tmp_path / "file").write_text("x")
    with pytest.raises(BadInputError, match="not a folder"):
        generate_dataset("laptop", 1, tmp_path / "file")


def _generate_command():
    try:
        from opalign_cli.generate import generate
    except ImportError:  # before installation the click layer is the folder cli/
        from cli.generate import generate
    return generate


def test_cli_generate(tmp_path):
    generate = _generate_command()
    runner = CliRunner()
    res = runner.invoke(generate, ["--category", "oven", "--num", "3", "--out", str(tmp_path / "o"), "--seed", "1"])
    assert res.exit_code == 0, res.output
    assert "wrote 3 scans" in res.output
    paths = scan_paths(tmp_path / "o", "oven", "train")
    assert len(paths) == 3 and all(validate_file(p).ok for p in paths)
    again = runner.invoke(generate, ["--category", "oven", "--num", "3", "--out", str(tmp_path / "p"), "--seed", "1",
                                     "--split", "train"])
    assert again.exit_code == 0
    assert [_digest(p) for p in paths] == [_digest(p) for p in scan_paths(tmp_path / "p")]

    held = runner.invoke(generate, ["--category", "oven", "--num", "2", "--out", str(tmp_path / "h"),
                                    "--split", "test-families"])
    assert held.exit_code == 0, held.output
    assert [read_scan(p).extras["family"] for p in scan_paths(tmp_path / "h", "oven", "test-families")] == \
        ["double", "double"]

    bad = runner.invoke(generate, ["--category", "toaster", "--num", "1", "--out", str(tmp_path / "t")])
    assert bad.exit_code == 2 and "unknown category" in bad.output
    bad = runner.invoke(generate, ["--category", "oven", "--num", "1", "--out", str(tmp_path / "t"), "--workers", "0"])
    assert bad.exit_code == 2 and "--workers" in bad.output


def test_figures_draw_the_object(tmp_path):
    import matplotlib.image as mpimg

    from opalign.data.generate.figures import category_figure, family_instances, instance_images, scan_figure

    families = category_families("drawer")
    assert [build_object("drawer", i).family for i in family_instances("drawer")] == \
        [f.name for f in family_pool(families, False) + family_pool(families, True)]

    img, labels = instance_images("oven", 0)
    assert img.dtype == np.uint8 and img.shape[:2] == labels.shape
    assert set(np.unique(labels)) == {-1, 0, 1}  # both parts in view, and some background
    path = category_figure("oven", tmp_path / "oven.png", instances=(0, 1))
    assert mpimg.imread(path).shape[2] in (3, 4)
    rec = generate_scan("oven", 0, instances=1)
    assert mpimg.imread(scan_figure(rec, tmp_path / "scan.png")).shape[0] > 100


def test_a_scene_keeps_a_floor_and_a_wall_behind_the_object(tmp_path):
    """background=True: more pixels return a depth, none of them in front of the object's, and
    the same arguments give the same scene; its camera frame files read back as the scan."""
    from opalign.data.generate.frames import write_frame
    from opalign.data.io import scan_from_arrays
    from opalign.data.rgbd import read_frame

    plain = generate_scan("oven", 2, instances=1, seed=1, split="val")
    scene = generate_scan("oven", 2, instances=1, seed=1, split="val", background=True)
    again = next(iter(generate_scans("oven", 3, seed=1, split="val", instances=1, background=True, workers=1)))
    np.testing.assert_array_equal(again["pc"], generate_scan("oven", 0, instances=1, seed=1, split="val",
                                                             background=True)["pc"])
    valid = lambda r: (r["pc"] != 0).any(axis=1)  # noqa: E731
    assert valid(scene).sum() > valid(plain).sum() + 20000
    assert validate(scene).ok
    # Background depth lies behind the object wherever it borders it in the image.
    img = np.where(valid(scene), scene["pc"][:, 2], np.nan).reshape(480, 640)
    on_object = (scene["segmentation"] > 0).reshape(480, 640)
    far = (scene["segmentation"] == 0).reshape(480, 640) & np.isfinite(img)
    assert np.nanmedian(img[far]) > np.nanmedian(img[on_object])
    paths = write_frame(scene, tmp_path)
    frame = read_frame(paths["depth"], paths["intrinsics"], paths["mask"], rgb=paths["rgb"])
    np.testing.assert_array_equal(frame.pixels, scan_from_arrays(scene).pixels)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["depth.png", "intrinsics.json", "mask.png", "rgb.png"]

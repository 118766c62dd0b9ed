"""Scene crop (opalign.data.crop): synthetic scenes whose object is known, each cluster rule, the
box against a per-point loop, faces of an object left in place, determinism, bad options, and
generated scenes with a table, a floor and a wall."""

from __future__ import annotations


import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from opalign.data.crop import CLUSTER_RULES, CropConfig, crop_points, crop_scan, parse_crop
from opalign.data.generate.dataset import generate_scans
from opalign.data.io import scan_from_arrays
from opalign.data.scan import Scan
from opalign.errors import BadInputError

SETTINGS = settings(max_examples=30, deadline=None, derandomize=True)


def grid(centre, a, b, half_a, half_b, step, rng, noise=0.0005):
    """Points (M, 3) on a rectangle centre + s a + t b, |s| <= half_a, |t| <= half_b, with noise."""
    s, t = np.meshgrid(np.arange(-half_a, half_a, step), np.arange(-half_b, half_b, step))
    points = np.asarray(centre) + s.reshape(-1, 1) * np.asarray(a) + t.reshape(-1, 1) * np.asarray(b)
    return points + rng.normal(scale=noise, size=points.shape)


def box(centre, size, step, rng):
    """Points (M, 3) on the three faces of an axis-aligned box that a camera at the origin sees
    (front z-, top y-, and the side facing x = 0)."""
    c, h = np.asarray(centre, float), np.asarray(size, float) / 2
    x, y, z = np.eye(3)
    faces = [grid(c - h[2] * z, x, y, h[0], h[1], step, rng), grid(c - h[1] * y, x, z, h[0], h[2], step, rng),
             grid(c - np.sign(c[0]) * h[0] * x, y, z, h[1], h[2], step, rng)]
    return np.concatenate(faces)


def table_scene(objects, seed=0):
    """(points, labels): what a camera at the origin (a 640 x 480 view at fx = 570) sees of a
    table top at y = 0.3 m (camera frame, y down), a wall at z = 2.5 m, and the given object
    clouds standing on the table; label -1 for the background, k for object k."""
    rng = np.random.default_rng(seed)
    x, y, z = np.eye(3)
    table = grid([0.0, 0.3, 1.5], x, z, 1.5, 1.0, 0.008, rng)
    wall = grid([0.0, -0.3, 2.5], x, y, 1.8, 0.6, 0.012, rng)
    parts = [table, wall, *objects]
    labels = np.concatenate([np.full(len(p), k - 2) for k, p in enumerate(parts)])
    labels[labels < 0] = -1
    points = np.concatenate(parts)
    seen = (np.abs(points[:, 0] / points[:, 2]) < 320 / 570) & (np.abs(points[:, 1] / points[:, 2]) < 240 / 570)
    return points[seen], labels[seen]


def test_the_object_on_a_table_before_a_wall_is_found():
    rng = np.random.default_rng(1)
    thing = box([0.02, 0.2, 1.1], [0.2, 0.19, 0.2], 0.005, rng)
    points, labels = table_scene([thing])
    result = crop_points(points, CropConfig())
    on_object = labels == 0
    kept = np.zeros(len(points), bool)
    kept[result.kept] = True
    assert (kept & on_object).sum() / (kept | on_object).sum() > 0.97
    assert result.plane_points.size == 2 and result.rule == "centre" and result.num_scene == len(points)
    # The table's plane is y = 0.3, its normal along y; the wall's along z.
    normals = np.abs(result.planes[:, :3])
    assert sorted(np.argmax(normals, axis=1).tolist()) == [1, 2]
    assert result.summary() == {"scene_points": len(points), "kept_points": int(kept.sum()), "planes_removed": 2,
                                "plane_points": result.plane_points.tolist(), "clusters": result.num_clusters,
                                "cluster": "centre", "merged": 0}


def test_each_cluster_rule_keeps_its_cluster():
    rng = np.random.default_rng(2)
    centre = box([0.0, 0.25, 1.3], [0.1, 0.1, 0.1], 0.005, rng)  # on the optical axis
    largest = box([-0.55, 0.15, 1.4], [0.3, 0.3, 0.3], 0.005, rng)
    nearest = box([0.45, 0.25, 0.7], [0.1, 0.1, 0.1], 0.005, rng)
    points, labels = table_scene([centre, largest, nearest])
    expected = {"centre": 0, "largest": 1, "nearest": 2}
    assert set(expected) == set(CLUSTER_RULES)
    for rule, label in expected.items():
        result = crop_points(points, CropConfig(cluster=rule))
        assert np.mean(labels[result.kept] == label) > 0.99, rule
        assert result.kept.size > 0.95 * np.sum(labels == label), rule
        assert result.num_clusters == 3 and result.merged == 0


def test_pieces_within_the_merge_distance_join_the_kept_cluster():
    rng = np.random.default_rng(3)
    body = box([0.0, 0.2, 1.2], [0.2, 0.2, 0.2], 0.005, rng)
    door = box([0.16, 0.2, 1.12], [0.06, 0.2, 0.04], 0.005, rng)  # 5 cm beside the body
    far = box([0.6, 0.2, 1.2], [0.1, 0.2, 0.1], 0.005, rng)
    points, labels = table_scene([body, door, far])
    result = crop_points(points, CropConfig())
    assert set(np.unique(labels[result.kept])) == {0, 1} and result.merged == 1
    alone = crop_points(points, CropConfig(merge_distance=0.01))
    assert set(np.unique(labels[alone.kept])) == {0} and alone.merged == 0


def test_a_large_face_of_the_object_is_not_taken_for_background():
    """A box whose front fills half the view: its face is a big plane, but narrow."""
    rng = np.random.default_rng(4)
    safe = box([0.0, 0.0, 1.0], [0.5, 0.6, 0.4], 0.004, rng)
    points, labels = table_scene([safe])
    result = crop_points(points, CropConfig())
    assert result.plane_points.size == 2
    assert np.mean(labels[result.kept] == 0) > 0.99 and result.kept.size > 0.95 * np.sum(labels == 0)


@SETTINGS
@given(st.integers(0, 2**32 - 1), st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
       st.lists(st.floats(0.05, 1.0), min_size=3, max_size=3))
def test_a_box_crop_keeps_exactly_the_points_inside(seed, low, size):
    points = np.random.default_rng(seed).uniform(-1.5, 1.5, (500, 3))
    points[0] = np.add(low, np.divide(size, 2))  # never an empty box
    bounds = (*low, *np.add(low, size))
    result = crop_points(points, CropConfig(box=bounds))
    inside = [i for i, p in enumerate(points) if all(bounds[k] <= p[k] <= bounds[k + 3] for k in range(3))]
    np.testing.assert_array_equal(result.kept, inside)
    assert result.rule == "box" and result.planes.shape == (0, 4)


def test_the_same_config_gives_the_same_crop():
    rng = np.random.default_rng(5)
    points, _ = table_scene([box([0.0, 0.2, 1.1], [0.2, 0.2, 0.2], 0.005, rng)])
    first, second = crop_points(points), crop_points(points)
    np.testing.assert_array_equal(first.kept, second.kept)
    np.testing.assert_array_equal(first.planes, second.planes)


def test_crop_scan_keeps_colours_pixels_and_labels_together():
    rng = np.random.default_rng(6)
    points, labels = table_scene([box([0.0, 0.2, 1.1], [0.2, 0.2, 0.2], 0.005, rng)])
    colors = rng.random(points.shape)
    scan = Scan(points=points, colors=colors, pixels=np.arange(len(points)) * 3, extras={"mask": False})
    cropped, result = crop_scan(scan)
    np.testing.assert_array_equal(cropped.points, points[result.kept])
    np.testing.assert_array_equal(cropped.colors, colors[result.kept])
    np.testing.assert_array_equal(cropped.pixels, result.kept * 3)
    assert cropped.extras["crop"] == result.summary() and cropped.extras["num_object_points"] == result.kept.size
    assert scan.points is points and len(scan.points) == len(labels)  # the input is left as it was


@pytest.mark.parametrize("text, phrase", [
    ("auto-ish", "--crop must be auto or box"),
    ("box:0,0,0,1,1", "6 numbers"),
    ("box:0,0,a,1,1,1", "6 numbers"),
    ("box:0,0,1,1,1,0.5", "each min below its max"),
])
def test_bad_crop_options(text, phrase):
    with pytest.raises(BadInputError, match=phrase):
        parse_crop(text)


@pytest.mark.parametrize("field, value", [("cluster", "biggest"), ("eps", 0.0), ("min_plane_span", 1.5),
                                          ("max_planes", -1), ("merge_distance", float("nan"))])
def test_bad_crop_config_fields(field, value):
    with pytest.raises(BadInputError, match=field if field != "cluster" else "crop cluster"):
        CropConfig(**{field: value})


def test_nothing_left_to_crop_is_bad_input():
    points, _ = table_scene([])
    with pytest.raises(BadInputError, match="scene.ply: the crop box"):
        crop_points(points, CropConfig(box=(5, 5, 5, 6, 6, 6)), "scene.ply")
    table_only = points[np.abs(points[:, 1] - 0.3) < 0.01]
    with pytest.raises(BadInputError, match="scene.ply: every one of the"):
        crop_points(table_only, CropConfig(), "scene.ply")


def test_generated_scenes_are_cut_to_their_object():
    """8 test scenes of laptops on a table before a floor and a wall: the kept points are the
    object's (the thresholds were chosen on validation scenes)."""
    for record in generate_scans("laptop", 8, seed=0, split="test", background=True):
        scene = scan_from_arrays({k: v for k, v in record.items() if k != "detection"})
        cropped, result = crop_scan(scene)
        on_object = scene.gt.labels >= 0
        kept = np.zeros(scene.num_points, bool)
        kept[result.kept] = True
        assert (kept & on_object).sum() / (kept | on_object).sum() > 0.95, result.summary()
        assert result.plane_points.size >= 1
        np.testing.assert_array_equal(cropped.gt.labels, scene.gt.labels[result.kept])

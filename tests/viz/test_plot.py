"""plot_prediction: a headless three-view picture whose colours and views can be checked."""

import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from opalign.errors import BadInputError
from opalign.prediction import JointEstimate, PartPose, Prediction
from opalign.viz import JOINT_COLORS, PART_COLORS, plot_prediction
from opalign.viz import plot as plot_module
from opalign import files as files_module

ROOT = Path(__file__).resolve().parents[2]
WIDTH, HEIGHT = 1500, 640


def blobs(centres, sizes, seed=0, spread=0.03):
    """Gaussian blobs of points around camera-frame centres; labels 0, 1, ... by blob."""
    rng = np.random.default_rng(seed)
    points = np.concatenate([rng.normal(c, spread, (n, 3)) for c, n in zip(centres, sizes)])
    return points, np.repeat(np.arange(len(sizes)), sizes)


def prediction(labels, centres, num_parts=None, joints=()):
    num_parts = num_parts or len(centres)
    parts = [PartPose(p, f"part {p}", np.eye(3), np.asarray(centres[p % len(centres)], float)) for p in range(num_parts)]
    return Prediction("basket", "test", parts, list(joints), labels, scan="scan.npz")


def pixels(path):
    image = imread(path)
    return np.round(image[..., :3] * 255).astype(int)


def panel(image, k):
    """The pixels of panel k (0 camera, 1 side, 2 top) inside its layout rectangle."""
    left, bottom, width, height = plot_module.PANEL_RECTS[k]
    rows = slice(int((1 - bottom - height) * HEIGHT), int((1 - bottom) * HEIGHT))
    cols = slice(int(left * WIDTH), int((left + width) * WIDTH))
    return image[rows, cols]


def where_color(image, color, tolerance=8):
    """(rows, cols) of the pixels within ``tolerance`` of ``color`` in every channel."""
    return np.nonzero(np.all(np.abs(image - np.asarray(color, int)) <= tolerance, axis=-1))


CENTRES = [(0.12, 0.10, 1.0), (-0.12, -0.10, 1.25)]


def test_writes_a_png_of_the_documented_size(tmp_path):
    points, labels = blobs(CENTRES, [800, 800])
    path = tmp_path / "p.png"
    plot_prediction(path, points, prediction(labels, CENTRES))
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", data[16:24]) == (WIDTH, HEIGHT)  # IHDR width, height
    assert imread(path).shape[:2] == (HEIGHT, WIDTH)
    assert os.listdir(tmp_path) == ["p.png"]


def test_views_put_the_parts_where_the_camera_frame_says(tmp_path):
    # part 0 right of, below and nearer than part 1: x right, y down, z forward
    points, labels = blobs(CENTRES, [2000, 2000])
    path = tmp_path / "p.png"
    plot_prediction(path, points, prediction(labels, CENTRES))
    image = pixels(path)
    centroids = []
    for k in range(3):
        rows_cols = [where_color(panel(image, k), PART_COLORS[p]) for p in range(2)]
        for rows, _ in rows_cols:
            assert rows.size > 500
        centroids.append([(rows.mean(), cols.mean()) for rows, cols in rows_cols])
    (r0, c0), (r1, c1) = centroids[0]  # camera view: x to the right, y down
    assert c0 > c1 + 50 and r0 > r1 + 50
    (r0, c0), (r1, c1) = centroids[1]  # side view: z to the right, y down
    assert c1 > c0 + 50 and r0 > r1 + 50
    (r0, c0), (r1, c1) = centroids[2]  # top view: x to the right, z up
    assert c0 > c1 + 50 and r1 < r0 - 50


def test_every_part_present_shows_its_colour_and_an_absent_one_does_not(tmp_path):
    centres = [(0.0, 0.0, 1.0), (0.2, 0.0, 1.0), (-0.2, 0.0, 1.0)]
    points, labels = blobs(centres, [1500, 1500, 1500])
    path = tmp_path / "p.png"
    plot_prediction(path, points, prediction(labels, centres))
    image = panel(pixels(path), 0)
    shown = [where_color(image, PART_COLORS[p])[0].size for p in range(3)]
    assert min(shown) > 1000
    # the same scene with part 2's points given to part 0: part 2 keeps only its frame's dot
    plot_prediction(path, points, prediction(np.where(labels == 2, 0, labels), centres))
    image = panel(pixels(path), 0)
    assert where_color(image, PART_COLORS[2])[0].size < 0.1 * min(shown)
    assert where_color(image, PART_COLORS[0])[0].size > 1.5 * shown[0]


def test_joint_axes_are_drawn_in_their_colours(tmp_path):
    points, labels = blobs(CENTRES, [1000, 1000])
    joint = JointEstimate(0, 1, "revolute", np.array([0.0, 0.0, 1.1]), np.array([0.0, 1.0, 0.0]), 0.5)
    path = tmp_path / "p.png"
    plot_prediction(path, points, prediction(labels, CENTRES, joints=[joint]))
    image = pixels(path)
    # camera and side views: the axis along y is a long vertical stroke
    for k in (0, 1):
        rows, cols = where_color(panel(image, k), JOINT_COLORS[0])
        assert rows.size > 300 and np.ptp(rows) > 3 * np.ptp(cols)
    # the top view sees it end-on: a small circled mark, not a long stroke
    rows, cols = where_color(panel(image, 2), JOINT_COLORS[0])
    assert rows.size > 30 and max(np.ptp(rows), np.ptp(cols)) < 40


def test_the_same_input_gives_the_same_picture_and_large_clouds_are_subsampled(tmp_path):
    points, labels = blobs(CENTRES, [15_000, 15_000])
    pred = prediction(labels, CENTRES)
    plot_prediction(tmp_path / "a.png", points, pred)
    plot_prediction(tmp_path / "b.png", points, pred)
    np.testing.assert_array_equal(imread(tmp_path / "a.png"), imread(tmp_path / "b.png"))
    drawn = plot_module._subsample(points.shape[0])
    assert drawn.size == plot_module.MAX_DRAWN_POINTS and np.unique(drawn).size == drawn.size
    assert np.array_equal(plot_module._subsample(500), np.arange(500))


@pytest.mark.parametrize("suffix, magic", [(".pdf", b"%PDF"), (".svg", b"<?xml")])
def test_vector_formats_follow_the_suffix(tmp_path, suffix, magic):
    points, labels = blobs(CENTRES, [200, 200])
    path = tmp_path / f"p{suffix}"
    plot_prediction(path, points, prediction(labels, CENTRES))
    assert path.read_bytes()[: len(magic)] == magic


def test_bad_paths_are_bad_input_naming_them(tmp_path):
    points, labels = blobs(CENTRES, [100, 100])
    pred = prediction(labels, CENTRES)
    missing = tmp_path / "missing" / "p.png"
    with pytest.raises(BadInputError, match="does not exist") as err:
        plot_prediction(missing, points, pred)
    assert err.value.path == str(missing)
    with pytest.raises(BadInputError, match="is a directory"):
        plot_prediction(tmp_path, points, pred)
    with pytest.raises(BadInputError, match="suffix '.jpg'"):
        plot_prediction(tmp_path / "p.jpg", points, pred)
    assert not os.listdir(tmp_path)


def test_inconsistent_inputs_are_bad_input(tmp_path):
    points, labels = blobs(CENTRES, [100, 100])
    with pytest.raises(BadInputError, match="one integer label per point"):
        plot_prediction(tmp_path / "p.png", points[1:], prediction(labels, CENTRES))
    with pytest.raises(BadInputError, match="name no part"):
        plot_prediction(tmp_path / "p.png", points, prediction(labels + 1, CENTRES))
    assert not os.listdir(tmp_path)


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    points, labels = blobs(CENTRES, [100, 100])
    path = tmp_path / "p.png"
    path.write_bytes(b"old")

    def refuse(*args):
        raise OSError("disk full")

    monkeypatch.setattr(files_module.os, "replace", refuse)
    with pytest.raises(OSError, match="disk full"):
        plot_prediction(path, points, prediction(labels, CENTRES))
    assert path.read_bytes() == b"old" and os.listdir(tmp_path) == ["p.png"]


def test_runs_headless_without_touching_pyplot(tmp_path):
    script = (
        "import sys, numpy as np\n"
        "from opalign.methods.base import PartPose, Prediction\n"
        "from opalign.viz import plot_prediction\n"
        "pts = np.random.default_rng(0).normal(size=(300, 3))\n"
        "pred = Prediction('laptop', 't', [PartPose(0, 'base', np.eye(3), np.zeros(3))], [], np.zeros(300, int))\n"
        f"plot_prediction({str(tmp_path / 'p.png')!r}, pts, pred)\n"
        "print('pyplot' if 'matplotlib.pyplot' in sys.modules else 'clean')\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MPLBACKEND", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(ROOT)
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "clean"
    assert (tmp_path / "p.png").stat().st_size > 0


def test_a_far_off_part_frame_does_not_shrink_the_scan(tmp_path):
    points, labels = blobs(CENTRES, [2000, 2000])
    near = prediction(labels, CENTRES)
    far = prediction(labels, [CENTRES[0], (50.0, -40.0, 30.0)])
    for name, pred in (("near.png", near), ("far.png", far)):
        plot_prediction(tmp_path / name, points, pred)
    areas = [
        sum(where_color(panel(pixels(tmp_path / name), 0), PART_COLORS[p])[0].size for p in range(2))
        for name in ("near.png", "far.png")
    ]
    assert areas[1] > 0.3 * areas[0]


def test_a_single_point_still_draws(tmp_path):
    pred = prediction(np.zeros(1, int), [(0.0, 0.0, 1.0)])
    plot_prediction(tmp_path / "p.png", np.array([[0.0, 0.0, 1.0]]), pred)
    assert imread(tmp_path / "p.png").shape[:2] == (HEIGHT, WIDTH)

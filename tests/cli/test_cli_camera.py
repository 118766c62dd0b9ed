"""`opalign predict` on camera inputs, through the real CLI: an RGB-D frame against its scan,
--crop auto on generated scenes against the object's exact mask, and one test per bad input
(exit 2, one stderr line naming the file, nothing half-written)."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest

from opalign.data import sample_scan
from opalign.data._npz import read_npz_fields
from opalign.data.generate.dataset import generate_scans
from opalign.data.generate.frames import write_frame
from opalign.data.io import read_scan, write_scan_npz
from opalign.data.rgbd import read_frame
from opalign.eval.metrics import rotation_error_deg

ICP = ("--model", "laptop", "--method", "icp")


def largest_difference_deg(a: dict, b: dict) -> float:
    """The largest angle between two prediction objects' rotations of the same part label."""
    return max(float(rotation_error_deg(np.array(p["rotation"]), np.array(q["rotation"])))
               for p, q in zip(a["parts"], b["parts"]))


def predictions(cli, tmp_path, name, *args):
    out = tmp_path / f"{name}.jsonl"
    run = cli("predict", *args, "--out", out)
    assert run.returncode == 0, run.stderr
    return [json.loads(line) for line in out.read_text().splitlines()]


def test_a_depth_frame_of_the_shipped_scan_predicts_as_the_scan(cli, tmp_path):
    """At 0.1 mm depth units, the frame's points are the scan's to within the rounding, in the
    scan's order, and predict at about a degree of the scan's own prediction; at 1 mm, exactly
    the prediction of the same (rounded) points given as a scan file.

    Predict reads seeded samples with the stray filter, so that points moved by a rounding of
    the depth move the prediction by about a degree (docs/camera.md): the tests hold the exact
    equality, and a bound of a few degrees."""
    fields = read_npz_fields(sample_scan("laptop"))
    fine = write_frame(fields, tmp_path / "fine", depth_scale=10000.0)
    scan_points = read_scan(sample_scan("laptop")).points
    frame_points = read_frame(fine["depth"], fine["intrinsics"], fine["mask"], depth_scale=10000.0).points
    assert frame_points.shape == scan_points.shape
    assert np.abs(frame_points - scan_points).max() < 1e-4  # 0.05 mm of depth, scaled along the ray
    [scan] = predictions(cli, tmp_path, "scan", sample_scan("laptop"), "--model", "laptop")
    [frame] = predictions(cli, tmp_path, "fine", "--depth", fine["depth"], "--intrinsics", fine["intrinsics"],
                          "--mask", fine["mask"], "--depth-scale", "10000", "--model", "laptop")
    assert frame["scan"] == str(fine["depth"]) and frame["num_input_points"] == scan["num_input_points"]
    assert largest_difference_deg(scan, frame) < 5.0
    assert "crop" not in frame

    mm = write_frame(fields, tmp_path / "mm")
    read = read_frame(mm["depth"], mm["intrinsics"], mm["mask"])
    pc = np.zeros((480 * 640, 3))
    pc[read.pixels] = read.points
    write_scan_npz(tmp_path / "rounded.npz", {"pc": pc})
    [rounded] = predictions(cli, tmp_path, "rounded", tmp_path / "rounded.npz", "--model", "laptop")
    [frame_mm] = predictions(cli, tmp_path, "mm", "--depth", mm["depth"], "--intrinsics", mm["intrinsics"],
                             "--mask", mm["mask"], "--model", "laptop")
    assert largest_difference_deg(rounded, frame_mm) < 1e-6
    assert frame_mm["segmentation"] == rounded["segmentation"]


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """8 generated laptop test scenes (table, floor and wall kept), each as a scene cloud with no
    mask, as the object's exact pixels, as those less one point, and with the detector's mask."""
    root = tmp_path_factory.mktemp("scenes")
    files = {"scene": [], "exact": [], "less": [], "detector": []}
    for i, record in enumerate(generate_scans("laptop", 8, seed=0, split="test", background=True)):
        scene = {key: record[key] for key in ("pc", "color", "hw")}
        exact = np.flatnonzero((record["segmentation"] > 0) & (record["pc"] != 0).any(axis=1))
        for kind, arrays in (("scene", scene), ("exact", {**scene, "detection": np.isin(np.arange(480 * 640), exact)}),
                             ("less", {**scene, "detection": np.isin(np.arange(480 * 640), exact[:-1])}),
                             ("detector", record)):
            files[kind].append(root / f"{kind}{i}.npz")
            write_scan_npz(files[kind][-1], arrays)
    return files


def test_crop_auto_on_scenes_predicts_as_the_exact_mask(cli, tmp_path, scenes):
    """The crop keeps the object's points (to 3 %), and its prediction lies as near the exact
    mask's as the method's own noise allows: leaving out one point moves it by about as much
    (docs/camera.md gives the figures on 50 scenes)."""
    cropped = predictions(cli, tmp_path, "crop", *scenes["scene"], "--crop", "auto", "--model", "laptop")
    exact = predictions(cli, tmp_path, "exact", *scenes["exact"], "--model", "laptop")
    less = predictions(cli, tmp_path, "less", *scenes["less"], "--model", "laptop")
    to_crop = [largest_difference_deg(e, c) for e, c in zip(exact, cropped)]
    to_less = [largest_difference_deg(e, s) for e, s in zip(exact, less)]
    for c, e in zip(cropped, exact):
        assert c["crop"]["planes_removed"] >= 1 and c["crop"]["cluster"] == "centre"
        assert c["crop"]["kept_points"] == c["num_input_points"] == len(c["segmentation"])
        assert abs(c["num_input_points"] - e["num_input_points"]) < 0.03 * e["num_input_points"]
    assert max(to_crop) < 10.0 and np.median(to_crop) < 3.0, (to_crop, to_less)
    assert np.median(to_less) < 3.0


def test_crop_leaves_an_npz_with_its_own_detection_mask(cli, tmp_path, scenes):
    [masked] = predictions(cli, tmp_path, "masked", scenes["detector"][0], "--crop", "auto", *ICP)
    [plain] = predictions(cli, tmp_path, "plain", scenes["detector"][0], *ICP)
    assert masked["crop"] == {"skipped": "the scan's own mask chose its points"}
    assert masked["segmentation"] == plain["segmentation"]


def test_crop_cluster_and_box_and_the_table(cli, tmp_path, scenes):
    run = cli("predict", scenes["scene"][0], "--crop", "auto", "--crop-cluster", "largest", *ICP)
    assert run.returncode == 0, run.stderr
    assert "crop: kept" in run.stdout and "cluster chosen: largest of" in run.stdout
    [boxed] = predictions(cli, tmp_path, "box", scenes["scene"][0], "--crop", "box:-0.5,-0.5,0.2,0.5,0.5,0.8", *ICP)
    assert boxed["crop"]["cluster"] == "box" and boxed["crop"]["planes_removed"] == 0


def test_the_clis_crop_clusters_are_the_librarys():
    from opalign.data.crop import CLUSTER_RULES
    from opalign_cli.predict import CROP_CLUSTERS

    assert CROP_CLUSTERS == CLUSTER_RULES


# ----------------------------------------------------------------------------- bad input

CAMERA = {"fx": 50.0, "fy": 50.0, "cx": 15.5, "cy": 11.5, "width": 32, "height": 24}


def image(path, array):
    o3d.io.write_image(str(path), o3d.geometry.Image(np.ascontiguousarray(array)))
    return path


def frame(tmp_path):
    """A good 32 x 24 frame: a tilted surface 0.8 to 1.1 m away, a mask over its middle."""
    v, u = np.mgrid[0:24, 0:32]
    depth = (800 + 10 * u + 3 * v).astype(np.uint16)
    mask = np.zeros((24, 32), np.uint8)
    mask[6:18, 8:24] = 255
    camera = tmp_path / "cam.json"
    camera.write_text(json.dumps(CAMERA))
    return {"depth": image(tmp_path / "d.png", depth), "intrinsics": camera, "mask": image(tmp_path / "m.png", mask)}


# kind -> (the options it changes, the file the error names, a phrase of the problem), made in a folder.
BAD_FRAMES = {
    "mask of another size": lambda t: ({"--mask": image(t / "m2.png", np.full((12, 16), 255, np.uint8))},
                                       "m2.png", "has 16 x 12 pixels, but the depth image"),
    "rgb of another size": lambda t: ({"--rgb": image(t / "c.png", np.zeros((24, 33, 3), np.uint8))},
                                      "c.png", "has 33 x 24 pixels"),
    "intrinsics of another size": lambda t: ({"--intrinsics": _json(t, {**CAMERA, "height": 48})},
                                             "cam2.json", "is for 32 x 48 pixels"),
    "mask selecting nothing": lambda t: ({"--mask": image(t / "m0.png", np.zeros((24, 32), np.uint8))},
                                         "m0.png", "selects no pixel"),
    "mask id absent": lambda t: ({"--mask-id": "7"}, "m.png", "has no pixel of id 7"),
    "8-bit depth": lambda t: ({"--depth": image(t / "d8.png", np.full((24, 32), 90, np.uint8))},
                              "d8.png", "is a 8-bit image; a depth image is 16-bit"),
    "RGB depth": lambda t: ({"--depth": image(t / "d3.png", np.full((24, 32, 3), 90, np.uint8))},
                            "d3.png", "is a 3-channel image"),
    "unreadable intrinsics": lambda t: ({"--intrinsics": _text(t, "cam3.json", '{"fx": 50,')},
                                        "cam3.json", "is not valid JSON"),
    "intrinsics missing a key": lambda t: ({"--intrinsics": _json(t, {k: v for k, v in CAMERA.items() if k != "fy"})},
                                           "cam2.json", "lack the key 'fy'"),
    "intrinsics with an unknown key": lambda t: ({"--intrinsics": _json(t, {**CAMERA, "coeffs": [0.1, 0, 0, 0, 0]})},
                                                 "cam2.json", "unknown intrinsics key 'coeffs'"),
    "depth that is no image": lambda t: ({"--depth": _text(t, "d.txt", "not an image")},
                                         "d.txt", "is not a readable PNG or JPEG image"),
}


def bad_frame(tmp_path, kind):
    """(predict arguments, the file the error names, a phrase of the problem) of one bad input."""
    f = frame(tmp_path)
    args = {"--depth": f["depth"], "--intrinsics": f["intrinsics"], "--mask": f["mask"]}
    change, named, phrase = BAD_FRAMES[kind](tmp_path)
    args.update(change)
    return [str(x) for pair in args.items() for x in pair], named, phrase


def _json(tmp_path, obj):
    return _text(tmp_path, "cam2.json", json.dumps(obj))


def _text(tmp_path, name, text):
    (tmp_path / name).write_text(text)
    return tmp_path / name


def one_line(run):
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert run.returncode == 2, (run.returncode, run.stderr)
    assert "Traceback" not in run.stderr and len(lines) == 1, run.stderr
    return lines[0]


@pytest.mark.parametrize("kind", BAD_FRAMES)
def test_a_bad_frame_gives_one_line_naming_the_file(cli, tmp_path, kind):
    args, named, phrase = bad_frame(tmp_path, kind)
    out = tmp_path / "out.json"
    line = one_line(cli("predict", *args, *ICP, "--out", out))
    assert line.startswith("error: ") and named in line and phrase in line, line
    assert json.loads(out.read_text()) == {"scan": args[1], "error": line.split(": ", 2)[2]}
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_the_good_frame_of_those_tests_predicts(cli, tmp_path):
    f = frame(tmp_path)
    run = cli("predict", "--depth", f["depth"], "--intrinsics", f["intrinsics"], "--mask", f["mask"], *ICP)
    assert run.returncode == 0, run.stderr
    assert "192 points" in run.stdout


@pytest.mark.parametrize("extra, phrase", [
    (["SCAN"], "give SCAN files or one frame with --depth, not both"),
    (["--no-intrinsics"], "--depth needs --intrinsics CAM.json"),
    (["--crop", "auto"], "give --mask or --crop, not both"),
    (["--no-mask", "--crop", "box:0,0,0,1,1"], "--crop box takes 6 numbers"),
    (["--no-mask", "--crop", "box:0,0,0,1,1,1", "--crop-cluster", "largest"], "not of a box"),
    (["--no-mask", "--crop-cluster", "largest"], "give --crop auto"),
    (["--no-depth"], "--intrinsics describes an RGB-D frame: give it with --depth"),
    (["--no-mask", "--mask-id", "3"], "--mask-id chooses an instance in a mask: give --mask too"),
    (["--depth-scale", "0"], "--depth-scale must be a number > 0, got 0"),
])
def test_inputs_that_do_not_fit_together_fail_before_any_work(cli, tmp_path, extra, phrase):
    f = frame(tmp_path)
    args = {"--depth": f["depth"], "--intrinsics": f["intrinsics"], "--mask": f["mask"]}
    for flag in ("--depth", "--intrinsics", "--mask"):
        if f"--no-{flag[2:]}" in extra:
            del args[flag]
    given = [str(x) for pair in args.items() for x in pair] + [e for e in extra if not e.startswith("--no-")]
    if "SCAN" in given:
        given[given.index("SCAN")] = sample_scan("laptop")
    if "--no-depth" in extra:
        given += [sample_scan("laptop")]
    out = tmp_path / "out.json"
    line = one_line(cli("predict", *given, *ICP, "--out", out))
    assert phrase in line, line
    assert not out.exists()


def test_a_crop_box_holding_nothing_names_the_scan(cli, tmp_path, scenes):
    line = one_line(cli("predict", scenes["scene"][0], "--crop", "box:5,5,5,6,6,6", *ICP))
    assert f"{scenes['scene'][0]}: the crop box" in line and "holds none of the" in line

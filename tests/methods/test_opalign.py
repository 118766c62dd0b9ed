"""The opalign plugin: scan-frame outputs, equivariance end to end, model files and their errors."""

import os

import numpy as np
import pytest
import torch

from opalign.errors import BadInputError
from opalign.kernels.group import icosahedral_rotations
from opalign.methods.base import NotFittedError
from opalign.methods.opalign import OPAlignMethod
from opalign.methods.registry import get_method
from opalign.train.config import TrainConfig

pytestmark = pytest.mark.filterwarnings("ignore:calibration:RuntimeWarning")

TINY = dict(iterations=15, batch_size=4, num_points=256, pool_points=512, time_limit_s=None,
            checkpoint_every=0, net=dict(num_centres=32, recon_points=256))


@pytest.fixture(scope="module")
def fitted(laptop_train):
    return OPAlignMethod("laptop", config=TrainConfig("laptop", **TINY)).fit(laptop_train)


@pytest.fixture(scope="module")
def model_file(fitted, tmp_path_factory):
    path = tmp_path_factory.mktemp("opalign") / "laptop.pt"
    fitted.save(str(path))
    return path


def test_is_the_registered_opalign_method():
    assert get_method("opalign") is OPAlignMethod


def test_unfitted_method_refuses_to_predict_and_save(laptop_test, tmp_path):
    method = OPAlignMethod("laptop")
    with pytest.raises(NotFittedError):
        method.predict(laptop_test[0].points)
    with pytest.raises(NotFittedError):
        method.save(str(tmp_path / "m.pt"))


def test_iterations_override_the_config():
    method = OPAlignMethod("laptop", iterations=7, config=TrainConfig("laptop", **TINY))
    assert method.training_config().iterations == 7
    with pytest.raises(BadInputError, match="oven"):
        OPAlignMethod("laptop", config=TrainConfig("oven")).training_config()


def _pose_arrays(pred):
    R = np.stack([p.rotation for p in pred.parts])
    t = np.stack([p.translation for p in pred.parts])
    return R, t


@pytest.mark.parametrize("which", [0, 7, 33])
def test_a_moved_scaled_copy_gives_the_moved_scaled_prediction(fitted, laptop_test, which):
    """x -> s g x + u with g one of the 60 rotations the backbone is exactly equivariant to: the
    sample is the same points (sampling reads the count, and the stray filter scores that scale
    with the scan), normalisation takes s and u out,
    so parts, joints and labels move with the scan (float32 round-off apart)."""
    points = laptop_test[0].points
    g = icosahedral_rotations().astype(np.float64)[which]
    s, u = 1.7, np.array([0.3, -1.2, 2.5])
    moved = s * points @ g.T + u
    a, b = fitted.predict(points), fitted.predict(moved)
    R_a, t_a = _pose_arrays(a)
    R_b, t_b = _pose_arrays(b)
    np.testing.assert_allclose(R_b, g @ R_a, atol=2e-3)
    # Canonical points are metres of the object: a scaled object is a bigger object, so a part's
    # origin moves like a point, x = R q + t -> s g x + u.
    np.testing.assert_allclose(t_b, s * t_a @ g.T + u, atol=2e-3 * s)
    for ja, jb in zip(a.joints, b.joints):
        np.testing.assert_allclose(jb.direction, g @ ja.direction, atol=2e-3)
        np.testing.assert_allclose(jb.pivot, s * g @ ja.pivot + u, atol=2e-3 * s)
        assert jb.state == pytest.approx(ja.state, abs=2e-3)
    assert np.mean(a.segmentation == b.segmentation) > 0.99


def test_outputs_are_in_the_scan_frame(fitted, laptop_test):
    """Translations and pivots lie with the scan (metres, camera frame), not near the origin of a
    normalised frame: the object's centre is about 1-3 m in front of the camera."""
    points = laptop_test[1].points
    pred = fitted.predict(points)
    centre = points.mean(axis=0)
    radius = np.linalg.norm(points - centre, axis=1).mean()
    for part in pred.parts:
        assert np.linalg.norm(part.translation - centre) < 6 * radius
    assert np.linalg.norm(pred.joints[0].pivot - centre) < 6 * radius
    assert set(pred.timing_ms) >= {"sample", "network", "calibrate", "segment", "total"}


def test_save_load_gives_the_same_predictions_and_a_small_file(fitted, model_file, laptop_test):
    loaded = OPAlignMethod.load(str(model_file))
    for scan in laptop_test:
        a, b = fitted.predict(scan.points).to_dict(), loaded.predict(scan.points).to_dict()
        a.pop("timing_ms"), b.pop("timing_ms")
        assert a == b
    assert os.path.getsize(model_file) < 8 * 2**20
    assert loaded.record["steps"] == TINY["iterations"]
    assert loaded.record["command"] == "OPAlignMethod.fit"


def _payload(path):
    return torch.load(path, weights_only=True)


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "not_opalign", "other_kind",
                                    "bad_state", "wrong_category_net", "nan_weights", "code"])
def test_a_damaged_model_file_is_bad_input_naming_it(model_file, tmp_path, damage):
    target = tmp_path / f"{damage}.pt"
    raw = model_file.read_bytes()
    if damage == "truncated":
        target.write_bytes(raw[: len(raw) // 2])
    elif damage == "garbage":
        target.write_bytes(np.random.default_rng(0).bytes(4096))
    elif damage == "empty":
        target.write_bytes(b"")
    elif damage == "code":
        # A pickle that would run code if it were loaded without weights_only.
        class Evil:
            def __reduce__(self):
                return (os.system, ("echo owned > " + str(tmp_path / "owned"),))

        torch.save({"format": "opalign", "payload": Evil()}, target)
    else:
        data = _payload(model_file)
        if damage == "not_opalign":
            data = {"weights": data["state"]}
        elif damage == "other_kind":
            data["kind"] = "training"
        elif damage == "bad_state":
            data["state"] = {"nothing": torch.zeros(3)}
        elif damage == "wrong_category_net":
            data["category"] = "basket"
        elif damage == "nan_weights":
            key = next(k for k, v in data["state"].items() if v.is_floating_point())
            data["state"][key] = torch.full_like(data["state"][key], float("nan"))
        torch.save(data, target)
    with pytest.raises(BadInputError) as err:
        OPAlignMethod.load(str(target))
    assert str(target) in str(err.value)
    assert not (tmp_path / "owned").exists()


def test_a_missing_model_file_is_bad_input(tmp_path):
    with pytest.raises(BadInputError, match="no such"):
        OPAlignMethod.load(str(tmp_path / "absent.pt"))
    with pytest.raises(BadInputError, match="directory"):
        OPAlignMethod.load(str(tmp_path))


@pytest.mark.parametrize("drop_strays", [True, False])
def test_the_shipped_suitcase_reads_a_scan_with_stray_returns_as_its_calibration_says(drop_strays):
    """5 % of the points moved off by 10 cm per coordinate (a sensor's stray returns), and a tenth
    of those a metre or more. Where the calibration drops strays, the network never samples the
    far ones, and parts and joint come out within a few degrees of the clean scan's; where it
    does not, predict samples plainly."""
    import dataclasses

    from opalign.data import sample_scan
    from opalign.data.io import read_scan
    from opalign.data.noise import add_stray_returns
    from opalign.data.normalise import sample_indices
    from opalign.eval.metrics import rotation_error_deg
    from opalign.methods.registry import load_model
    from opalign.inference.observe import observe

    method = load_model("opalign", "suitcase")
    method.calibration_ = dataclasses.replace(method.calibration_, drop_strays=drop_strays)
    points = read_scan(sample_scan("suitcase")).points
    clean = method.predict(points)
    for seed in (0, 1):
        rng = np.random.default_rng(seed)
        noisy = add_stray_returns(points.copy(), rng, 0.05, 0.1)
        far = rng.choice(len(points), len(points) // 200, replace=False)
        noisy[far] += rng.choice([-1.0, 1.0], (len(far), 3)) * rng.uniform(1.0, 2.0, (len(far), 3))
        rows = observe(method.net_, noisy, method.num_points_, method.seed_, drop_strays).rows
        if not drop_strays:
            np.testing.assert_array_equal(rows, sample_indices(len(noisy), method.num_points_, method.seed_))
            continue
        assert not np.isin(rows, far).any()
        pred = method.predict(noisy)
        R_clean, R_noisy = (np.stack([p.rotation for p in x.parts]) for x in (clean, pred))
        # Predict reads seeded samples: moving 5 % of the points moves a part by a few degrees
        # (one point left out already moves the laptop by 2.6 degrees in the median, docs/camera.md).
        assert rotation_error_deg(R_noisy, R_clean).max() < 6.0
        assert pred.joints[0].state == pytest.approx(clean.joints[0].state, abs=0.1)


def test_predict_samples_as_the_calibration_says(monkeypatch):
    """The model's calibration decides whether predict's sample goes through the stray filter."""
    import dataclasses

    from opalign.data import sample_scan
    from opalign.data.io import read_scan
    from opalign.data.strays import sample_without_strays
    from opalign.methods.registry import load_model
    from opalign.inference import observe as calibrate

    method = load_model("opalign", "suitcase")
    points = read_scan(sample_scan("suitcase")).points
    calls = []

    def spy(*args):
        calls.append(len(args[0]))
        return sample_without_strays(*args)

    monkeypatch.setattr(calibrate, "sample_without_strays", spy)
    for drop in (False, True):
        # One sample (the consensus over several is tested below).
        method.calibration_ = dataclasses.replace(method.calibration_, drop_strays=drop, consensus="one")
        method.predict(points)
        assert calls == ([len(points)] if drop else [])


@pytest.mark.parametrize("rule", ["one", "medoid", "cost"])
def test_predict_keeps_the_sample_prediction_its_consensus_rule_chooses(rule):
    """The shipped suitcase's sample scan (tens of thousands of points) under each rule: predict
    gives the prediction of :meth:`sample_predictions` that the rule chooses, the first sample's
    for "one", its total time the sum of its stages; a cloud no larger than a sample is read
    once, whatever the rule."""
    import dataclasses

    from opalign.data import sample_scan
    from opalign.data.io import read_scan
    from opalign.methods.registry import load_model
    from opalign.inference.consensus import SAMPLES, chosen_sample

    method = load_model("opalign", "suitcase")
    method.calibration_ = dataclasses.replace(method.calibration_, consensus=rule)
    points = read_scan(sample_scan("suitcase")).points
    candidates = method.sample_predictions(points, SAMPLES)
    assert len(candidates) == SAMPLES
    # The default stages run no articulation search, so the cost rule falls back to the medoid;
    # the samples still differ.
    assert all(cost is None for _, cost in candidates)
    assert len({pred.parts[0].rotation.tobytes() for pred, _ in candidates}) == SAMPLES
    rotations = np.stack([[p.rotation for p in pred.parts] for pred, _ in candidates])
    chosen = 0 if rule == "one" else chosen_sample(rule, rotations, [c for _, c in candidates])
    pred = method.predict(points)
    # predict runs one sample or a batch of three through the network: float32 rounding may
    # differ with the batch's size, by far less than the samples differ from each other.
    gaps = [max(np.abs(p.rotation - q.rotation).max() for p, q in zip(pred.parts, cand.parts))
            for cand, _ in candidates]
    assert int(np.argmin(gaps)) == chosen and gaps[chosen] < 1e-5 < min(np.delete(gaps, chosen))
    expected = candidates[chosen][0]
    np.testing.assert_array_equal(pred.segmentation, expected.segmentation)
    for got, want in zip(pred.parts + pred.joints, expected.parts + expected.joints):
        for key, value in vars(want).items():
            if isinstance(value, np.ndarray):
                np.testing.assert_allclose(getattr(got, key), value, atol=1e-5)
            else:
                assert getattr(got, key) == pytest.approx(value, abs=1e-5), key
    timing = pred.timing_ms
    assert timing["total"] == pytest.approx(sum(v for k, v in timing.items() if k != "total"))
    few = points[np.random.default_rng(0).choice(len(points), method.num_points_, replace=False)]
    assert len(method.sample_predictions(few, SAMPLES)) == 1
    assert method.predict(few).to_dict()["parts"] == method.sample_predictions(few, 1)[0][0].to_dict()["parts"]


def test_the_consensus_rule_is_set_on_the_loaded_model_and_checked():
    from opalign.methods.registry import load_model

    method = load_model("opalign", "washer")
    assert method.consensus == method.calibration_.consensus == "medoid"
    method.consensus = "cost"
    assert method.calibration_.consensus == "cost"
    with pytest.raises(BadInputError, match="vote"):
        method.consensus = "vote"
    with pytest.raises(NotFittedError):
        OPAlignMethod("washer").consensus = "one"

"""The training run: batches, determinism, resume, DDP with two CPU processes, GT only in calibration."""

import os
import socket

import numpy as np
import pytest
import torch

from opalign.errors import BadInputError
from opalign.calibrate import stages as calibrate_module
from opalign.train.config import RECIPE_LOSS, TrainConfig, recipe_net
from opalign.train.data import build_training_set, reduce_scan, step_batch, step_draws
from opalign.train.loop import train, train_on_set

pytestmark = pytest.mark.filterwarnings("ignore:calibration:RuntimeWarning")

# A network and run small enough for a few CPU seconds.
TINY = dict(iterations=4, batch_size=2, num_points=128, pool_points=256, time_limit_s=None,
            checkpoint_every=0, net=dict(num_centres=16, scales=(8,), recon_points=128,
                                         recon_hidden=(64,), backbone_widths=(32, 64)))


def tiny(**changes) -> TrainConfig:
    return TrainConfig("laptop", **{**TINY, **changes})


@pytest.fixture(scope="module")
def laptop_set(laptop_train):
    config = tiny()
    return build_training_set([reduce_scan(s, i, config) for i, s in enumerate(laptop_train)], config, "test")


def curve(result):
    return [h["total"] for h in result.history]


# ------------------------------------------------------------------ batches
def test_step_batch_is_the_rotated_jittered_normalised_pool_sample(laptop_set):
    config = tiny(batch_size=4, noise=1e-3)
    pools = laptop_set.pools
    batch = step_batch(pools, config, 7)
    draws = step_draws(config, 7, *pools.shape[:2])
    assert batch.shape == (4, 128, 3) and batch.dtype == np.float32
    for b in range(4):
        assert len(set(draws.rows[b].tolist())) == 128
        R = draws.R[b]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        # The obvious way, point by point.
        moved = np.array([R @ pools[draws.which[b], i] for i in draws.rows[b]]) + draws.noise[b]
        moved -= moved.mean(axis=0)
        moved *= 0.5 / np.mean([np.linalg.norm(p) for p in moved])
        np.testing.assert_allclose(batch[b], moved, atol=1e-6)
    np.testing.assert_allclose(batch.mean(axis=1), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(batch, axis=-1).mean(axis=1), 0.5, rtol=1e-5)
    np.testing.assert_array_equal(batch, step_batch(pools, config, 7))
    assert not np.array_equal(batch, step_batch(pools, config, 8))
    assert not np.array_equal(batch, step_batch(pools, config.replace(seed=1), 7))


def test_outliers_move_their_share_of_the_points_and_leave_the_other_draws_alone(laptop_set):
    pools = laptop_set.pools
    config = tiny(batch_size=8, noise=1e-3, outliers=0.0)
    plain = step_draws(config, 5, *pools.shape[:2])
    stray = step_draws(config.replace(outliers=0.2, outlier_spread=0.3), 5, *pools.shape[:2])
    for name in ("which", "rows", "R"):
        np.testing.assert_array_equal(getattr(stray, name), getattr(plain, name))
    moved = np.abs(stray.noise - plain.noise).max(axis=-1) > 0
    assert moved.mean() == pytest.approx(0.2, abs=0.05)
    np.testing.assert_array_equal(stray.noise[~moved], plain.noise[~moved])
    assert np.std(stray.noise[moved] - plain.noise[moved]) == pytest.approx(0.3, rel=0.1)
    with pytest.raises(BadInputError, match="outliers"):
        TrainConfig("laptop", outliers=1.5)
    # 3 % by default; a config recorded before the field existed trained without stray points.
    assert TrainConfig("laptop").outliers == 0.03
    older = {k: v for k, v in TrainConfig("laptop").to_dict().items() if k != "outliers"}
    assert TrainConfig.from_dict(older).outliers == 0.0
    assert TrainConfig.from_dict(TrainConfig("laptop").to_dict()) == TrainConfig("laptop")


def test_step_batch_slices_of_a_distributed_run_make_the_global_batch(laptop_set):
    config = tiny(batch_size=6)
    whole = step_batch(laptop_set.pools, config, 3)
    parts = [step_batch(laptop_set.pools, config, 3, rank=r, world=3) for r in range(3)]
    np.testing.assert_array_equal(np.concatenate(parts), whole)


def test_config_checks_its_fields():
    with pytest.raises(BadInputError, match="num_points"):
        TrainConfig("laptop", num_points=4096, pool_points=2048)
    with pytest.raises(BadInputError, match="batch_size"):
        TrainConfig("laptop", batch_size=0)
    with pytest.raises(BadInputError, match="unknown"):
        TrainConfig("laptop").replace(colour=True)
    assert TrainConfig("laptop").same_curve_as(TrainConfig("laptop", iterations=9)) == []
    assert TrainConfig("laptop").same_curve_as(TrainConfig("laptop", lr=1e-3)) == ["lr"]
    assert TrainConfig.from_dict(tiny().to_dict()) == tiny()


# ------------------------------------------------------------ determinism
def test_same_seed_gives_the_same_curve_and_another_seed_another(laptop_set):
    a = train_on_set(tiny(), laptop_set)
    b = train_on_set(tiny(), laptop_set)
    c = train_on_set(tiny(seed=1), laptop_set)
    assert len(curve(a)) == 4 and curve(a) == curve(b)
    for (k, va), vb in zip(a.net.state_dict().items(), b.net.state_dict().values()):
        assert torch.equal(va, vb), k
    assert curve(c) != curve(a)
    # Training changed the weights (the curve is not that of a frozen network).
    assert curve(a)[0] != curve(a)[-1]


def test_resume_continues_the_same_curve(laptop_set, tmp_path):
    ckpt = str(tmp_path / "run.train")
    straight = train_on_set(tiny(iterations=6), laptop_set)
    first = train_on_set(tiny(iterations=3, checkpoint_every=2), laptop_set, checkpoint=ckpt)
    assert first.steps == 3 and os.path.exists(ckpt)
    resumed = train_on_set(tiny(iterations=6), laptop_set, checkpoint=ckpt, resume=True)
    assert resumed.steps == 6
    assert curve(resumed) == curve(straight)
    for (k, va), vb in zip(straight.net.state_dict().items(), resumed.net.state_dict().values()):
        assert torch.equal(va, vb), k


def test_resume_refuses_another_run_and_a_broken_checkpoint(laptop_set, tmp_path):
    ckpt = str(tmp_path / "run.train")
    train_on_set(tiny(iterations=2), laptop_set, checkpoint=ckpt)
    with pytest.raises(BadInputError, match="differs from the checkpoint in lr"):
        train_on_set(tiny(iterations=3, lr=1e-3), laptop_set, checkpoint=ckpt, resume=True)
    with pytest.raises(BadInputError, match="no training checkpoint"):
        train_on_set(tiny(), laptop_set, checkpoint=str(tmp_path / "absent"), resume=True)
    broken = tmp_path / "broken.train"
    broken.write_bytes(open(ckpt, "rb").read()[:1000])
    with pytest.raises(BadInputError) as err:
        train_on_set(tiny(iterations=3), laptop_set, checkpoint=str(broken), resume=True)
    assert str(broken) in str(err.value)


def test_time_budget_stops_the_loop_early(laptop_set):
    result = train_on_set(tiny(iterations=1000, time_limit_s=1e-3), laptop_set)
    assert result.stopped_early and 1 <= result.steps < 1000
    assert result.calibration is not None


# --------------------------------------------------------------- ground truth
class GuardedGT:
    """A GroundTruth stand-in that lets its fields be read only while ``open`` is set."""

    open = False
    reads = 0

    def __init__(self, gt):
        object.__setattr__(self, "_gt", gt)

    def __getattr__(self, name):
        if not GuardedGT.open:
            raise AssertionError(f"ground truth field {name!r} read outside the calibration")
        GuardedGT.reads += 1
        return getattr(object.__getattribute__(self, "_gt"), name)


def test_ground_truth_is_read_only_by_the_calibration(laptop_train, monkeypatch):
    import dataclasses

    scans = [dataclasses.replace(s, gt=GuardedGT(s.gt)) for s in laptop_train]
    original = calibrate_module.calibrate_net
    calls = []

    def guarded(*args, **kwargs):
        calls.append(1)
        GuardedGT.open = True
        try:
            return original(*args, **kwargs)
        finally:
            GuardedGT.open = False

    monkeypatch.setattr(calibrate_module, "calibrate_net", guarded)
    config = tiny()
    data = build_training_set([reduce_scan(s, i, config) for i, s in enumerate(scans)], config, "guarded")
    result = train_on_set(config, data)
    assert calls == [1] and GuardedGT.reads > 0
    assert result.calibration.net_labels.shape == (2,)


def test_scans_without_ground_truth_train_a_model_of_the_learned_frame(laptop_train):
    """No GT at all: the model keeps the network's own frame and labels, names its parts part0,
    part1, and its record says no labelled scan was read; a scan of another category fails."""
    import dataclasses

    from opalign.methods.opalign import OPAlignMethod

    config = tiny()
    bare = [reduce_scan(dataclasses.replace(s, gt=None), i, config) for i, s in enumerate(laptop_train[:3])]
    result = train_on_set(config, build_training_set(bare, config, "bare"))
    assert result.calibration.learned_frame and result.calibration.labelled_scans == 0
    method = OPAlignMethod.from_training(result)
    assert method.record["calibration"] == {"labelled_scans": 0, "stages": "default", "config": {}}
    scan = laptop_train[0]
    pred = method.predict(scan.points)
    assert [p.name for p in pred.parts] == ["part0", "part1"]
    obs = method._sample_runs(scan.points, 1)[0].obs
    R_part, t_part = obs.norm.pose_from_norm(obs.estimate.R_cam_part, obs.estimate.t_cam_part)
    np.testing.assert_allclose(np.stack([p.rotation for p in pred.parts]), R_part, atol=1e-9)
    np.testing.assert_allclose(np.stack([p.translation for p in pred.parts]), t_part, atol=1e-9)
    other = dataclasses.replace(laptop_train[0], category="oven", path="x.npz")
    with pytest.raises(BadInputError, match="x.npz"):
        reduce_scan(other, 0, config)


# ------------------------------------------------------------------- DDP
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_worker(rank: int, world: int, port: int, data_dir: str, out_dir: str, config_dict: dict):
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank),
                      WORLD_SIZE=str(world), LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    result = train(TrainConfig.from_dict(config_dict), data_dir=data_dir)
    torch.save({"state": result.net.state_dict(), "curve": curve(result), "steps": result.steps,
                "world": result.world, "calibrated": result.calibration is not None},
               os.path.join(out_dir, f"rank{rank}.pt"))


def test_two_cpu_processes_train_one_network(laptop_test_dir, tmp_path):
    import torch.multiprocessing as mp

    config = tiny(iterations=3, batch_size=4)
    mp.spawn(_ddp_worker, args=(2, _free_port(), str(laptop_test_dir), str(tmp_path), config.to_dict()),
             nprocs=2, join=True)
    ranks = [torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in range(2)]
    assert [r["steps"] for r in ranks] == [3, 3] and [r["world"] for r in ranks] == [2, 2]
    assert [r["calibrated"] for r in ranks] == [True, False]
    for key, value in ranks[0]["state"].items():
        assert torch.equal(value, ranks[1]["state"][key]), key
    # Each process saw its own half of the batch: the losses differ, the weights do not.
    assert ranks[0]["curve"] != ranks[1]["curve"]
    untrained = tiny()
    from opalign.nn import NetConfig, OPAlignNet

    torch.manual_seed(untrained.seed)
    fresh = OPAlignNet(NetConfig.for_category("laptop", **untrained.net)).state_dict()
    changed = [k for k, v in ranks[0]["state"].items() if v.is_floating_point() and not torch.equal(v, fresh[k])]
    assert changed


def test_the_train_command_under_torchrun_writes_a_model_and_resumes(laptop_test_dir, tmp_path):
    """`torchrun --nproc_per_node 2 opalign train ...` (gloo on CPU), then `--resume` longer."""
    import subprocess
    import sys
    from pathlib import Path

    from opalign.methods.opalign import OPAlignMethod

    bin_dir = Path(sys.executable).parent
    out = tmp_path / "laptop.pt"
    config = tmp_path / "config.json"
    config.write_text('{"loss": {"off": ["regJ"]}, "net": {"part_hidden": 16}, "num_points": 512}')
    common = ["--category", "laptop", "--data", str(laptop_test_dir), "--batch", "2", "--out", str(out),
              "--threads", "1", "--checkpoint-every", "1", "--config", str(config)]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    run = subprocess.run([str(bin_dir / "torchrun"), "--nproc_per_node", "2", "--master_port", str(_free_port()),
                          str(bin_dir / "opalign"), "train", "--iterations", "2", *common],
                         capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    first = OPAlignMethod.load(str(out))
    assert first.record["steps"] == 2 and first.record["processes"] == 2
    saved = first.record["config"]
    # --config's loss and net fields join the default recipe's; the options win over the rest.
    assert saved["loss"] == {**RECIPE_LOSS, "off": ["regJ"]} and saved["net"] == {**recipe_net(saved["category"]), "part_hidden": 16}
    assert saved["num_points"] == 512 and saved["batch_size"] == 2
    assert first.net_.config.part_centre_logits is True and first.net_.config.part_hidden == 16
    assert (tmp_path / "laptop.pt.train").exists()
    again = subprocess.run([str(bin_dir / "opalign"), "train", "--iterations", "3", "--resume", *common],
                           capture_output=True, text=True, env=env, timeout=600)
    assert again.returncode == 0, again.stderr[-2000:]
    assert OPAlignMethod.load(str(out)).record["steps"] == 3

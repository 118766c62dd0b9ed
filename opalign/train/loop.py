"""The training run: data, the self-supervised loop, checkpoints, resume, DDP, calibration.

    from opalign.train.config import TrainConfig
    from opalign.train.loop import train_model
    result = train_model(TrainConfig("laptop"), "laptop.pt")

Steps (OP-Align sec. 3-4; DESIGN.md): preload the training scans as point pools (generated in
memory when no folder is given); set Y_base from the first training cloud; per step, a global
batch that is a pure function of (seed, step) (:func:`opalign.train.data.step_batch`), the
losses of :func:`opalign.train.losses.total_loss`, one Adam step at the halving learning rate
of :meth:`TrainConfig.lr_at`; then the calibration (:mod:`opalign.calibrate`), the only
step that reads GT. Everything but the calibration sees points only.

Same seed, same curve: weights start from ``torch.manual_seed(seed)``, batches from
``(seed, step)``, and a training checkpoint holds the weights, buffers (normalisation statistics,
assignment counts), Adam's state and the step, so a resumed run continues the curve it left.

Distributed: started by ``torchrun`` (environment ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``,
``MASTER_ADDR``, ``MASTER_PORT``), :func:`train` joins a process group (gloo on CPU, NCCL on
CUDA), each process generates or reads its share of the scans and they exchange pools, and each
trains on its slice of the same global batch under DistributedDataParallel (gradients averaged,
so the step equals the single-process one up to normalisation statistics, which are per
process). Only rank 0 writes checkpoints and the model, and calibrates.

UI-free: progress goes to one ``progress(phase, done, total, info)`` callable (phases "data",
"train", "calibrate"); ``info`` holds the loss terms and learning rate in "train".
"""

from __future__ import annotations

import os
import time
import warnings

import numpy as np
from dataclasses import dataclass, field
from typing import Callable


from .. import __version__
from ..errors import BadInputError
from .config import TrainConfig
from .data import (
    TrainingSet,
    build_training_set,
    count_folder_scans,
    data_source,
    folder_scans,
    generated_scans,
    reduce_scan,
    step_inputs,
    template_cloud,
)
from .agreement import frame_agreement
from .losses import LossConfig, total_loss
from ..calibrate import calibrate_stages, calibration_config
from ..calibrate.records import calibration_records
from ..checkpoint import load_checkpoint, save_checkpoint
from ..inference.model_file import Model, save_model
from ..nn import NetConfig, OPAlignNet

Progress = Callable[[str, int, int, dict], None]

# Seconds per calibration scan that the time budget keeps back for the calibration: a prediction
# and the part template's eight builds, each cross-validated (opalign.calibrate), took 1.7
# to 5.0 s per scan on one core of the 2-core machine (the suitcase's 874 s to the basket's 2,480
# for 500 scans). Where they take longer, the calibration leaves out the builds that would pass
# the budget's end (its deadline).
_CALIBRATION_S_PER_SCAN = 3.0
_CALIBRATION_S_FIXED = 10.0


@dataclass
class TrainResult:
    """What :func:`train` made.

    net: the trained :class:`opalign.nn.OPAlignNet` (eval mode); calibration: the
    :class:`opalign.inference.calibration.NetCalibration` (None on ranks other than 0); history: per
    step, the loss terms and "lr"; steps: steps done in all (resumed ones included);
    stopped_early: the time budget ended the loop before ``config.iterations``; seconds: wall
    time of "data", "train", "calibrate" and "total" in this process; source: the data's
    description; rank / world: this process in a distributed run.
    """

    config: TrainConfig
    net: object
    calibration: object
    history: list[dict]
    steps: int
    stopped_early: bool
    seconds: dict = field(default_factory=dict)
    source: str = ""
    rank: int = 0
    world: int = 1


def training_checkpoint_path(out: str | os.PathLike) -> str:
    """Where a run writing the model ``out`` keeps its training state: ``<out>.train``."""
    return os.fspath(out) + ".train"


def _setup_distributed(device: str) -> tuple[int, int, "torch.device", bool]:
    """(rank, world, device, whether this call created the process group)."""
    import torch
    import torch.distributed as dist

    if device not in ("cpu", "cuda"):
        raise BadInputError(f"device must be 'cpu' or 'cuda', got {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        raise BadInputError("--device cuda: this torch sees no CUDA device")
    world = int(os.environ.get("WORLD_SIZE", "1"))
    created = False
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device == "cuda" else "gloo")
        created = True
    rank = dist.get_rank() if dist.is_initialized() else 0
    world = dist.get_world_size() if dist.is_initialized() else 1
    if device == "cuda":
        local = int(os.environ.get("LOCAL_RANK", "0"))
        torch.cuda.set_device(local)
        return rank, world, torch.device("cuda", local), created
    return rank, world, torch.device("cpu"), created


def _check_run(config: TrainConfig, world: int, checkpoint: str | None, resume: bool) -> None:
    """The run's batch divides over its processes, and a resumed run has its checkpoint."""
    if config.batch_size % world:
        raise BadInputError(f"batch size {config.batch_size} does not divide over {world} processes")
    if resume and (checkpoint is None or not os.path.exists(checkpoint)):
        raise BadInputError("no training checkpoint to resume from", checkpoint)


def load_training_set(config: TrainConfig, data_dir: str | os.PathLike | None = None, workers: int = 1,
                      rank: int = 0, world: int = 1, progress: Progress | None = None) -> TrainingSet:
    """The training set of ``config``: the scans of ``data_dir``, or generated from the config
    when None, reduced to pools. In a run of ``world`` processes each reads its share and the
    shares are gathered, so every process returns the whole set."""
    if data_dir is not None:
        total = count_folder_scans(data_dir)
        shares = folder_scans(data_dir, rank, world)
    else:
        total = config.num_scans
        shares = generated_scans(config, workers=workers, rank=rank, world=world)
    reduced = []
    for index, scan in shares:
        reduced.append((index, reduce_scan(scan, index, config)))
        if progress is not None:
            progress("data", len(reduced) * world, total, {})
    if world > 1:
        import torch.distributed as dist

        gathered = [None] * world
        dist.all_gather_object(gathered, reduced)
        reduced = [item for share in gathered for item in share]
    reduced.sort(key=lambda item: item[0])
    return build_training_set([r for _, r in reduced], config, data_source(config, data_dir))


def _training_state(config: TrainConfig, net, optimizer, step: int, history: list, elapsed: float) -> dict:
    return {"config": config.to_dict(), "step": step, "net_config": net.config.to_dict(),
            "state": net.state_dict(), "optimizer": optimizer.state_dict(), "history": history,
            "elapsed_s": elapsed}


def _resume(path: str, config: TrainConfig, net, optimizer) -> tuple[int, list, float]:
    """Load a training checkpoint into ``net`` and ``optimizer``: (step, history, elapsed_s)."""

    data = load_checkpoint(path, "training", ("config", "step", "state", "optimizer", "history"))
    try:
        saved = TrainConfig.from_dict(data["config"])
    except (BadInputError, TypeError) as err:
        raise BadInputError(f"training checkpoint holds an unusable config ({err})", path) from None
    differ = config.same_curve_as(saved)
    if differ:
        raise BadInputError(f"cannot resume: the run differs from the checkpoint in {', '.join(differ)}", path)
    try:
        net.load_state_dict(data["state"])
        optimizer.load_state_dict(data["optimizer"])
    except (RuntimeError, ValueError, KeyError) as err:
        raise BadInputError(f"training checkpoint does not fit this network ({err})", path) from None
    return int(data["step"]), list(data["history"]), float(data.get("elapsed_s", 0.0))


def _stop_now(rank_wants_stop: bool, world: int, device) -> bool:
    """Every process stops when any wants to (a collective decision under DDP)."""
    if world == 1:
        return rank_wants_stop
    import torch
    import torch.distributed as dist

    flag = torch.tensor([1.0 if rank_wants_stop else 0.0], device=device)
    dist.all_reduce(flag, op=dist.ReduceOp.MAX)
    return bool(flag.item() > 0)


def train(config: TrainConfig, data_dir: str | os.PathLike | None = None, checkpoint: str | None = None,
          resume: bool = False, device: str = "cpu", progress: Progress | None = None,
          workers: int = 1) -> TrainResult:
    """Train and calibrate the network of ``config`` (module docstring); returns the result.

    data_dir: a folder of scan files (SPEC section 2), or None to generate ``config.num_scans``
    scans in memory (``workers`` processes). checkpoint: the training-state file written every
    ``config.checkpoint_every`` steps and at the end (None: never); resume: continue from it
    (it must exist and match ``config`` but for the run's length). device: "cpu" or "cuda".
    Joins (and leaves) a process group when started by torchrun.
    """
    start = time.monotonic()
    rank, world, dev, created = _setup_distributed(device)
    try:
        _check_run(config, world, checkpoint, resume)
        data = load_training_set(config, data_dir, workers, rank, world, progress)
        return train_on_set(config, data, checkpoint, resume, device, progress, _start=start)
    finally:
        if created:
            import torch.distributed as dist

            # Every process leaves together: gloo aborts a process whose peer tears the group
            # down under it ("terminate called without an active exception", about one run in
            # four on 2 cores once the calibration took a second).
            dist.barrier()
            dist.destroy_process_group()


def train_on_set(config: TrainConfig, data: TrainingSet, checkpoint: str | None = None, resume: bool = False,
                 device: str = "cpu", progress: Progress | None = None, _start: float | None = None,
                 watch: Callable[[object, int], None] | None = None) -> TrainResult:
    """The loop and the calibration of :func:`train` on a loaded :class:`TrainingSet` (in a
    process group if one is initialised: every process must pass the same set).

    watch(net, step), when given, is called after every optimiser step with the network (in
    training mode; a watcher that switches it to eval mode must switch it back) and the number
    of steps done: the door for diagnostics such as scripts/diagnose_training.py.
    """
    import torch
    import torch.distributed as dist


    start = time.monotonic() if _start is None else _start
    data_s = time.monotonic() - start
    rank, world, dev, _ = _setup_distributed(device)
    _check_run(config, world, checkpoint, resume)
    loss_config = LossConfig.from_dict(config.loss)
    torch.manual_seed(config.seed)
    net = OPAlignNet(NetConfig.for_category(config.category, **config.net))
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr)
    step, history, elapsed_before = 0, [], 0.0
    if resume:
        step, history, elapsed_before = _resume(checkpoint, config, net, optimizer)
    else:
        prior = net.config.up_cone_deg is not None or net.config.view_cone_deg is not None
        first_cues = data.cues[0] if prior and data.cues is not None else None
        net.init_template_(torch.from_numpy(template_cloud(data.pools, config, first_cues)))
    net.to(dev)
    _optimizer_to(optimizer, dev)
    net.train()
    model = net
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel

        model = DistributedDataParallel(net, device_ids=[dev.index] if dev.type == "cuda" else None)

    def save_state():
        save_checkpoint(checkpoint, "training", _training_state(
            config, net, optimizer, step, history, elapsed_before + time.monotonic() - start))

    train_start = time.monotonic()
    reserve = _CALIBRATION_S_FIXED + _CALIBRATION_S_PER_SCAN * len(data.calibration)
    stopped_early, first_step = False, step
    while step < config.iterations:
        if config.time_limit_s is not None and step > first_step:
            per_step = (time.monotonic() - train_start) / (step - first_step)
            late = time.monotonic() - start + per_step + reserve > config.time_limit_s
            if _stop_now(late, world, dev):
                stopped_early = True
                break
        lr = config.lr_at(step)
        for group in optimizer.param_groups:
            group["lr"] = lr
        clouds, turned = step_inputs(data.pools, data.cues, config, step, rank, world)
        x = torch.from_numpy(clouds).to(dev)
        cues = None if turned is None else torch.from_numpy(turned).to(dev)
        out = model(x, cues=cues)
        loss, terms = total_loss(out, loss_config)
        terms.update(frame_agreement(out.R_canon_cam.detach().cpu().numpy(), None if cues is None else cues.cpu().numpy()))
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        step += 1
        terms["lr"] = lr
        history.append(terms)
        if progress is not None:
            progress("train", step, config.iterations, terms)
        if watch is not None:
            watch(net, step)
        if rank == 0 and checkpoint is not None and config.checkpoint_every and step % config.checkpoint_every == 0:
            save_state()
    if stopped_early:
        warnings.warn(f"training stopped after {step} of {config.iterations} steps: the time budget "
                      f"of {config.time_limit_s:.0f} s would be overrun", RuntimeWarning, stacklevel=2)
    if world > 1:
        # Buffers (normalisation statistics, assignment counts) change in each forward pass;
        # rank 0's become everyone's, so every process ends with one network.
        for buffer in net.buffers():
            dist.broadcast(buffer, 0)
    train_s = time.monotonic() - train_start
    net.eval()
    calibration, calibrate_s = None, 0.0
    if rank == 0:
        if checkpoint is not None:
            save_state()
        t0 = time.monotonic()
        done = [0]

        def tick():
            done[0] += 1
            if progress is not None:
                progress("calibrate", done[0], len(data.calibration), {})

        # The budget's end, less the model's writing: the calibration leaves out the part
        # template's builds that would run past it.
        deadline = None if config.time_limit_s is None else start + config.time_limit_s - _CALIBRATION_S_FIXED
        calibration = calibrate_stages(net, data.calibration, config.category, config.num_points,
                                       config.calibration_stages, PREDICT_SEED, on_scan=tick, deadline=deadline,
                                       config=calibration_config(config.calibration))
        calibrate_s = time.monotonic() - t0
    # The other ranks wait for rank 0's calibration only when they leave the group (:func:`train`):
    # reading at most ``calibration_scans`` labelled scans (20 by default) it ends well within the
    # group's timeout (gloo's 30 minutes, NCCL's 10); 0.1's calibration of 500 scans did not.
    seconds = {"data": data_s, "train": train_s, "calibrate": calibrate_s,
               "total": time.monotonic() - start, "before_resume": elapsed_before}
    return TrainResult(config, net, calibration, history, step, stopped_early, seconds, data.source, rank, world)


#: The seed of the predict sampling, which the calibration reproduces (with as many points as
#: training fed the network).
PREDICT_SEED = 0


def _optimizer_to(optimizer, device) -> None:
    """Move a loaded optimizer state to ``device`` (resumed CPU state for a CUDA run)."""
    for state in optimizer.state.values():
        for key, value in state.items():
            if hasattr(value, "to") and key != "step":
                state[key] = value.to(device)


def train_model(config: TrainConfig, out: str | os.PathLike, data_dir: str | os.PathLike | None = None,
                resume: bool = False, device: str = "cpu", progress: Progress | None = None,
                workers: int = 1, record: dict | None = None, checkpoint: str | None = None) -> TrainResult:
    """:func:`train`, then (rank 0) the calibrated model written to ``out`` atomically.

    The training state goes to ``checkpoint`` (default :func:`training_checkpoint_path`,
    ``<out>.train``), from which ``resume`` continues. ``record`` (e.g. the command line) is
    stored in the model's record with the run's seed, data, steps, wall time and final losses.
    """
    out = os.fspath(out)
    if not os.path.isdir(os.path.dirname(os.path.abspath(out))):
        raise BadInputError("the folder to write into does not exist", out)
    checkpoint = training_checkpoint_path(out) if checkpoint is None else os.fspath(checkpoint)
    result = train(config, data_dir, checkpoint, resume, device, progress, workers)
    if result.rank == 0:
        result.net.eval()
        save_model(out, Model(config.category, result.net, result.calibration, config.num_points, PREDICT_SEED,
                              run_record(result, record)))
    return result


def run_record(result: TrainResult, extra: dict | None = None) -> dict:
    """The model's record of how it was made (JSON-able)."""
    final = result.history[-1] if result.history else {}
    return {
        **(extra or {}),
        "opalign_version": __version__,
        "category": result.config.category,
        "seed": result.config.seed,
        "data": result.source,
        "iterations": result.config.iterations,
        "steps": result.steps,
        "stopped_early": result.stopped_early,
        "processes": result.world,
        "wall_time_s": {k: round(v, 1) for k, v in result.seconds.items()},
        "final_loss": {k: float(v) for k, v in final.items()},
        "config": result.config.to_dict(),
        "calibration_direction_error_deg": (
            None if result.calibration is None
            else [float(v) if v == v else None for v in result.calibration.direction_error_deg]),
        "calibration": None if result.calibration is None else {
            "labelled_scans": result.calibration.labelled_scans, "stages": result.config.calibration_stages,
            "config": calibration_config(result.config.calibration).overrides()},
        "frame_agreement": _final_agreement(result.history),
        **calibration_records(result.calibration),
    }


def _final_agreement(history: list[dict], window: int = 100) -> dict | None:
    """The mean frame agreement (:mod:`opalign.train.agreement`) over the last ``window`` steps,
    or None where training read no cues."""
    last = [h for h in history[-window:] if "agree_up" in h or "agree_view" in h]
    if not last:
        return None
    keys = sorted({k for h in last for k in h if k.startswith("agree_")})
    return {k: round(float(np.mean([h[k] for h in last if k in h])), 3) for k in keys} | {"steps": len(last)}


__all__ = ["PREDICT_SEED", "TrainResult", "load_training_set", "run_record", "train",
           "train_model", "train_on_set", "training_checkpoint_path"]

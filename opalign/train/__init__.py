"""Self-supervised training of the OP-Align network: it reads no labels.

Modules: :mod:`.losses` (the paper's losses), :mod:`.config` (the run's settings),
:mod:`.data` (point pools, sensor cues and per-step batches), :mod:`.agreement` (the label-free
frame-consistency signal), :mod:`.loop` (the loop, checkpoints, resume, DDP). The loop ends
by handing at most ``calibration_scans`` labelled scans to :mod:`opalign.calibrate`. Only the
losses are imported here; the rest load on use.
"""

from .losses import TERMS, LossConfig, loss_terms, total_loss

__all__ = ["TERMS", "LossConfig", "loss_terms", "total_loss"]

"""Settings of the two parallel runtimes, torch's and numba's: for a process, and around small work.

One prediction is a few hundred small torch operations and numba kernels on 1024 points. With
the passive OpenMP waiting that :func:`quiet_runtime` asks for,
every parallel region first wakes its sleeping worker, which costs more than the region saves at
this size: on the 2-core machine one prediction took 27-30 ms with 2 threads each and 20-23 ms
with 1 (``opalign bench predict``; spin-waiting instead would be faster on an idle machine and 6x
slower beside one busy process).
"""

from __future__ import annotations

import contextlib
import os
import warnings
from typing import Iterator


def quiet_runtime() -> None:
    """Settings the command line makes for its process, before torch or numba loads.

    OpenMP's default spin-waiting makes parallel kernels 10-60x slower as soon as another busy
    process shares the cores (1024 x 1024 nearest neighbour on 2 cores: 0.13 ms idle, 8-16 ms
    beside other jobs, 0.2-0.3 ms there with passive waiting); a setting of the user's own wins.
    Numba probes TBB before OpenMP, and an old TBB makes it warn at the first parallel call,
    though it then runs fine on OpenMP: nothing for a user to act on. A library import changes
    neither; a script may call this first.
    """
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    warnings.filterwarnings("ignore", message="The TBB threading layer requires TBB version")


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """Run the block with 1 torch thread and 1 numba thread; the caller's settings are restored
    afterwards, also when the block raises."""
    # Imported here: quiet_runtime must run before either loads.
    import numba
    import torch

    torch_threads, numba_threads = torch.get_num_threads(), numba.get_num_threads()
    torch.set_num_threads(1)
    numba.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(torch_threads)
        numba.set_num_threads(numba_threads)

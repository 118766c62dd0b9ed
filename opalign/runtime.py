"""Thread settings of the two parallel runtimes, torch's and numba's, around small work.

One prediction is a few hundred small torch operations and numba kernels on 1024 points. With
the passive OpenMP waiting that ``import opalign`` asks for (see the package's ``__init__``),
every parallel region first wakes its sleeping worker, which costs more than the region saves at
this size: on the 2-core machine one prediction took 27-30 ms with 2 threads each and 20-23 ms
with 1 (``opalign bench predict``; spin-waiting instead would be faster on an idle machine and 6x
slower beside one busy process).
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import numba
import torch


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """Run the block with 1 torch thread and 1 numba thread; the caller's settings are restored
    afterwards, also when the block raises."""
    torch_threads, numba_threads = torch.get_num_threads(), numba.get_num_threads()
    torch.set_num_threads(1)
    numba.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(torch_threads)
        numba.set_num_threads(numba_threads)

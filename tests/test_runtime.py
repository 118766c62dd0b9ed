"""single_threaded runs its block on one torch and one numba thread and restores the caller's."""

import contextlib

import numba
import pytest
import torch

from opalign.runtime import single_threaded


@pytest.mark.parametrize("raises", [False, True])
def test_single_threaded_restores_the_callers_settings(raises):
    before = torch.get_num_threads(), numba.get_num_threads()
    torch.set_num_threads(2)
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    outer = torch.get_num_threads(), numba.get_num_threads()
    try:
        with pytest.raises(RuntimeError) if raises else contextlib.nullcontext():
            with single_threaded():
                assert (torch.get_num_threads(), numba.get_num_threads()) == (1, 1)
                if raises:
                    raise RuntimeError("inside")
        assert (torch.get_num_threads(), numba.get_num_threads()) == outer
    finally:
        torch.set_num_threads(before[0])
        numba.set_num_threads(before[1])


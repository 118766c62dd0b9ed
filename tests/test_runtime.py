"""The runtime settings: single_threaded around small work, quiet_runtime for a process, and
none at all on import."""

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



def _in_fresh_python(code: str, **env) -> str:
    import os
    import subprocess
    import sys

    environ = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"} | env
    return subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True, text=True,
                          check=True).stdout.strip()


def test_importing_opalign_changes_no_process_wide_state():
    # The libraries opalign uses add filters of their own when they load: load them first.
    code = ("import os, warnings, numpy, scipy.special, numba, torch, sklearn.linear_model, open3d; "
            "before = list(warnings.filters); "
            "import opalign, opalign.kernels, opalign.methods.opalign, opalign.methods.icp; "
            "print(os.environ.get('OMP_WAIT_POLICY'), warnings.filters == before)")
    assert _in_fresh_python(code) == "None True"


def test_quiet_runtime_asks_for_passive_waiting_unless_the_user_chose():
    code = "import os; from opalign.runtime import quiet_runtime; quiet_runtime(); print(os.environ['OMP_WAIT_POLICY'])"
    assert _in_fresh_python(code) == "PASSIVE"
    assert _in_fresh_python(code, OMP_WAIT_POLICY="ACTIVE") == "ACTIVE"

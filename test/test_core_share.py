"""Worker processes share the cores (packing_sim.core_share): one OpenMP thread pool per core, not per process."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from packing_sim import core_share
from packing_sim.core_share import share_cores, threads_per_worker


@pytest.mark.parametrize(("cores", "workers", "threads"), [(2, 1, None), (2, 2, 1), (2, 3, 1), (8, 2, 4), (16, 3, 5)])
def test_each_worker_gets_its_share_of_the_cores(monkeypatch, cores, workers, threads):
    monkeypatch.setattr(core_share, "usable_cores", lambda: cores)
    assert threads_per_worker(workers) == threads


def test_share_cores_sets_the_openmp_threads_and_keeps_a_users_setting(monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.delitem(sys.modules, "torch", raising=False)  # leave this process's torch threads alone
    share_cores(None)
    assert "OMP_NUM_THREADS" not in os.environ
    share_cores(3)
    assert os.environ["OMP_NUM_THREADS"] == "3"
    monkeypatch.setenv("OMP_NUM_THREADS", "7")
    share_cores(1)
    assert os.environ["OMP_NUM_THREADS"] == "7"


@pytest.mark.parametrize("torch_first", [False, True])
def test_torch_runs_with_the_share_whether_loaded_before_or_after(torch_first):
    load = "import torch\n"
    share = "from packing_sim.core_share import share_cores\nshare_cores(1)\n"
    code = (load + share if torch_first else share + load) + "print(torch.get_num_threads())\n"
    env = {key: value for key, value in os.environ.items() if key != "OMP_NUM_THREADS"}
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "1"

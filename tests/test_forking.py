"""The learner's forked worker pool (vision_artic.learning.forking)."""

from __future__ import annotations

import multiprocessing as mp
import os

import pytest

from vision_artic.learning import forking


def _square_and_pid(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def _processes_in_daemon(_: int) -> int:
    return forking.forked_processes(2)


def test_pool_maps_in_order_over_forked_workers():
    if not forking.fork_workers():
        pytest.skip("workers are not forked on this platform")
    with forking.ForkedPool(2) as pool:
        out = pool.map(_square_and_pid, list(range(8)))
    assert [v for v, _ in out] == [x * x for x in range(8)]
    assert os.getpid() not in {pid for _, pid in out}


def test_one_process_or_one_item_runs_here():
    for n, items in ((1, [1, 2, 3]), (2, [4])):
        out = forking.ForkedPool(n).map(_square_and_pid, items)
        assert out == [(x * x, os.getpid()) for x in items]


def test_no_workers_inside_a_daemonic_process():
    if not forking.fork_workers():
        pytest.skip("workers are not forked on this platform")
    assert forking.forked_processes(2) == 2
    assert forking.forked_processes(1) == 1
    with mp.get_context("fork").Pool(1) as pool:  # its workers are daemonic
        assert pool.map(_processes_in_daemon, [0]) == [1]

"""phev_core.processes: a thread pool that unwinds (Ctrl-C, SIGTERM, an error) drops its
queued jobs and stops the running ones at their next check instead of waiting for them."""

import time

import pytest

from phev_core.processes import Stopped, check_stopping, worker_threads


def test_an_unwinding_pool_stops_its_queued_and_running_jobs():
    started = []

    def job(index):
        started.append(index)
        for _ in range(200):                      # 10 s unless stopped
            check_stopping()
            time.sleep(0.05)
        return index

    began = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with worker_threads(2) as pool:
            futures = [pool.submit(job, i) for i in range(6)]
            time.sleep(0.3)
            raise KeyboardInterrupt
    assert time.monotonic() - began < 5.0         # the six jobs would take 30 s on two threads
    assert sorted(started) == [0, 1]              # the four queued never started
    assert all(isinstance(f.exception(), Stopped) for f in futures[:2])
    assert all(f.cancelled() for f in futures[2:])
    check_stopping()                              # cleared: a later pool runs its jobs
    with worker_threads(2) as pool:
        assert list(pool.map(lambda x: 2 * x, [1, 2, 3])) == [2, 4, 6]


def test_a_pool_that_ends_normally_waits_for_its_jobs():
    with worker_threads(2) as pool:
        futures = [pool.submit(lambda: (time.sleep(0.1), check_stopping(), 'done')[2]) for _ in range(4)]
    assert [f.result() for f in futures] == ['done'] * 4

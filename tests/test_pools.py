"""The process pools' stop: batch/executors.terminate_pool (Ctrl-C's abort of the local pool
and of the lockstep executor's writers)."""

from __future__ import annotations

import time

from avic.batch.executors import process_pool, terminate_pool


def test_terminate_pool_stops_a_worker_in_the_middle_of_a_long_task() -> None:
    pool = process_pool(1, preload=[])
    fut = pool.submit(time.sleep, 60.0)  # a job that would outlive the test
    t0 = time.monotonic()
    while not fut.running() and time.monotonic() - t0 < 30.0:
        time.sleep(0.01)
    procs = list(pool._processes.values())
    assert len(procs) == 1
    assert procs[0].is_alive()
    t1 = time.monotonic()
    terminate_pool(pool)
    # terminated and joined, not left to finish its 60 s sleep
    assert not any(p.is_alive() for p in procs)
    assert time.monotonic() - t1 < 15.0

"""A sweep's worker processes exit with their parent: a parent killed with SIGKILL (no
cleanup of its own runs) leaves no worker computing for nobody."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

# Processes and wall-clock waits: run alone, as the pty tests are (make test).
pytestmark = pytest.mark.realtime


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ", 1)[1][0] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False


def test_workers_exit_when_the_sweep_is_killed():
    script = textwrap.dedent(
        """
        import os, time
        from biobalance.experiments.sweep.executors import worker_pool

        if __name__ == "__main__":
            pool = worker_pool(2)
            futs = [pool.submit(time.sleep, 120) for _ in range(2)]
            pids = []
            while len(pids) < 2:
                pids = list(pool._processes)
                time.sleep(0.05)
            print(" ".join(map(str, pids)), flush=True)
            time.sleep(120)
        """
    )
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        workers = [int(x) for x in parent.stdout.readline().split()]
        assert len(workers) == 2 and all(_alive(w) for w in workers)
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        t_end = time.monotonic() + 10
        while any(_alive(w) for w in workers) and time.monotonic() < t_end:
            time.sleep(0.1)
        left = [w for w in workers if _alive(w)]
    finally:
        if parent.poll() is None:
            parent.kill()
    for w in left:  # the test's own clean-up: the workers it made
        os.kill(w, signal.SIGKILL)
    assert not left, f"workers {left} outlived their killed parent"

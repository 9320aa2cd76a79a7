"""Work taken in turn by threads: every item once, and an error or Ctrl-C stops the threads
after the items they are on, not after the whole batch."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
import time

import pytest

import dipolarnav as dn
from dipolarnav.engines import _block
from dipolarnav.engines._threads import take_in_turn


@pytest.mark.parametrize("workers", [1, 2, 5])
@pytest.mark.parametrize("count", [0, 1, 7, 100])
def test_every_item_once(workers, count):
    seen = []
    lock = threading.Lock()

    def work(k):
        with lock:
            seen.append(k)

    take_in_turn(count, work, workers)
    assert sorted(seen) == list(range(count))


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_an_error_in_one_item_stops_the_others_after_their_item(workers):
    started = []

    def work(k):
        started.append(k)
        time.sleep(0.005)
        if k == 3:
            raise ValueError("item 3")

    with pytest.raises(ValueError, match="item 3"):
        take_in_turn(200, work, workers)
    # Items 0-3, and at most the one each other thread was on (or took before it saw the
    # stop): far from the 200.
    assert len(started) < 4 + 3 * workers


def test_ctrl_c_while_waiting_stops_the_threads_after_their_items():
    """SIGINT to the process (as Ctrl-C sends it) while the calling thread waits: the
    KeyboardInterrupt arrives after the items in progress, not after all 400."""
    script = textwrap.dedent("""
        import os, signal, time
        from dipolarnav.engines._threads import take_in_turn
        started = []
        def work(k):
            started.append(k)
            if k == 4:
                os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
        try:
            take_in_turn(400, work, 2)
            print("finished", len(started))
        except KeyboardInterrupt:
            print("interrupted", len(started))
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    word, started = proc.stdout.split()
    assert word == "interrupted", proc.stdout + proc.stderr
    assert int(started) < 50


def test_an_error_making_a_block_batchs_results_stops_its_other_thread(monkeypatch):
    """The block engine on two threads: a run whose result cannot be made ends the batch
    with that error after a few more chunks, not after every chunk."""
    paper = dn.scenarios.paper().replace(duration=0.05)
    runs = [paper] * (64 * 40)  # 40 chunks of one block
    chunks = []
    original_run, original_trajectory = _block._Batch.run, _block._Batch.trajectory

    def run(self, lo, hi):
        chunks.append(lo)
        original_run(self, lo, hi)

    def trajectory(self, i, scenario, wall):
        if i == 70:
            raise RuntimeError("run 70")
        return original_trajectory(self, i, scenario, wall)

    monkeypatch.setattr(_block._Batch, "run", run)
    monkeypatch.setattr(_block._Batch, "trajectory", trajectory)
    with pytest.raises(RuntimeError, match="run 70"):
        _block.simulate_block(paper, runs, None, True, 2)
    assert 64 in chunks and len(chunks) < 20


def test_ctrl_c_stops_a_long_fleet_run_with_a_keyboard_interrupt():
    """A fleet run is advanced in chunks, so SIGINT (Ctrl-C) ends it between two with a
    KeyboardInterrupt (not a SystemError from the kernel's return), long before its end."""
    script = textwrap.dedent("""
        import os, signal, threading
        from dipolarnav import World, fleet
        from dipolarnav.engines import _fleet_engine as _engine
        from dipolarnav.fleet import simulate_fleet
        f = fleet.antipodal(8, 40.0)
        simulate_fleet(f, duration=2 * f.time_step, progress=False)  # compiled or loaded
        _engine._CHUNK_VEHICLE_STEPS = 8 * 50
        threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        try:
            simulate_fleet(f, duration=1e4, until_all_arrived=False, progress=False)
            print("finished")
        except KeyboardInterrupt:
            print("interrupted")
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=600)
    assert proc.stdout.split() == ["interrupted"], proc.stdout + proc.stderr

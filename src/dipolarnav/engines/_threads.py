"""Independent items of work run on a few threads, each thread taking the next item in turn."""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

__all__ = ["take_in_turn"]


def take_in_turn(count: int, work: Callable[[int], None], workers: int) -> None:
    """Call ``work(k)`` once for each ``k`` in ``0 .. count - 1``, on ``workers`` threads
    that each take the next ``k`` when they are done with the last (a thread on a slower
    core takes fewer).

    An exception in any thread, or a ``KeyboardInterrupt`` in the calling thread while it
    waits, stops every thread after the item it is on, and is raised here: Ctrl-C does not
    wait for the rest of a long batch.
    """
    if workers <= 1:
        for k in range(count):
            work(k)
        return
    counter = itertools.count()  # next() on it is atomic under the GIL
    stop = threading.Event()

    def worker() -> None:
        try:
            for k in counter:
                if k >= count or stop.is_set():
                    return
                work(k)
        except BaseException:
            stop.set()
            raise

    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(worker) for _ in range(workers)]
        try:
            for future in futures:
                future.result()  # re-raises an exception of its thread
        except BaseException:
            stop.set()  # then leaving the pool waits only for the items being worked on
            raise

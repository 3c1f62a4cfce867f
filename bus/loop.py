"""A single-threaded event loop: transports post events from any thread, one thread handles them in order."""
from __future__ import annotations

import heapq
import itertools
import queue
import time
from typing import Callable

Handler = Callable[[], None]


class EventLoop:
    """Runs posted callables one at a time, in posting order, plus timers on the wall clock.

    Wall time here drives only timeouts and retries of the runtime, never a participant's step.
    """

    def __init__(self) -> None:
        self._events: queue.SimpleQueue[Handler] = queue.SimpleQueue()
        self._timers: list[tuple[float, int, Handler]] = []
        self._order = itertools.count()
        self.stopped = False

    def post(self, fn: Handler) -> None:
        """Queue `fn`; thread-safe."""
        self._events.put(fn)

    def call_later(self, delay_s: float, fn: Handler) -> None:
        """Run `fn` on the loop's thread after `delay_s` seconds (call from the loop's thread)."""
        heapq.heappush(self._timers, (time.monotonic() + delay_s, next(self._order), fn))

    def stop(self) -> None:
        self.stopped = True

    def _run_due_timers(self) -> float | None:
        now = time.monotonic()
        while self._timers and self._timers[0][0] <= now:
            _, _, fn = heapq.heappop(self._timers)
            fn()
            if self.stopped:
                return None
        return self._timers[0][0] - now if self._timers else None

    def run(self, until: Callable[[], bool] = lambda: False) -> None:
        """Handle events and timers until `stop()` is called or `until()` turns true."""
        while not self.stopped and not until():
            wait_s = self._run_due_timers()
            if self.stopped:
                return
            if wait_s is None:
                wait_s = 0.5
            try:
                fn = self._events.get(timeout=max(0.0, min(wait_s, 0.5)))
            except queue.Empty:
                continue
            fn()

    def drain(self) -> int:
        """Handle every queued event without waiting (the in-process transport's pump); returns how many."""
        handled = 0
        while not self.stopped:
            try:
                fn = self._events.get_nowait()
            except queue.Empty:
                return handled
            fn()
            handled += 1
        return handled

"""Where a component's ticks go: perf_counter sums per part, kept outside every compared byte.

The counters are wall-clock facts of one run on one machine: they are reported (run.json, the
benches) and never enter an envelope, a digest, a checkpoint or a recording.
"""
from __future__ import annotations

import time

PARTS = ("step", "codec", "transport", "sink")
LOG_PREFIX = "tick times "  # a role process logs one line `<role>: tick times {json}` when it leaves


class TickTimes:
    """Seconds spent per part (step: the participant's code; codec: encoding, decoding and digests;
    transport: handing bytes to the bus; sink: the recorder's writers) between the first grant seen and
    the last done sent; the rest of that span is waiting (for other roles, the conductor and the bus)."""

    def __init__(self) -> None:
        self.seconds = dict.fromkeys(PARTS, 0.0)
        self.first: float | None = None
        self.last: float | None = None
        self.ticks = 0

    def add(self, part: str, since: float) -> float:
        """Add the time from `since` (a perf_counter value) to now to `part`; returns now."""
        now = time.perf_counter()
        self.seconds[part] += now - since
        return now

    def grant_seen(self) -> None:
        if self.first is None:
            self.first = time.perf_counter()

    def done_sent(self) -> None:
        self.last = time.perf_counter()
        self.ticks += 1

    def as_dict(self) -> dict[str, float | int]:
        """{ticks, span_s, <part>_s..., waiting_s}: span from the first grant to the last done."""
        span = (self.last - self.first) if self.first is not None and self.last is not None else 0.0
        busy = sum(self.seconds.values())
        return {"ticks": self.ticks, "span_s": span, **{f"{p}_s": s for p, s in self.seconds.items()},
                "waiting_s": max(0.0, span - busy)}

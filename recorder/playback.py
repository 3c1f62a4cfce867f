"""A participant that plays one role's recorded outputs back, due exactly at the ticks it was due."""
from __future__ import annotations

import bisect
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from bus.codec import Envelope, decode_value
from bus.errors import ScenarioError
from bus.participant import Context, Participant, Snapshot
from recorder.errors import RecordingError

IMPL = "recorder.playback:Playback"


def due_ticks(reader, role: str) -> list[int]:
    """The ticks at which `role` was due in a recorded run (from the recorded grants)."""
    return [record.tick for record in reader.ticks() if role in decode_value(record.grant).get("due", ())]


def role_outputs(reader, role: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """(tick, {entry: decoded value}) of every recorded tick at which `role` wrote, in tick order."""
    prefix = f"{role}/"
    for record in reader.ticks():
        written = {key[len(prefix):]: Envelope.decode(data).v for key, data in record.writes if key.startswith(prefix)}
        if written:
            yield record.tick, written


class Playback(Participant):
    """Plays `role` from a recording: at each recorded tick it returns exactly the recorded values.

    params: recording (path of a run folder or run.mcap), role (the recorded role to play; default:
    the role this participant stands in for). Reads nothing, is never woken: its schedule is the
    recorded one.
    """

    period = None

    @classmethod
    def check(cls, scenario, spec) -> None:
        recording = spec.params.get("recording")
        if not isinstance(recording, str) or not (scenario.directory / recording).exists():
            raise ScenarioError(str(scenario.path), f"roles.{spec.name}.recording",
                                f"{recording!r} is not an existing recording",
                                "name a run folder or run.mcap relative to the scenario file")

    def setup(self, ctx: Context) -> None:
        from recorder.reader import RunReader

        path = Path(ctx.scenario.directory) / str(ctx.params["recording"])
        self.played = str(ctx.params.get("role", ctx.role))
        reader = RunReader(path, quiet=True)
        if self.played not in reader.metadata["roles"]:
            raise RecordingError(str(path), f"has no role {self.played!r} (roles: {reader.metadata['roles']})",
                                 "play one of the recorded roles")
        self.due = due_ticks(reader, self.played)
        self._outputs = role_outputs(reader, self.played)
        self._next: tuple[int, dict[str, Any]] | None = next(self._outputs, None)

    def first_tick(self) -> int | None:
        return self.due[0] if self.due else None

    def next_tick(self, tick: int) -> int | None:
        index = bisect.bisect_right(self.due, tick)
        return self.due[index] if index < len(self.due) else None

    def step(self, tick: int, bb: Snapshot) -> dict[str, Any]:
        """The values recorded at `tick` (read lazily: steps come in tick order)."""
        while self._next is not None and self._next[0] < tick:
            self._next = next(self._outputs, None)
        if self._next is not None and self._next[0] == tick:
            return dict(self._next[1])
        return {}

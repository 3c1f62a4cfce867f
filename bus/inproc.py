"""Runs every role of a scenario in this process over the in-memory hub: fast, no sockets, same fingerprint."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

from bus.codec import Envelope
from bus.conductor import RECORDER, Conductor, RunSummary
from bus.errors import SimulationError
from bus.assembly import make_node
from bus.keys import RunKeys
from bus.record_node import RecordNode, TickSink
from bus.transport import InprocHub
from bus.scenario import Scenario

Observer = Callable[[int, dict[str, Any]], None]


@dataclass(frozen=True)
class Swap:
    """Hand `role` to a new instance of `impl` just before tick `at_tick`."""

    role: str
    impl: str
    at_tick: int


@dataclass
class RunResult:
    """A finished run: fingerprint (hex), ticks granted, sim and wall seconds, dropped/forged counts."""

    fingerprint: str
    ticks: int
    sim_s: float
    wall_s: float
    dropped: int
    forged: int
    transport: str
    run_id: str
    summary: RunSummary
    swaps: list[dict] = field(default_factory=list)
    times: dict[str, dict] = field(default_factory=dict)  # component -> TickTimes.as_dict() (wall clock)

    def as_dict(self) -> dict[str, Any]:
        return {"fingerprint": self.fingerprint, "ticks": self.ticks, "sim_s": self.sim_s, "wall_s": self.wall_s,
                "real_time_factor": self.sim_s / self.wall_s if self.wall_s > 0 else None,
                "transport": self.transport, "dropped": self.dropped, "forged": self.forged, "run_id": self.run_id,
                "pauses": self.summary.pauses, "steps": self.summary.steps,
                "swaps": [{k: v for k, v in s.items() if k != "wall_s"} for s in self.swaps]}


class ObserverSink:
    """A TickSink that hands each closed tick's decoded writes to a callback `observer(tick, writes)`."""

    def __init__(self, observer: Observer):
        self.observer = observer

    def write_tick(self, tick: int, sim_ns: int, grant: bytes, writes: list[tuple[str, bytes]],
                   fingerprint: bytes) -> None:
        self.observer(tick, {key: Envelope.decode(payload).v for key, payload in writes})

    def flush(self) -> None:
        pass

    def close(self, summary: dict) -> None:
        pass


def run_scenario(scenario: Scenario, observer: Observer | None = None, sinks: list[TickSink] | None = None,
                 run_id: str = "inproc", impl_overrides: dict[str, str] | None = None,
                 on_tick: Callable[[int, Any], None] | None = None, hub: InprocHub | None = None,
                 swaps: list[Swap] | None = None, injections: list[tuple[int, list[dict]]] | None = None) -> RunResult:
    """Run `scenario` to its end in this process. `observer(tick, writes)` sees every tick's decoded writes;
    `sinks` (e.g. an MCAP writer) get every tick as it closes; `hub` lets a test put on the bus too;
    `swaps` hot-swap roles at tick boundaries, as `simrob swap` does in a distributed run; `injections`
    hand the director operator events at given ticks, `[(tick, [event, ...])]`, as `simrob goal` does.
    Raises SimulationError when the run fails."""
    hub = hub or InprocHub()
    keys = RunKeys(run_id)
    all_sinks = list(sinks or []) + ([ObserverSink(observer)] if observer else [])
    required = list(scenario.role_names) + ([RECORDER] if all_sinks else [])
    summaries: list[RunSummary] = []
    conductor = Conductor(keys, hub.transport(), required, scenario.ticks, scenario.dt_s, missing_timeout_s=0.0,
                          on_finish=summaries.append, on_tick=on_tick, injections=injections)
    overrides = impl_overrides or {}
    swapped = {swap.role for swap in swaps or []}
    nodes = [make_node(scenario, role, keys, hub.transport(), impl=overrides.get(role),
                       checkpoints=role in swapped) for role in scenario.role_names]
    nodes += [make_node(scenario, swap.role, keys, hub.transport(), impl=swap.impl, checkpoints=True,
                        takeover={"nonce": f"swap-{i}", "at_tick": swap.at_tick})
              for i, swap in enumerate(swaps or [])]
    recorder = RecordNode(keys, hub.transport(), all_sinks, checkpoints=False) if all_sinks else None
    started = time.perf_counter()
    conductor.start()
    for node in nodes:
        node.start()
    if recorder:
        recorder.start()
    while not summaries:
        if hub.loop.drain() == 0 and not summaries:
            missing = conductor.missing()
            raise SimulationError(missing[0] if missing else "conductor", conductor.grant.tick if conductor.grant
                                  else None, None, "the in-process run stalled: nothing left to do")
    wall_s = time.perf_counter() - started
    summary = summaries[0]
    if recorder:
        hub.loop.drain()
        recorder.close()
    if summary.error:
        raise SimulationError("conductor", summary.last_tick, None, summary.error)
    replicas = [node.replica for node in nodes] + ([recorder.replica] if recorder else [])
    dropped = conductor.dropped + sum(r.dropped for r in replicas)  # exact: every component is here
    forged = sum(r.forged for r in replicas)
    times = {"conductor": summary.times}
    for node in nodes:
        times[node.role if node.role not in times else f"{node.role}@{node.instance[:8]}"] = node.times.as_dict()
    if recorder:
        times[RECORDER] = recorder.times.as_dict()
    return RunResult(summary.fingerprint, summary.ticks, summary.sim_s, wall_s, dropped, forged,
                     "inproc", run_id, summary, conductor.swaps, times)

"""`simrob chaos`: break a local multi-process run in every way we promise to survive, and check the result.

Each case runs the scenario as separate processes (router, conductor, roles, recorder), injects one
fault at a tick drawn from a seeded generator, and compares the outcome with an unbroken in-process
run: did it finish, is the fingerprint equal, how many ticks are missing from the recording. Each case
also proves that its fault happened: the tick it was injected at, the pause the run went through, the
process ids before and after, and the fault events the recording holds.
"""
from __future__ import annotations

import os
import random
import signal
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from bus.acl import OPERATOR
from bus.conductor import RECORDER
from bus.inproc import run_scenario
from bus.keys import RunKeys
from bus.launcher import LocalStack
from bus.messages import Grant
from bus.process import connect
from scenarios.model import Scenario

CUT_S = 5.0
CASE_TIMEOUT_S = 120.0


@dataclass
class CaseResult:
    """One fault: what was done, at which tick, the evidence that it happened, and how the run came out.

    `tick` is the planned tick, `injected_tick` the last tick granted when the fault struck; `pause_s` the
    longest wall time between two new grants from then on; `pauses` the conductor's count of the times the
    run waited for a vanished role (or resumed from its state file); `pid_before` / `pid_after` the
    target's process ids (equal for a freeze, whose `stopped` says the process was seen in state T);
    `events` the recording's fault events as "role kind"."""

    fault: str
    tick: int
    injected: bool
    injected_tick: int | None
    pause_s: float
    pid_before: int | None
    pid_after: int | None
    stopped: bool
    pauses: int = 0
    events: list[str] = field(default_factory=list)
    survived: bool = False
    fingerprint_equal: bool = False
    ticks_lost: int = 0
    wall_s: float = 0.0
    error: str = ""

    def problems(self, roles: list[str]) -> list[str]:
        """What this case failed to show: the fault's evidence and the outcome; empty when it passed."""
        problems = []
        if not self.injected:
            problems.append("the fault was never injected")
        if not self.survived:
            problems.append(f"the run did not survive: {self.error}")
        if not self.fingerprint_equal:
            problems.append("the fingerprint differs from the unbroken run's")
        if self.ticks_lost:
            problems.append(f"{self.ticks_lost} ticks missing from the recording")
        kind, target = self.fault.split(" ", 1)
        if kind == "freeze":
            if not self.stopped or self.pause_s < 0.9 * CUT_S:
                problems.append(f"no {CUT_S:g} s freeze (stopped: {self.stopped}, pause {self.pause_s:.2f} s)")
        else:
            if self.pid_after in (None, self.pid_before):
                problems.append(f"{target} was not replaced by a new process")
            if self.pauses < 1:
                problems.append("the conductor never paused the run")
        missing = sorted(set(expected_events(kind, target, roles)) - set(self.events))
        if missing:
            problems.append(f"fault events missing from the recording: {', '.join(missing)}")
        return problems


def expected_events(kind: str, target: str, roles: list[str]) -> list[str]:
    """The fault events a case's recording must hold. A vanished recorder cannot record its own vanishing;
    the router's death cuts every client off, so only their return is recorded; a 5 s freeze is shorter
    than a session's lease, so nobody vanishes."""
    if kind == "freeze":
        return []
    if target == "conductor":
        return ["conductor restarted"]
    if target == "router":
        return [f"{role} back" for role in [*roles, RECORDER]]
    if target == RECORDER:
        return [f"{RECORDER} back"]
    return [f"{target} vanished", f"{target} back"]


class _TickWatch:
    """Follows the run's grants as the operator does, so faults can be timed by tick and pauses measured."""

    def __init__(self, stack: LocalStack):
        self.transport = connect(stack.endpoint, OPERATOR, stack.secrets)
        self.tick = -1
        self.arrivals: list[tuple[int, float]] = []  # (tick, monotonic s) of each new grant
        self.reached = threading.Condition()
        self.transport.subscribe(RunKeys(stack.run_id).grant, self._on_grant)
        self.thread = threading.Thread(target=self.transport.loop.run, daemon=True)
        self.thread.start()

    def _on_grant(self, _key: str, payload: bytes) -> None:
        grant = Grant.decode(payload)
        with self.reached:
            if grant.tick > self.tick:
                self.arrivals.append((grant.tick, time.monotonic()))
            self.tick = max(self.tick, grant.tick)
            self.reached.notify_all()

    def wait_for(self, tick: int, timeout_s: float) -> bool:
        with self.reached:
            return self.reached.wait_for(lambda: self.tick >= tick, timeout_s)

    def longest_pause_s(self, since_tick: int) -> float:
        """The longest wall time between two new grants from `since_tick` on."""
        with self.reached:
            times = [t for tick, t in self.arrivals if tick >= since_tick]
        return max((b - a for a, b in zip(times, times[1:])), default=0.0)

    def close(self) -> None:
        self.transport.loop.stop()
        self.thread.join(2)
        self.transport.close()


def _is_stopped(pid: int) -> bool:
    """The process is in state T (stopped by a signal), read from /proc."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] == "T"


def _inject(stack: LocalStack, fault: str, target: str) -> tuple[int | None, bool]:
    """Do the fault; returns (the target's process id afterwards, whether a freeze was seen stopped)."""
    process = stack.processes[target]
    if fault == "kill":
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
        if target == "conductor":
            stack.start_conductor()
        elif target == "router":
            stack.restart_router()
        else:
            stack.start_role(target)
        return stack.processes[target].pid, False
    os.kill(process.pid, signal.SIGSTOP)
    deadline = time.monotonic() + 1.0
    while not _is_stopped(process.pid) and time.monotonic() < deadline:
        time.sleep(0.01)
    stopped = _is_stopped(process.pid)
    time.sleep(CUT_S)
    os.kill(process.pid, signal.SIGCONT)
    return process.pid, stopped


def _recorded_faults(run_dir: Path) -> list[str]:
    from recorder.reader import RunReader
    return [f"{e.payload['role']} {e.payload['kind']}" for e in RunReader(run_dir, quiet=True).events()
            if e.kind == "fault"]


def run_case(scenario: Scenario, fault: str, target: str, tick: int, expected: str, granted: list[int],
             folder: Path) -> CaseResult:
    """Run the scenario with one fault injected at `tick`; compare with the unbroken run's fingerprint and
    granted ticks, and gather the evidence of the fault."""
    from recorder.reader import RunReader

    run_dir = folder / f"{fault}-{target}"
    stack = LocalStack(scenario, run_dir, f"chaos-{fault}-{target}", record=True)
    started = time.monotonic()
    watch = None
    error = ""
    result = CaseResult(f"{fault} {target}", tick, injected=False, injected_tick=None, pause_s=0.0,
                        pid_before=None, pid_after=None, stopped=False)
    try:
        stack.start_router()
        stack.start_roles()
        stack.start_conductor()
        watch = _TickWatch(stack)
        if watch.wait_for(tick, CASE_TIMEOUT_S):
            result.injected_tick = watch.tick
            result.pid_before = stack.processes[target].pid
            result.pid_after, result.stopped = _inject(stack, fault, target)
            result.injected = True
        else:
            error = f"the run never reached tick {tick} (last grant {watch.tick})"
        conductor = stack.processes["conductor"]
        conductor.wait(timeout=CASE_TIMEOUT_S)
        report = stack.conductor_report()
        error = error or report.get("error") or ""
        result.pauses = int(report.get("pauses", 0))
    except Exception as exc:  # noqa: BLE001 - a case that breaks is reported, not raised
        report, error = {}, error or f"{type(exc).__name__}: {exc}"
    finally:
        if watch:
            if result.injected_tick is not None:
                result.pause_s = watch.longest_pause_s(result.injected_tick)
            watch.close()
        stack.stop()
    lost = len(granted)
    try:
        recorded = {record.tick for record in RunReader(run_dir, quiet=True).ticks()}
        lost = len(set(granted) - recorded)
        result.events = _recorded_faults(run_dir)
    except Exception as exc:  # noqa: BLE001
        error = error or f"recording unreadable: {exc}"
    fingerprint = report.get("fingerprint")
    result.survived = not error and fingerprint is not None
    result.fingerprint_equal = fingerprint == expected
    result.ticks_lost, result.wall_s, result.error = lost, time.monotonic() - started, error
    return result


def cases(scenario: Scenario) -> list[tuple[str, str]]:
    """SIGKILL and restart of every role, the recorder, the conductor and the router; a 5 s freeze of
    the first role (its process stopped: no message in or out)."""
    roles = list(scenario.role_names)
    return ([("kill", r) for r in roles] + [("kill", RECORDER), ("kill", "conductor"), ("kill", "router"),
                                            ("freeze", roles[0])])


def run_chaos(scenario: Scenario, seed: int = 1, only: list[str] | None = None,
              keep: Path | None = None) -> list[CaseResult]:
    """Every case of `cases` (or those whose fault text contains one of `only`), faults at random ticks;
    `keep`: a folder to leave each case's run folder (logs, recording) in."""
    granted: list[int] = []
    expected = run_scenario(scenario, observer=lambda tick, _w: granted.append(tick)).fingerprint
    rng = random.Random(seed)  # the faults' timing, not the simulation: the run's own streams are R250
    results = []
    with tempfile.TemporaryDirectory(prefix="simrob-chaos-") as tmp:
        for fault, target in cases(scenario):
            tick = granted[rng.randrange(len(granted) // 4, 3 * len(granted) // 4)]
            if only and not any(word in f"{fault} {target}" for word in only):
                continue
            results.append(run_case(scenario, fault, target, tick, expected, granted, keep or Path(tmp)))
    return results

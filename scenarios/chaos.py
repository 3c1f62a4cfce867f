"""`simrob chaos`: break a local multi-process run in every way we promise to survive, and check the result.

Each case runs the scenario as separate processes (router, conductor, roles, recorder), injects one
fault at a tick drawn from a seeded generator, and compares the outcome with an unbroken in-process
run: did it finish, is the fingerprint equal, how many ticks are missing from the recording.
"""
from __future__ import annotations

import os
import random
import signal
import tempfile
import threading
import time
from dataclasses import dataclass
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
    """One fault: what was done, at which tick, and how the run came out."""

    fault: str
    tick: int
    survived: bool
    fingerprint_equal: bool
    ticks_lost: int
    wall_s: float
    error: str = ""


class _TickWatch:
    """Follows the run's grants as the operator does, so faults can be timed by tick."""

    def __init__(self, stack: LocalStack):
        self.transport = connect(stack.endpoint, OPERATOR, stack.secrets)
        self.tick = -1
        self.reached = threading.Condition()
        self.transport.subscribe(RunKeys(stack.run_id).grant, self._on_grant)
        self.thread = threading.Thread(target=self.transport.loop.run, daemon=True)
        self.thread.start()

    def _on_grant(self, _key: str, payload: bytes) -> None:
        grant = Grant.decode(payload)
        with self.reached:
            self.tick = max(self.tick, grant.tick)
            self.reached.notify_all()

    def wait_for(self, tick: int, timeout_s: float) -> bool:
        with self.reached:
            return self.reached.wait_for(lambda: self.tick >= tick, timeout_s)

    def close(self) -> None:
        self.transport.loop.stop()
        self.thread.join(2)
        self.transport.close()


def _inject(stack: LocalStack, fault: str, target: str) -> None:
    if fault == "kill":
        process = stack.processes[target]
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
        if target == "conductor":
            stack.start_conductor()
        elif target == "router":
            stack.restart_router()
        else:
            stack.start_role(target)
    elif fault == "freeze":
        process = stack.processes[target]
        os.kill(process.pid, signal.SIGSTOP)
        time.sleep(CUT_S)
        os.kill(process.pid, signal.SIGCONT)


def run_case(scenario: Scenario, fault: str, target: str, tick: int, expected: str, granted: list[int],
             folder: Path) -> CaseResult:
    """Run the scenario with one fault injected at `tick`; compare with the unbroken run's fingerprint and
    granted ticks."""
    from recorder.reader import RunReader

    run_dir = folder / f"{fault}-{target}"
    stack = LocalStack(scenario, run_dir, f"chaos-{fault}-{target}", record=True)
    started = time.monotonic()
    watch = None
    error = ""
    try:
        stack.start_router()
        stack.start_roles()
        stack.start_conductor()
        watch = _TickWatch(stack)
        if watch.wait_for(tick, CASE_TIMEOUT_S):
            _inject(stack, fault, target)
        conductor = stack.processes["conductor"]
        conductor.wait(timeout=CASE_TIMEOUT_S)
        report = stack.conductor_report()
        error = report.get("error") or ""
    except Exception as exc:  # noqa: BLE001 - a case that breaks is reported, not raised
        report, error = {}, f"{type(exc).__name__}: {exc}"
    finally:
        if watch:
            watch.close()
        stack.stop()
    lost = len(granted)
    try:
        recorded = {record.tick for record in RunReader(run_dir, quiet=True).ticks()}
        lost = len(set(granted) - recorded)
    except Exception as exc:  # noqa: BLE001
        error = error or f"recording unreadable: {exc}"
    fingerprint = report.get("fingerprint")
    return CaseResult(f"{fault} {target}", tick, survived=not error and fingerprint is not None,
                      fingerprint_equal=fingerprint == expected, ticks_lost=lost,
                      wall_s=time.monotonic() - started, error=error)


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

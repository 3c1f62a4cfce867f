"""The embedded default of `simrob run`: a router and one process per role on loopback, conducted from here."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

from bus.acl import OPERATOR, ROUTER_USER, Credentials
from bus.conductor import RECORDER
from bus.errors import ERROR_PREFIX, EXIT_BAD_INPUT, ScenarioError, SimulationError
from bus.foreign import is_rust, rust_node_command
from bus.inproc import RunResult
from bus.process import free_port, run_conductor, wait_for_port
from bus.timing import LOG_PREFIX
from bus.scenario import Scenario

STOP_GRACE_S = 10.0
ROUTER_START_S = 20.0  # the router listens within this, or the run fails
STACK_FILE = "stack.json"


def terminate(process: subprocess.Popen, grace_s: float) -> None:
    """SIGTERM a process that is still running, and SIGKILL it if it has not left after grace_s."""
    if process.poll() is not None:
        return
    process.terminate()
    try:
        process.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "scenarios.cli", *args]


class LocalStack:
    """The processes of one run on this machine: router, roles, recorder. Stops them all on exit."""

    def __init__(self, scenario: Scenario, run_dir: Path, run_id: str, record: bool, port: int | None = None,
                 acl: bool = True, tls: Path | None = None,
                 impl_overrides: dict[str, str] | None = None):
        """tls: a certificate folder (`simrob certs`): every link is tls/ with mutual authentication.
        impl_overrides: {role: impl} run instead of the scenario's implementations."""
        self.scenario, self.run_dir, self.run_id, self.record, self.acl = scenario, run_dir, run_id, record, acl
        self.tls = tls.resolve() if tls is not None else None
        self.impl_overrides = dict(impl_overrides or {})
        self.port = port or free_port()
        self.endpoint = f"{'tls' if tls else 'tcp'}/127.0.0.1:{self.port}"
        self.secrets = run_dir / "secrets" / "credentials.txt"
        self.logs = run_dir / "logs"
        self.processes: dict[str, subprocess.Popen] = {}

    def common(self) -> list[str]:
        return ["--scenario", str(self.scenario.path), "--seed", str(self.scenario.seed),
                "--ticks", str(self.scenario.ticks), "--run-id", self.run_id] + \
            (["--tls", str(self.tls)] if self.tls else [])

    def _spawn(self, name: str, args: list[str], command: list[str] | None = None) -> subprocess.Popen:
        """Start `simrob ARGS` (or `command` as it is) with its output in logs/<name>.log."""
        self.logs.mkdir(parents=True, exist_ok=True)
        log = open(self.logs / f"{name}.log", "wb")
        process = subprocess.Popen(command or _cli(*args), stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ),
                                   cwd=os.getcwd())
        self.processes[name] = process
        return process

    def write_stack_file(self) -> None:
        """runs/<run_id>/stack.json: where this run's router is, so `simrob swap --run ID` can join it."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / STACK_FILE).write_text(json.dumps({
            "endpoint": self.endpoint, "credentials": str(self.secrets.resolve()),
            "scenario": str(self.scenario.path), "seed": self.scenario.seed, "ticks": self.scenario.ticks,
            "run_id": self.run_id, "tls": str(self.tls) if self.tls else None}, indent=1))

    def start_router(self, wait: bool = True) -> None:
        """Start the router process; wait=False returns at once (wait_for_router before conducting)."""
        if self.tls:
            self._check_tls()
        self.write_stack_file()
        roles = list(self.scenario.role_names)
        Credentials.generate(roles + [RECORDER, OPERATOR, ROUTER_USER]).write(self.secrets)
        self._spawn("router", ["router", *self.common(), "--listen", self.endpoint,
                               "--credentials", str(self.secrets)] + ([] if self.acl else ["--no-acl"]))
        if wait:
            self.wait_for_router()

    def wait_for_router(self) -> None:
        if not wait_for_port("127.0.0.1", self.port, ROUTER_START_S):
            raise SimulationError("router", None, self.endpoint, "the router did not start listening within "
                                  f"{ROUTER_START_S:g} s; "
                                  f"see {self.logs / 'router.log'}")

    def _check_tls(self) -> None:
        """Every certificate this run needs is valid, before any process starts."""
        from bus.acl import CONDUCTOR
        from bus.tls import check_certificate
        for user in (ROUTER_USER, CONDUCTOR, *(self.scenario.role_names), *([RECORDER] if self.record else [])):
            check_certificate(self.tls, user)

    def start_swap(self, role: str, impl: str | None = None, at_tick: int | None = None,
                   name: str | None = None) -> subprocess.Popen:
        """A new instance of `role` that takes over from the running one at a tick boundary (its log:
        logs/<name>.log, default <role>-swap)."""
        args = ["swap", role, *self.common(), "--connect", self.endpoint, "--credentials", str(self.secrets)]
        args += (["--impl", impl] if impl else []) + (["--at-tick", str(at_tick)] if at_tick is not None else [])
        return self._spawn(name or f"{role}-swap", args)

    def restart_router(self) -> None:
        """Start the router again on the same endpoint with the same credentials (after it died)."""
        self._spawn("router", ["router", *self.common(), "--listen", self.endpoint,
                               "--credentials", str(self.secrets)] + ([] if self.acl else ["--no-acl"]))
        wait_for_port("127.0.0.1", self.port, 20.0)

    def start_role(self, role: str, impl: str | None = None) -> subprocess.Popen:
        args = ["node", role, *self.common(), "--connect", self.endpoint, "--credentials", str(self.secrets)]
        impl = impl or self.impl_overrides.get(role)
        if role == RECORDER:
            args += ["--out", str(self.run_dir)]
            args += [f"--recorded-impl={r}={i}" for r, i in sorted(self.impl_overrides.items())]
        if impl:
            args += ["--impl", impl]
        if role != RECORDER and is_rust(impl or self.scenario.role(role).impl):
            return self._spawn(role, args, command=rust_node_command(*args[1:]))
        return self._spawn(role, args)

    def start_conductor(self, missing_timeout_s: float = 30.0) -> subprocess.Popen:
        """The conductor as its own process (it saves its state to conductor.state and resumes from it)."""
        args = ["conductor", *self.common(), "--connect", self.endpoint, "--credentials", str(self.secrets),
                "--timeout", str(missing_timeout_s), "--state", str(self.run_dir / "conductor.state")]
        if not self.record:
            args.append("--no-record")
        return self._spawn("conductor", args)

    def conductor_report(self) -> dict:
        """The JSON line the conductor process printed last (its summary)."""
        lines = (self.logs / "conductor.log").read_text().strip().splitlines()
        return json.loads(lines[-1])

    def start_roles(self) -> None:
        for role in self.scenario.role_names:
            self.start_role(role)
        if self.record:
            self.start_role(RECORDER)

    def stop(self, grace_s: float = STOP_GRACE_S) -> None:
        """Wait up to grace_s for the processes to leave (0: a failed start, stop them now), then the router."""
        self._leave(grace_s)

    def abort(self, grace_s: float = 2.0) -> None:
        """SIGTERM every process at once (a run whose conductor failed cannot finish: none is waited for),
        SIGKILL what has not left after grace_s, the router last."""
        self._leave(grace_s, sigterm=True)

    def _leave(self, grace_s: float, sigterm: bool = False) -> None:
        roles = [p for name, p in self.processes.items() if name != "router"]
        for process in roles if sigterm else []:
            if process.poll() is None:
                process.terminate()
        deadline = time.monotonic() + grace_s
        for process in roles:
            try:
                process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        router = self.processes.get("router")
        if router is not None:
            terminate(router, 5.0)

    def tick_times(self) -> dict[str, dict]:
        """Each process's TickTimes, from the line it logged when it left (a process that logged none is left out)."""
        times = {}
        for name in self.processes:
            log = self.logs / f"{name}.log"
            lines = log.read_text(errors="replace").splitlines() if log.is_file() else []
            for line in lines:
                if line.startswith(f"{name}: {LOG_PREFIX}"):
                    times[name] = json.loads(line[len(f"{name}: {LOG_PREFIX}"):])
        return times

    def raise_for_bad_input(self) -> None:
        """Raise the ScenarioError of a process that left with EXIT_BAD_INPUT (its role's check failed), from
        the error line of its log."""
        for name, process in self.processes.items():
            if process.poll() != EXIT_BAD_INPUT:
                continue
            log = self.logs / f"{name}.log"
            lines = log.read_text(errors="replace").splitlines() if log.is_file() else []
            errors = [line[len(ERROR_PREFIX):] for line in lines if line.startswith(ERROR_PREFIX)]
            parts = errors[-1].split(": ", 2) if errors else []
            if len(parts) == 3:
                problem, _, fix = parts[2].removesuffix(")").partition(" (fix: ")
                if not fix:
                    problem = parts[2]
                raise ScenarioError(*parts[:2], f"{problem} (found by {name}'s process, see {log})", fix)
            raise ScenarioError(str(log), name, f"{name}'s process found bad input: {errors[-1] if errors else 'no message'}")

    def failed_roles(self) -> dict[str, int]:
        return {name: p.returncode for name, p in self.processes.items()
                if name != "router" and p.returncode not in (0, None)}


def run_zenoh(scenario: Scenario, run_dir: Path, run_id: str, record: bool, missing_timeout_s: float = 30.0,
              on_tick=None, extra_sinks: list | None = None, tls: Path | None = None,
              impl_overrides: dict[str, str] | None = None, while_starting: Callable[[], None] | None = None) -> RunResult:
    """Run `scenario` as separate processes over a local Zenoh router; raises SimulationError on failure.
    `tls`: a certificate folder (`simrob certs`) for TLS links with mutual authentication. `while_starting`:
    work done while the processes start (checks no role process makes); what it raises stops them all at
    once, as does a role process that leaves with EXIT_BAD_INPUT (its own role's check failed: its error
    is raised here)."""
    stack = LocalStack(scenario, run_dir, run_id, record, tls=tls, impl_overrides=impl_overrides)
    started = time.perf_counter()
    try:
        stack.start_router(wait=False)  # the roles import and connect while the router starts
        stack.start_roles()
        try:
            if while_starting is not None:
                while_starting()
            stack.wait_for_router()
        except Exception:
            stack.stop(grace_s=0.0)  # nothing was granted yet: nothing to finish
            raise
        try:
            summary = run_conductor(scenario, stack.endpoint, run_id, stack.secrets, record, missing_timeout_s,
                                    on_tick=on_tick, taps=extra_sinks, tls=stack.tls, abort=stack.raise_for_bad_input)
        except BaseException:
            stack.abort()  # a role's check failed, the conductor failed or Ctrl-C: no grant will come
            raise
    finally:
        stack.stop()
    wall_s = time.perf_counter() - started
    if summary.error:
        raise SimulationError("conductor", summary.last_tick, None, summary.error)
    failed = stack.failed_roles()
    if failed:
        name = sorted(failed)[0]
        raise SimulationError(name, None, None, f"process exited with code {failed[name]}; "
                                                f"see {stack.logs / (name + '.log')}")
    times = {"conductor": summary.times, **stack.tick_times()}
    return RunResult(summary.fingerprint, summary.ticks, summary.sim_s, wall_s, summary.dropped, summary.forged,
                     "zenoh", run_id, summary, times=times)

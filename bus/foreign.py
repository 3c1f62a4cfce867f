"""Roles implemented in another language (`impl = "rust:<name>"`): they run as their own processes over
Zenoh (docs/wire-protocol.md). Here they are validated at load time, their binary is found and started
(`simrob node`/`swap` exec it), and a replay steps one in-process through the binary's `--stdio` bridge."""
from __future__ import annotations

import contextlib
import contextvars
import os
import struct
import subprocess
import weakref
from pathlib import Path
from typing import Any

from bus.codec import CodecError, decode_value, encode_value
from bus.errors import ScenarioError, SimulationError
from bus.participant import Context, Participant, Snapshot

RUST_PREFIX = "rust:"
RUST_IMPLS = ("counter", "watcher", "vital")  # the roles bus/rust/simrob-bus implements
#: The Python implementation whose `check` validates a Rust one's table (the same parameters).
PYTHON_TWINS = {"vital": "layers.vital:Vital"}
NODE_BINARY_ENV = "SIMROB_NODE_RS"  # another simrob-node-rs than the one built in bus/rust/target/release
DEFAULT_BINARY = Path(__file__).resolve().parent / "rust" / "target" / "release" / "simrob-node-rs"
_BRIDGED = contextvars.ContextVar("rust_bridged", default=False)


def is_rust(impl: str | None) -> bool:
    return bool(impl) and impl.startswith(RUST_PREFIX)


def check_rust_impl(impl: str, file: str, field: str) -> None:
    """A ScenarioError naming `field` when `impl` is not one of the Rust implementations."""
    if impl[len(RUST_PREFIX):] not in RUST_IMPLS:
        raise ScenarioError(file, field, f"no Rust implementation {impl!r}",
                            "use one of: " + ", ".join(RUST_PREFIX + n for n in RUST_IMPLS))


def rust_binary() -> Path:
    """The simrob-node-rs to start: $SIMROB_NODE_RS, else the release build in bus/rust."""
    return Path(os.environ.get(NODE_BINARY_ENV) or DEFAULT_BINARY)


def rust_node_command(role: str, *args: str) -> list[str]:
    """The command line that runs `role` in Rust, with the flags of `simrob node`."""
    binary = rust_binary()
    if not binary.is_file():
        raise SimulationError(role, None, None, f"its Rust implementation needs {binary}, which is not built; "
                                                "run `make rust` (needs cargo) or set SIMROB_NODE_RS")
    return [str(binary), role, *args]


def run_rust_role(scenario, role: str, endpoint: str, run_id: str, credentials: Path | None, impl: str,
                  takeover: dict | None = None, tls: Path | None = None) -> None:
    """Become simrob-node-rs for `role` (exec: its exit code and messages are this command's); `takeover`
    {"nonce", "at_tick"} makes it a swap's new instance; `tls`: the run's certificate folder (bus.tls)."""
    check_rust_impl(impl, str(scenario.path), f"roles.{role}.impl")
    args = ["--scenario", str(scenario.path), "--seed", str(scenario.seed), "--ticks", str(scenario.ticks),
            "--run-id", run_id, "--connect", endpoint, "--impl", impl]
    args += ["--credentials", str(credentials)] if credentials else []
    args += ["--tls", str(tls)] if tls else []
    if takeover is not None:
        args += ["--takeover", takeover["nonce"]]
        args += [] if takeover.get("at_tick") is None else ["--at-tick", str(takeover["at_tick"])]
    command = rust_node_command(role, *args)
    os.execv(command[0], command)


@contextlib.contextmanager
def bridged():
    """Within this block an in-process run steps Rust roles through `simrob-node-rs --stdio` (a replay)."""
    token = _BRIDGED.set(True)
    try:
        yield
    finally:
        _BRIDGED.reset(token)


def rust_role_class(impl: str, file: str, field: str) -> type["RustRole"]:
    """The Participant class standing for `impl` ('rust:<name>'), checked."""
    check_rust_impl(impl, file, field)
    return type(f"RustRole[{impl}]", (RustRole,), {"impl": impl})


class RustRole(Participant):
    """Stands for a role implemented in Rust: refused in an in-process run, except within `bridged()`, where
    it is a child `simrob-node-rs ROLE --stdio` that steps it (frames: u32 LE length + canonical msgpack)."""

    impl = ""

    @classmethod
    def check(cls, scenario, spec) -> None:
        check_rust_impl(spec.impl, str(scenario.path), f"roles.{spec.name}.impl")
        twin = PYTHON_TWINS.get(spec.impl[len(RUST_PREFIX):])
        if twin:
            from bus.scenario import import_impl  # bus.scenario imports this module
            import_impl(twin, str(scenario.path), f"roles.{spec.name}.impl").check(scenario, spec)

    def setup(self, ctx: Context) -> None:
        if not _BRIDGED.get():
            raise SimulationError(ctx.role, None, None, f"is implemented in Rust ({self.impl}) and runs only as its "
                                                        "own process over Zenoh (`simrob run --transport zenoh`)")
        self.ctx = ctx
        command = rust_node_command(ctx.role, "--scenario", str(ctx.scenario.path), "--seed", str(ctx.run_seed),
                                    "--impl", self.impl, "--stdio")
        self.process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE)
        weakref.finalize(self, self.process.stdin.close)
        hello = self._receive(None)
        self.reads, self.wakes_on = tuple(hello["reads"]), tuple(hello["wakes_on"])
        self.period, self._first, self._next = hello["period"], hello["first"], None
        self.state_format = hello["state_format"]

    def _receive(self, tick: int | None) -> dict[str, Any]:
        header = self.process.stdout.read(4)
        if len(header) < 4:
            self.process.wait()
            problem = self.process.stderr.read().decode(errors="replace").strip()
            raise SimulationError(self.ctx.role, tick, None, f"{self.impl} over stdio exited with code "
                                                             f"{self.process.returncode}: {problem}")
        try:
            reply = decode_value(self.process.stdout.read(struct.unpack("<I", header)[0]))
        except CodecError as exc:
            raise SimulationError(self.ctx.role, tick, None, f"{self.impl} sent a malformed frame ({exc})") from exc
        if "error" in reply:
            raise SimulationError(self.ctx.role, tick, None, f"{self.impl}: {reply['error']}")
        return reply

    def _call(self, request: dict[str, Any], tick: int | None = None) -> dict[str, Any]:
        body = encode_value(request)
        self.process.stdin.write(struct.pack("<I", len(body)) + body)
        self.process.stdin.flush()
        return self._receive(tick)

    def step(self, tick: int, bb: Snapshot) -> dict[str, Any]:
        entries = {key: [e.value, e.tick, e.seq] for key, e in bb.entries.items()}
        reply = self._call({"op": "step", "tick": tick, "entries": entries, "injected": list(bb.injected),
                            "rng": self.ctx.rng.packed_state()}, tick)
        rng = dict(reply["rng"])
        rng["ring"] = [int(word) for word in rng["ring"]]
        self.ctx.rng.restore(rng)
        self._next = reply["next"]
        return dict(reply["outputs"])

    def first_tick(self) -> int | None:
        return self._first

    def next_tick(self, tick: int) -> int | None:
        return self._next

    def state(self) -> dict[str, Any]:
        return self._call({"op": "state"})["state"]

    def restore(self, state: dict[str, Any]) -> None:
        self._call({"op": "restore", "state": state})

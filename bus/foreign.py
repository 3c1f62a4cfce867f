"""Roles implemented in another language (`impl = "rust:<name>"`): they run only as their own processes
over Zenoh (docs/wire-protocol.md); here they are validated at load time and their binary is found."""
from __future__ import annotations

import os
from pathlib import Path

from bus.errors import ScenarioError, SimulationError
from bus.participant import Context, Participant

RUST_PREFIX = "rust:"
RUST_IMPLS = ("counter", "watcher")  # the roles bus/rust/simrob-bus implements
NODE_BINARY_ENV = "SIMROB_NODE_RS"  # another simrob-node-rs than the one built in bus/rust/target/release
DEFAULT_BINARY = Path(__file__).resolve().parent / "rust" / "target" / "release" / "simrob-node-rs"


def is_rust(impl: str | None) -> bool:
    return bool(impl) and impl.startswith(RUST_PREFIX)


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


class RustRole(Participant):
    """Stands for a role implemented in Rust: checked at load time, refused in an in-process run."""

    @classmethod
    def check(cls, scenario, spec) -> None:
        name = spec.impl[len(RUST_PREFIX):]
        if name not in RUST_IMPLS:
            raise ScenarioError(str(scenario.path), f"roles.{spec.name}.impl", f"no Rust implementation {name!r}",
                                "use one of: " + ", ".join(RUST_PREFIX + n for n in RUST_IMPLS))

    def setup(self, ctx: Context) -> None:
        impl = ctx.scenario.role(ctx.role).impl
        raise SimulationError(ctx.role, None, None, f"is implemented in Rust ({impl}) and runs only as its own "
                                                    "process over Zenoh (`simrob run --transport zenoh`)")

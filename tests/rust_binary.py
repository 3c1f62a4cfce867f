"""The simrob-node-rs binary for the tests marked `rust`: built by `make rust`; where cargo is missing those
tests skip, except in CI (CI=true), where a missing binary fails them."""
from __future__ import annotations

import os
import shutil

import pytest

from bus.foreign import rust_binary


def require_rust_binary() -> None:
    """Skip (or, in CI, fail) when simrob-node-rs is not built."""
    binary = rust_binary()
    if binary.is_file():
        return
    reason = (f"{binary} is not built ({'run `make rust`' if shutil.which('cargo') else 'cargo is not installed'}); "
              "the Rust participant tests need it")
    if os.environ.get("CI") == "true":
        pytest.fail(reason)
    pytest.skip(reason)


def forge_probe() -> str:
    """The Rust forging probe (bus/rust/simrob-bus/examples/forge_probe.rs, built by `make rust`)."""
    require_rust_binary()
    probe = rust_binary().parent / "examples" / "forge_probe"
    if not probe.is_file():
        reason = f"{probe} is not built; run `make rust`"
        if os.environ.get("CI") == "true":
            pytest.fail(reason)
        pytest.skip(reason)
    return str(probe)

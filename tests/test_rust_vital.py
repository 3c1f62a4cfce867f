"""The vital layer in Rust (`impl = "rust:vital"`, bus/rust/simrob-bus/src/vital) against the Python one
(layers/vital.py, behaviours.py, arbiter.py): the same bytes from the same inputs.

    recorded Trinity run --replay, vital live in Rust--> no divergence
    five-role Trinity over Zenoh with vital in Rust    --> the all-Python fingerprint
    vital swapped Python -> Rust -> Python in a run    --> the state (layers.vital/1) crosses, fingerprint kept
"""
from __future__ import annotations

import pytest

from bus.foreign import bridged
from bus.inproc import Swap, run_scenario
from bus.launcher import run_zenoh
from recorder.replay import replay
from recorder.writer import RunWriter
from scenarios.loader import load_scenario
from tests.rust_binary import require_rust_binary

pytestmark = pytest.mark.rust
TICKS = 300  # from the unknown start: the robot wanders and avoids walls, then the localizer converges
PYTHON = "layers.vital:Vital"


@pytest.fixture(scope="module")
def binary():
    require_rust_binary()


@pytest.fixture(scope="module")
def trinity():
    return load_scenario("trinity").with_overrides(ticks=TICKS)


@pytest.fixture(scope="module")
def recorded(trinity, tmp_path_factory):
    """An all-Python Trinity run recorded in-process: (run folder, its fingerprint)."""
    run_dir = tmp_path_factory.mktemp("trinity")
    result = run_scenario(trinity, sinks=[RunWriter(run_dir / "run.mcap", trinity, "trinity-rust",
                                                    list(trinity.role_names))], run_id="trinity-rust")
    return run_dir, result.fingerprint


def test_replay_with_the_vital_layer_in_rust_reports_no_divergence(binary, recorded):
    run_dir, fingerprint = recorded
    again = replay(run_dir, live=["vital"], impl_overrides={"vital": "rust:vital"})
    assert again.equal, again.first_divergence
    assert again.ticks == TICKS and again.fingerprint == fingerprint
    assert again.live == ("vital",)


def test_five_role_trinity_with_vital_in_rust_over_zenoh_gives_the_python_fingerprint(binary, trinity, recorded,
                                                                                      tmp_path):
    result = run_zenoh(trinity, tmp_path, "trinity-rust-vital", record=False, impl_overrides={"vital": "rust:vital"})
    assert result.fingerprint == recorded[1]
    assert result.dropped == 0 and result.forged == 0
    assert "vital: rust:vital stepped 300 ticks" in (tmp_path / "logs" / "vital.log").read_text()


def test_vital_swapped_to_rust_and_back_keeps_the_fingerprint(binary, trinity, recorded):
    """The Python and Rust vital layers share the state format: Wander's draw and the dead-reckoned
    heading cross the language boundary at tick 100 and back at 200."""
    with bridged():
        swapped = run_scenario(trinity, swaps=[Swap("vital", "rust:vital", 100), Swap("vital", PYTHON, 200)])
    assert [(s["tick"], s["impl"]) for s in swapped.swaps] == [(100, "rust:vital"), (200, PYTHON)]
    assert swapped.fingerprint == recorded[1]


def test_a_bad_table_for_rust_vital_is_refused_at_load_time_naming_the_field(tmp_path):
    """The Python Vital's check validates the Rust one's table: the same parameters, the same errors."""
    from bus.errors import ScenarioError
    from tests.conftest import arena_folder
    path = arena_folder(tmp_path, "trinity")
    path.write_text(path.read_text().replace('impl = "layers.vital:Vital"',
                                             'impl = "rust:vital"\ncruise_speed_mps = 5.0'))
    with pytest.raises(ScenarioError, match=r"roles\.vital\.cruise_speed_mps.*max_speed_mps"):
        load_scenario(path)

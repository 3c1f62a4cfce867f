"""A role reads only what it declared; control roles never read the ground truth."""
import pytest

from bus.errors import SimulationError
from bus.node import check_reads
from bus.participant import Entry, Snapshot


def test_reading_an_undeclared_key_is_an_error():
    bb = Snapshot("vital", 4, frozenset({"world/ranges"}), {"world/ranges": Entry({"r": 1}, 3, 1)})
    assert bb["world/ranges"] == {"r": 1} and bb.changed("world/ranges")
    with pytest.raises(SimulationError, match="not declared"):
        bb.get("localizer/estimate")


def test_an_unwritten_declared_key_reads_as_default_or_raises():
    bb = Snapshot("vital", 0, frozenset({"world/ranges"}), {})
    assert bb.get("world/ranges", "none") == "none"
    with pytest.raises(SimulationError, match="not been written"):
        bb["world/ranges"]


@pytest.mark.parametrize("role", ["localizer", "vital", "functional", "deliberative"])
def test_control_roles_may_not_read_world_truth(role):
    with pytest.raises(SimulationError, match="ground truth"):
        check_reads(role, ("world/ranges", "world/truth"))
    check_reads("recorder_metrics", ("world/truth",))


def test_malformed_read_keys_are_refused():
    with pytest.raises(SimulationError, match="role/entry"):
        check_reads("vital", ("world",))

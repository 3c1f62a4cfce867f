"""The functional layer's and the world's checkpoints through the bus: a hot swap mid-run keeps the run.

    Trinity in-process, 1000 ticks                 fingerprint F
    the same, functional handed to a new instance   fingerprint F  (MMAA's lists and wall pieces restored
    at 900 and the world at 950                                    from the checkpoint's arrays, the
                                                                   world's stream from its packed ring)
"""
from __future__ import annotations

from bus.inproc import Swap, run_scenario
from scenarios.loader import load_scenario


def test_functional_and_world_swapped_mid_run_keep_the_fingerprint():
    scenario = load_scenario("trinity").with_overrides(ticks=1000)
    plain = run_scenario(scenario)
    swapped = run_scenario(scenario, swaps=[Swap("functional", "layers.functional:Functional", 900),
                                            Swap("world", "world.participant:World", 950)])
    assert [(s["tick"], s["role"]) for s in swapped.swaps] == [(900, "functional"), (950, "world")]
    assert swapped.fingerprint == plain.fingerprint

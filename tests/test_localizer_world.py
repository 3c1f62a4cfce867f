"""The localizer against the real world role on Trinity (the scripted tour of Fig. 7.3).

Contract: the estimate follows the true pose (which only this test reads, through the run's observer),
a kidnapped robot is found again, and the run's fingerprint is the same in-process and over Zenoh.
"""
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from bus.inproc import run_scenario
from scenarios.experiments import jobs_pipca, run_all
from scenarios.experiments.runner import run_job
from scenarios.loader import load_scenario
from tests.conftest import tour_folder

TRINITY = Path(__file__).resolve().parents[1] / "scenarios" / "trinity"
SETTLE_CYCLES = 20


def errors_of(job):
    return np.array(run_job({**job, "series": True})["series"]["error_m"])


def test_pipca_corridor_the_shared_tracking_filter_keeps_the_pose_against_the_encoders_drift():
    """PIPCA's experiment (known start, 100 particles), the first 16 m of corridor: with each particle's own
    filter the cloud follows the encoders' drift (measured 10.1 cm mean); every particle compared on the
    best's readings, 6.6 cm (the experiment's parameters: k = 200, the group-mean estimate, 2 mm jitter)."""
    job = jobs_pipca(SimpleNamespace(seeds=1, ticks=450, impl="thesis"))[0]
    assert job["params"]["tracking_filter_shared"] is True
    mean_cm = {}
    for shared in (True, False):
        errors = errors_of({**job, "params": {**job["params"], "tracking_filter_shared": shared}})
        mean_cm[shared] = 100 * errors.mean()
    assert mean_cm[True] < 7.5 and mean_cm[True] < 0.75 * mean_cm[False], mean_cm


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_known_start_error_below_5_cm_along_the_path(seed):
    errors = errors_of({"scenario": "trinity_tour", "seed": seed, "impl": "thesis",
                        "params": {"particles": 500, "init": "known"}})
    assert errors.shape[0] == 2699
    settled = errors[SETTLE_CYCLES:]          # the start is known to 4 cm / 4 degrees; one second to settle
    assert settled.max() < 0.05, f"max real error {settled.max():.3f} m at cycle {SETTLE_CYCLES + int(settled.argmax())}"
    assert settled.mean() < 0.02


@pytest.mark.slow
def test_the_literal_roulette_lets_the_estimate_jump_further():
    """selection_power = 1 (the thesis's roulette read literally) on the same run: the single best particle
    is now and then a neighbour several centimetres away; the default power keeps every cycle within 5 cm."""
    literal = errors_of({"scenario": "trinity_tour", "seed": 1, "impl": "thesis",
                         "params": {"particles": 500, "init": "known", "selection_power": 1}})[SETTLE_CYCLES:]
    assert literal.max() > 0.05 and np.count_nonzero(literal > 0.05) >= 5


@pytest.mark.slow
def test_known_start_amcl_error_below_5_cm_along_the_whole_path():
    """The modern implementation in the same role meets the bound on every cycle of the tour."""
    errors = errors_of({"scenario": "trinity_tour", "seed": 1, "impl": "amcl",
                        "params": {"particles": 500, "init": "known"}})
    assert errors.shape[0] == 2699
    settled = errors[SETTLE_CYCLES:]
    assert settled.max() < 0.05, f"max real error {settled.max():.3f} m at cycle {SETTLE_CYCLES + int(settled.argmax())}"


@pytest.mark.slow
def test_with_unmapped_changes_the_tracking_filter_keeps_the_known_start():
    """Dynamic level 3 (two walls moved, three unmapped obstacles; the map is the original), known start:
    ignoring the sensors that disagree with the map keeps the estimate; without it the pose is lost."""
    job = {"scenario": "trinity_dynamic3", "seed": 1, "impl": "thesis", "params": {"particles": 500, "init": "known"}}
    with_filter = run_job(job)["metrics"]
    # measured (seed 1): 0.90 cm mean, 6.3 cm max, 2557 cycles localized; ten seeds with these parameters: 0.95 cm, 2461
    assert with_filter["error_all_mean_cm"] < 1.25 and with_filter["error_all_max_cm"] < 8.0
    assert with_filter["relocalizations"] == 0 and with_filter["cycles_localized"] > 2300
    assert with_filter["filtered_mean"] > 2
    thesis_filter = run_job({**job, "params": {**job["params"], "tracking_filter": False}})["metrics"]
    assert thesis_filter["error_all_mean_cm"] > 5 * with_filter["error_all_mean_cm"]


@pytest.mark.slow
def test_kidnapped_robot_is_relocalized():
    # at tick 700 (leaving corridor_w eastwards) the world carries the robot 0.6 m east and 0.8 m south,
    # into corridor_e; relocalizing takes the thesis's Table 7.4 time (500 particles: 288-1664 cycles)
    errors = errors_of({"scenario": "trinity_tour", "seed": 2, "impl": "thesis", "ticks": 2000,
                        "params": {"particles": 500, "init": "known"},
                        "events": [(700, "teleport_robot", {"pose": [1.6308, 0.4361, 0.2356]})]})
    assert np.median(errors[600:699]) < 0.05
    assert errors[701:710].max() > 0.5                         # the estimate is wrong right after
    assert np.median(errors[-100:]) < 0.05                     # and right again later


@pytest.mark.slow
def test_global_localization_with_1000_particles_succeeds_10_of_10_at_about_1_2_cm():
    """The README's row for 1,000 particles (seeds 1-10). Measured: every seed localized, after 689 cycles
    on average; real error after localizing 0.83-1.78 cm per seed, 1.23 cm over the ten. The bounds add
    about a quarter for a change that moves the seeds' figures, not for a seed that is lost."""
    jobs = [{"scenario": "trinity_tour", "seed": s, "impl": "thesis", "params": {"particles": 1000, "init": "uniform"}}
            for s in range(1, 11)]
    results = [r["metrics"] for r in run_all(jobs, 2, progress=False)]
    assert all(m["localized"] for m in results)
    assert np.mean([m["cycles_to_localize"] for m in results]) < 850
    assert max(m["error_mean_cm"] for m in results) < 2.25
    assert np.mean([m["error_mean_cm"] for m in results]) < 1.5


@pytest.mark.parametrize("init", ["uniform", "known"])          # searching; tracking from the first cycle
def test_same_fingerprint_in_process_and_over_zenoh(tmp_path, init):
    from bus.launcher import run_zenoh
    path = tour_folder(tmp_path)
    path.write_text(path.read_text().replace("ticks = 2700", "ticks = 30").replace("particles = 500", "particles = 200")
                    .replace('init = "uniform"', f'init = "{init}"'))
    scenario = load_scenario(path)
    local = run_scenario(scenario)
    remote = run_zenoh(scenario, tmp_path / "run", "loc-zenoh", record=False)
    assert local.ticks == remote.ticks == 30
    assert local.fingerprint == remote.fingerprint == run_scenario(scenario).fingerprint

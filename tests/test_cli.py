"""The `simrob` command line: summaries, JSON output, exit codes and one-line errors."""
import json

from tests.conftest import last_json, run_cli


def test_run_inproc_prints_a_summary_and_json_last_line(tmp_path):
    human = run_cli("run", "counters", "--transport", "inproc", "--out", str(tmp_path))
    assert human.returncode == 0, human.stderr
    assert "fingerprint" in human.stdout and "real-time factor" in human.stdout
    machine = run_cli("run", "counters", "--transport", "inproc", "--out", str(tmp_path), "--json")
    report = last_json(machine.stdout)
    assert {"fingerprint", "ticks", "sim_s", "wall_s", "transport", "dropped"} <= set(report)
    assert report["ticks"] == 200 and report["sim_s"] == 10.0 and report["transport"] == "inproc"
    assert report["fingerprint"] in human.stdout
    assert (tmp_path / "counters-s1" / "run.mcap").is_file()


def test_seed_and_ticks_overrides_change_the_run(tmp_path):
    """Each override alone: --seed 5 is the run of seed 5 (same length), --ticks 50 the first 50 ticks of
    seed 1's run."""
    from bus.inproc import run_scenario
    from scenarios.loader import load_scenario

    def run(*extra):
        return last_json(run_cli("run", "counters", "--transport", "inproc", "--no-record", "--json", *extra).stdout)

    counters = load_scenario("counters")
    base, seeded, shorter = run(), run("--seed", "5"), run("--ticks", "50")
    assert base["ticks"] == seeded["ticks"] == 200 and shorter["ticks"] == 50
    assert seeded["fingerprint"] == run_scenario(counters.with_overrides(seed=5)).fingerprint != base["fingerprint"]
    assert shorter["fingerprint"] == run_scenario(counters.with_overrides(ticks=50)).fingerprint != base["fingerprint"]


def test_unknown_scenario_is_a_one_line_error_with_exit_code_2():
    result = run_cli("run", "no-such-scenario")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "no-such-scenario" in lines[0] and "counters" in lines[0]


def test_malformed_scenario_names_file_field_and_fix(write_scenario):
    path = write_scenario("""
        [run]
        name = "bad"
        seed = 1
        dt_s = -0.05
        ticks = 10
        [roles.a]
        impl = "scenarios.counters.roles:Counter"
    """)
    result = run_cli("check", str(path))
    assert result.returncode == 2
    assert str(path) in result.stderr and "run.dt_s" in result.stderr and "fix:" in result.stderr


def test_bad_toml_and_bad_impl_are_scenario_errors(write_scenario):
    broken = write_scenario("[run\nname=", name="broken.toml")
    assert run_cli("check", str(broken)).returncode == 2
    bad_impl = write_scenario("""
        [run]
        name = "bad"
        seed = 1
        dt_s = 0.05
        ticks = 10
        [roles.a]
        impl = "scenarios.counters.roles:Nope"
        [roles.b]
        impl = "scenarios.counters.roles:Counter"
        period = 2
        colour = 3
    """, name="impl.toml")
    result = run_cli("check", str(bad_impl))
    assert result.returncode == 2 and "roles.a.impl" in result.stderr


def test_scenarios_lists_counters_and_check_accepts_it():
    listed = json.loads(run_cli("scenarios", "--json").stdout)
    assert "counters" in [row["name"] for row in listed]
    check = run_cli("check", "counters")
    assert check.returncode == 0 and "ok" in check.stdout

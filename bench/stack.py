"""`simrob bench stack`: the default scenario with its recorder, in-process and over Zenoh, and where each tick's time goes.

Each run is timed from the first grant to the last (start-up reported apart) and reported as a
real-time factor. Ratios are to baselines of the same invocation: the Zenoh run against the
in-process run of the same scenario, and against a bare Zenoh barrier with as many answering
processes (what the transport alone allows). The per-role table is the runtime's own TickTimes:
step (the participant's code), codec (encoding, decoding, digests, checkpoints), transport (handing
bytes to the bus), sink (the recorder's writer) and waiting (the rest of the span).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from bench.clock import bare_barrier

DEFAULT_SCENARIO = "trinity"
PARTS = ("step", "codec", "transport", "sink", "waiting")


def _report(result, called_at: float, first_closed: float, returned_at: float) -> dict:
    """A run's figures: span from the conductor's first grant to its last, start-up and shut-down apart."""
    conductor = result.times["conductor"]
    span_s = conductor["span_s"]
    return {"transport": result.transport, "ticks": result.ticks, "fingerprint": result.fingerprint,
            "span_s": span_s, "ticks_per_s": result.ticks / span_s, "real_time_factor": result.sim_s / span_s,
            "start_up_s": first_closed - called_at, "total_wall_s": returned_at - called_at,
            "roles": result.times}


def run_inproc(scenario, folder: Path) -> dict:
    from bus.inproc import run_scenario
    from recorder.writer import RunWriter
    first: list[float] = []
    called_at = time.perf_counter()
    writer = RunWriter(folder / "run.mcap", scenario, "bench-stack", list(scenario.role_names))
    result = run_scenario(scenario, sinks=[writer], run_id="bench-stack",
                          on_tick=lambda _t, _g: first or first.append(time.perf_counter()))
    return _report(result, called_at, first[0], time.perf_counter())


def run_zenoh(scenario, folder: Path) -> dict:
    from bus.launcher import run_zenoh as launch
    first: list[float] = []
    called_at = time.perf_counter()
    result = launch(scenario, folder, "bench-stack", record=True,
                    on_tick=lambda _t, _g: first or first.append(time.perf_counter()))
    return _report(result, called_at, first[0], time.perf_counter())


def role_table(run: dict) -> list[str]:
    """One line per component that stepped: ms per tick of the run for each part, and % of its span."""
    lines = [f"  {'component':<12}" + "".join(f"{p:>11}" for p in PARTS) + "   (ms per tick of the run; % of span)"]
    for name, times in sorted(run["roles"].items()):
        if not times.get("ticks"):
            continue
        ticks, span = run["ticks"], times["span_s"] or 1.0
        cells = "".join(f"{1e3 * times[p + '_s'] / ticks:7.3f}{100 * times[p + '_s'] / span:3.0f}%"
                        for p in PARTS)
        lines.append(f"  {name:<12}{cells}")
    return lines


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="simrob bench stack", description=__doc__)
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO)
    parser.add_argument("--ticks", type=int, help="ticks to run (default: the scenario's own)")
    parser.add_argument("--barrier-ticks", type=int, default=2000, help="ticks of the bare barrier baseline")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    from scenarios.loader import load_scenario
    scenario = load_scenario(args.scenario).with_overrides(ticks=args.ticks)
    with tempfile.TemporaryDirectory(prefix="simrob-bench-stack-") as tmp:
        folder = Path(tmp)
        (folder / "inproc").mkdir()
        inproc = run_inproc(scenario, folder / "inproc")
        zenoh = run_zenoh(scenario, folder / "zenoh")
        processes = len(scenario.role_names) + 1  # the roles and the recorder answer every grant they are due
        bare = bare_barrier(args.barrier_ticks, processes)
    if inproc["fingerprint"] != zenoh["fingerprint"]:
        print("simrob bench stack: the in-process and Zenoh runs gave different fingerprints", file=sys.stderr)
        return 1
    report = {"scenario": scenario.name, "ticks": scenario.ticks, "inproc": inproc, "zenoh": zenoh,
              "bare_barrier_ticks_per_s": bare, "bare_barrier_processes": processes,
              "zenoh_over_inproc": zenoh["ticks_per_s"] / inproc["ticks_per_s"],
              "zenoh_over_bare": zenoh["ticks_per_s"] / bare}
    if args.json:
        print(json.dumps(report))
        return 0
    print(f"stack bench: {scenario.name}, {scenario.ticks} ticks, roles {', '.join(scenario.role_names)} "
          f"+ recorder; fingerprint {zenoh['fingerprint'][:16]} both ways")
    for run in (inproc, zenoh):
        print(f"  {run['transport']:<7} {run['ticks_per_s']:8.0f} ticks/s  {run['real_time_factor']:6.1f}x real time"
              f"  span {run['span_s']:6.2f} s  start-up {run['start_up_s']:5.2f} s  total {run['total_wall_s']:6.2f} s")
    print(f"  bare Zenoh barrier, {processes} answering processes: {bare:.0f} ticks/s")
    print(f"  ratios: zenoh/inproc {report['zenoh_over_inproc']:.2f}x   zenoh/bare barrier {report['zenoh_over_bare']:.2f}x")
    for run in (inproc, zenoh):
        print(f"where a tick's time goes, {run['transport']}:")
        print("\n".join(role_table(run)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

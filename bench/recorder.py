"""Recorder benchmark: messages and MB per second persisted with a flush per tick, and a run's slow-down.

Speeds are printed with ratios against baselines measured in the same process: per-tick flushing
against one flush every 100 ticks, and a full in-process run with the recorder against without it.
Times are this process's CPU time (user + system, file writes included), best of the repeats, so
that other load on the machine does not enter the ratios.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from recorder import synthetic
from recorder.writer import RunWriter


def _write(folder: Path, scenario, items, flush_every: int) -> tuple[float, RunWriter]:
    started = time.process_time()
    writer = RunWriter(folder / "run.mcap", scenario, "bench", ["world", "localizer"])
    for item in items:
        writer.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        if item.tick % flush_every == 0:
            writer.flush()
    writer.close({"ticks": len(items)})
    return time.process_time() - started, writer


def writer_speed(ticks: int, particles: int, rays: int, repeats: int) -> dict:
    """Best-of-`repeats` writer throughput on synthetic ticks (world/truth, world/ranges every tick,
    localizer/estimate and (particles, 4) float64 localizer/particles every other tick)."""
    with tempfile.TemporaryDirectory(prefix="simrob-bench-") as tmp:
        root = Path(tmp)
        scenario = synthetic.write_scenario(root / "scenario")
        items = list(synthetic.ticks(ticks, particles=particles, rays=rays))
        best: dict[int, tuple[float, RunWriter]] = {}
        for repeat in range(repeats):
            for every in (1, 100):
                elapsed, writer = _write(root / f"r{repeat}-{every}", scenario, items, every)
                if every not in best or elapsed < best[every][0]:
                    best[every] = (elapsed, writer)
        elapsed, writer = best[1]
        size_mb = (root / "r0-1" / "run.mcap").stat().st_size / 1e6
    return {"ticks": ticks, "particles": particles, "messages": writer.messages,
            "payload_mb": writer.bytes / 1e6, "file_mb": size_mb, "seconds": elapsed,
            "messages_per_s": writer.messages / elapsed, "mb_per_s": writer.bytes / 1e6 / elapsed,
            "ticks_per_s": ticks / elapsed, "flush_per_tick_vs_every_100": elapsed / best[100][0]}


def run_slowdown(scenario_name: str, repeats: int, ticks: int | None) -> dict:
    """CPU time of an in-process run with a RunWriter sink against the same run without one (best of
    `repeats`), and the writer's own time inside the recorded run (the rest of the difference is
    the recorder role's place in the lockstep)."""
    from bus.inproc import run_scenario
    from scenarios.loader import load_scenario

    scenario = load_scenario(scenario_name).with_overrides(ticks=ticks)
    plain, recorded, writer_s, fingerprints = [], [], [], set()
    with tempfile.TemporaryDirectory(prefix="simrob-bench-") as tmp:
        for repeat in range(repeats):
            started = time.process_time()
            fingerprints.add(run_scenario(scenario, run_id="bench").fingerprint)
            plain.append(time.process_time() - started)
            sink = _Timed(RunWriter(Path(tmp) / f"r{repeat}" / "run.mcap", scenario, "bench",
                                    list(scenario.role_names)))
            started = time.process_time()
            fingerprints.add(run_scenario(scenario, sinks=[sink], run_id="bench").fingerprint)
            recorded.append(time.process_time() - started)
            writer_s.append(sink.seconds)
    return {"scenario": scenario_name, "ticks": scenario.ticks, "without_s": min(plain), "with_s": min(recorded),
            "slowdown": min(recorded) / min(plain), "writer_s": min(writer_s),
            "writer_share": min(writer_s) / min(plain), "writer_us_per_tick": min(writer_s) / scenario.ticks * 1e6,
            "same_fingerprint": len(fingerprints) == 1}


class _Timed:
    """A tick sink around a RunWriter that adds up the CPU time spent in it."""

    def __init__(self, writer: RunWriter):
        self.writer, self.seconds = writer, 0.0

    def write_tick(self, tick, sim_ns, grant, writes, fingerprint) -> None:
        started = time.process_time()
        self.writer.write_tick(tick, sim_ns, grant, writes, fingerprint)
        self.seconds += time.process_time() - started

    def flush(self) -> None:
        started = time.process_time()
        self.writer.flush()
        self.seconds += time.process_time() - started

    def close(self, summary: dict) -> None:
        self.writer.close(summary)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="simrob bench recorder", description=__doc__)
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--particles", type=int, default=1000)
    parser.add_argument("--rays", type=int, default=24)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenario", default=None,
                        help="scenario for the slow-down of a full run (default: trinity, else counters)")
    parser.add_argument("--run-ticks", type=int, default=600, help="length of the full run (default 600 ticks)")
    parser.add_argument("--png", type=Path, default=None, help="also draw the numbers as a PNG figure here")
    parser.add_argument("--json", action="store_true", help="print a JSON object as the last line")
    args = parser.parse_args(argv)
    result = {"writer": writer_speed(args.ticks, args.particles, args.rays, args.repeats)}
    w = result["writer"]
    print(f"writer, flush per tick: {w['messages_per_s']:.0f} messages/s, {w['mb_per_s']:.1f} MB/s, "
          f"{w['ticks_per_s']:.0f} ticks/s ({w['messages']} messages, {w['payload_mb']:.1f} MB payload, "
          f"{w['file_mb']:.1f} MB file); per-tick flush costs x{w['flush_per_tick_vs_every_100']:.2f} "
          "against a flush every 100 ticks")
    name = args.scenario
    if name is None:
        from scenarios.loader import list_scenarios
        name = "trinity" if "trinity" in list_scenarios() else "counters"
    try:
        result["run"] = run_slowdown(name, args.repeats, args.run_ticks)
    except Exception as exc:  # noqa: BLE001 - the runtime may not run this scenario yet; say why
        result["run"] = {"scenario": name, "error": f"{type(exc).__name__}: {exc}"}
        print(f"run slow-down: not measured ({result['run']['error']})")
    else:
        r = result["run"]
        print(f"run {r['scenario']} ({r['ticks']} ticks): {r['without_s']:.3f} s without recorder, "
              f"{r['with_s']:.3f} s with: slow-down x{r['slowdown']:.3f} "
              f"({'same' if r['same_fingerprint'] else 'DIFFERENT'} fingerprint); the MCAP writer itself: "
              f"{r['writer_us_per_tick']:.0f} us/tick, {r['writer_share']:.1%} of the run without recorder")
    if args.png is not None:
        from bench.figures import write
        write("recorder", result, args.png)
    if args.json:
        print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

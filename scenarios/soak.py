"""`simrob soak`: a long run of the stack over Zenoh, sampling every process's memory and open files, the
recording's size and the ticks/s, judged for leaks and slow-down.

    simrob soak [SCENARIO] [--sim-hours H] [--json] [--png PATH]

A sample every `ticks // SAMPLES` ticks holds, for every process of the run (router, roles, recorder,
and this one, the conductor): resident memory (VmRSS of /proc/PID/status, bytes), open file
descriptors (/proc/PID/fd) and CPU seconds used (utime + stime of /proc/PID/stat); the recording's size
(bytes); the wall time. The run fails when a process's memory grows by more than MEMORY_GROWTH after
the warm-up, a process holds more descriptors at the end than ever just after the warm-up, or the
ticks/s of the last tenth of the samples falls by more than RATE_FALL below the first tenth's. The
ticks/s judged are ticks per CPU second of the run's processes, so that other work on the machine does
not count as a slow-down; the wall ticks/s are reported beside them.
"""
from __future__ import annotations

import json
import math
import os
import statistics
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from bus.errors import ScenarioError, SimulationError

SAMPLES = 100
MIN_TICKS = 400                 # fewer ticks than this leave too few samples per tenth to judge
WARM_UP_FRACTION = 0.2          # the first fifth of the samples: imports, caches, first chunks of the recording
MEMORY_GROWTH = 0.10            # > 10 % more resident memory at the end than after the warm-up fails
RATE_FALL = 0.20                # > 20 % fewer ticks/s in the last tenth than in the first fails
CONDUCTOR = "conductor"


@dataclass(frozen=True)
class Sample:
    """One look at the run: its tick, wall seconds since the first sample, the recording's bytes, and
    per process name its resident memory (bytes) and open descriptors."""

    tick: int
    wall_s: float
    recording_bytes: int
    rss_bytes: dict[str, int]
    fds: dict[str, int]
    cpu_s: dict[str, float]


@dataclass
class Verdict:
    """What the samples say: per process memory and descriptors after the warm-up and at the end, the
    ticks/s of the first and last tenth, and every problem found (none: the soak passed)."""

    memory: dict[str, tuple[int, int]] = field(default_factory=dict)       # name -> (after warm-up, end) bytes
    fds: dict[str, tuple[int, int]] = field(default_factory=dict)          # name -> (max after warm-up, min at end)
    ticks_per_cpu_s: tuple[float, float] = (math.nan, math.nan)             # (first tenth, last tenth)
    ticks_per_s: tuple[float, float] = (math.nan, math.nan)                 # wall clock, likewise
    problems: list[str] = field(default_factory=list)


def _tenth(items: list, first: bool) -> list:
    size = max(1, len(items) // 10)
    return items[:size] if first else items[-size:]


def rates(samples: list[Sample]) -> list[float]:
    """Wall ticks/s between consecutive samples."""
    return [(b.tick - a.tick) / (b.wall_s - a.wall_s) for a, b in zip(samples, samples[1:]) if b.wall_s > a.wall_s]


def cpu_rates(samples: list[Sample]) -> list[float]:
    """Ticks per CPU second (all processes) between consecutive samples."""
    return [_ticks_per_cpu_s(a, b) for a, b in zip(samples, samples[1:])]


def _ticks_per_cpu_s(a: Sample, b: Sample) -> float:
    used = sum(b.cpu_s[name] - a.cpu_s[name] for name in set(a.cpu_s) & set(b.cpu_s))
    return (b.tick - a.tick) / used if used > 0 else math.nan


def _span_rates(part: list[Sample]) -> tuple[float, float]:
    """(ticks per CPU second, wall ticks/s) from the first to the last sample of `part`."""
    first, last = part[0], part[-1]
    return _ticks_per_cpu_s(first, last), (last.tick - first.tick) / (last.wall_s - first.wall_s)


def judge(samples: list[Sample]) -> Verdict:
    """The soak's verdict on `samples` (in tick order, at least 20)."""
    if len(samples) < 20:
        raise ValueError(f"{len(samples)} samples are too few to judge (20 at least)")
    verdict = Verdict()
    settled = samples[int(len(samples) * WARM_UP_FRACTION):]
    start, end = _tenth(settled, first=True), _tenth(samples, first=False)
    for name in sorted(samples[-1].rss_bytes):
        before = int(statistics.median(s.rss_bytes[name] for s in start if name in s.rss_bytes))
        after = int(statistics.median(s.rss_bytes[name] for s in end if name in s.rss_bytes))
        verdict.memory[name] = (before, after)
        if after > before * (1 + MEMORY_GROWTH):
            verdict.problems.append(f"{name}: resident memory grew {100 * (after / before - 1):.1f} % after the "
                                    f"warm-up ({before / 2**20:.1f} -> {after / 2**20:.1f} MiB; "
                                    f"{100 * MEMORY_GROWTH:.0f} % allowed)")
        fds_before = max(s.fds[name] for s in start if name in s.fds)
        fds_after = min(s.fds[name] for s in end if name in s.fds)
        verdict.fds[name] = (fds_before, fds_after)
        if fds_after > fds_before:
            verdict.problems.append(f"{name}: open descriptors leak ({fds_before} just after the warm-up, never "
                                    f"fewer than {fds_after} at the end)")
    (first, first_wall), (last, last_wall) = _span_rates(_tenth(samples, True)), _span_rates(end)
    verdict.ticks_per_cpu_s, verdict.ticks_per_s = (first, last), (first_wall, last_wall)
    if last < first * (1 - RATE_FALL):
        verdict.problems.append(f"ticks per CPU second fell {100 * (1 - last / first):.1f} % from the first tenth "
                                f"to the last ({first:.1f} -> {last:.1f}; {100 * RATE_FALL:.0f} % allowed)")
    return verdict


def soak_ticks(scenario, sim_hours: float) -> int:
    """The run length in ticks of `sim_hours` of robot time; ScenarioError when the scenario cannot run
    that long (or it is too short to judge)."""
    where = f"simrob soak {scenario.name}"
    if not (math.isfinite(sim_hours) and sim_hours > 0):
        raise ScenarioError(where, "--sim-hours", f"{sim_hours!r} is not a duration", "give hours > 0, e.g. 1")
    ticks = round(sim_hours * 3600.0 / scenario.dt_s)
    if ticks < MIN_TICKS:
        raise ScenarioError(where, "--sim-hours", f"{sim_hours:g} h is {ticks} ticks of {scenario.dt_s:g} s, too few "
                                                  f"to judge a trend", f"give at least "
                                                                       f"{MIN_TICKS * scenario.dt_s / 3600:.3f} h")
    for role in scenario.roles:
        if role.impl == "layers.scripted:ScriptedDriver" and not role.params.get("cyclic", False):
            from layers.scripted import schedule
            from scenarios.robot import robot_config
            length = sum(n for n, _ in schedule(str(scenario.path), role.params, scenario.dt_s,
                                                robot_config(scenario)))
            if length < ticks:
                raise ScenarioError(str(scenario.path), f"roles.{role.name}", f"the scripted drive ends after "
                                    f"{length} ticks ({length * scenario.dt_s / 3600:.3f} h): the robot would stand "
                                    f"still for the rest of {sim_hours:g} h",
                                    f"set cyclic = true, or ask for --sim-hours {length * scenario.dt_s / 3600:.3f}")
    return ticks


CLOCK_TICKS_PER_S = os.sysconf("SC_CLK_TCK")


def _proc(pid: int) -> tuple[int, int, float] | None:
    """(resident bytes, open descriptors, CPU seconds) of a live process, None when it has gone."""
    try:
        with open(f"/proc/{pid}/status") as status:
            rss_kb = next(int(line.split()[1]) for line in status if line.startswith("VmRSS:"))
        with open(f"/proc/{pid}/stat") as stat:
            fields = stat.read().rpartition(")")[2].split()   # after the command name, which may hold spaces
        cpu_s = (int(fields[11]) + int(fields[12])) / CLOCK_TICKS_PER_S   # utime, stime
        return rss_kb * 1024, len(os.listdir(f"/proc/{pid}/fd")), cpu_s
    except (OSError, StopIteration, IndexError, ValueError):
        return None


class Sampler:
    """on_tick callback of the conductor: a Sample of `processes` (name -> pid) every `every` ticks."""

    def __init__(self, processes: dict[str, int], recording: Path, every: int):
        self.processes, self.recording, self.every = processes, recording, every
        self.samples: list[Sample] = []
        self.started = time.perf_counter()

    def __call__(self, tick: int, _grant) -> None:
        if tick % self.every:
            return
        rss, fds, cpu = {}, {}, {}
        for name, pid in self.processes.items():
            seen = _proc(pid)
            if seen is not None:
                rss[name], fds[name], cpu[name] = seen
        size = self.recording.stat().st_size if self.recording.is_file() else 0
        self.samples.append(Sample(tick, time.perf_counter() - self.started, size, rss, fds, cpu))


def soak(scenario, out: Path, sim_hours: float) -> tuple[list[Sample], Verdict, dict]:
    """Run `scenario` for `sim_hours` of robot time over Zenoh with its recorder; -> (samples, verdict, run facts)."""
    from bus.launcher import LocalStack
    from bus.process import run_conductor

    ticks = soak_ticks(scenario, sim_hours)
    scenario = scenario.with_overrides(ticks=ticks)
    run_id = f"soak-{scenario.name}-s{scenario.seed}"
    run_dir = out / run_id
    for old in list(run_dir.glob("run*.mcap")) + list(run_dir.glob("run*.mcap.pending")) + [run_dir / "run.json"]:
        old.unlink(missing_ok=True)
    stack = LocalStack(scenario, run_dir, run_id, record=True)
    started = time.perf_counter()
    try:
        stack.start_router()
        stack.start_roles()
        pids = {name: p.pid for name, p in stack.processes.items()} | {CONDUCTOR: os.getpid()}
        sampler = Sampler(pids, run_dir / "run.mcap", max(1, ticks // SAMPLES))
        summary = run_conductor(scenario, stack.endpoint, run_id, stack.secrets, True, 60.0, on_tick=sampler)
    finally:
        stack.stop()
    if summary.error:
        raise SimulationError("conductor", summary.last_tick, None, summary.error)
    facts = {"scenario": scenario.name, "seed": scenario.seed, "sim_hours": sim_hours, "ticks": summary.ticks,
             "wall_s": time.perf_counter() - started, "fingerprint": summary.fingerprint,
             "recording": str(run_dir / "run.mcap"), "recording_bytes": (run_dir / "run.mcap").stat().st_size}
    return sampler.samples, judge(sampler.samples), facts


def draw(samples: list[Sample], verdict: Verdict, path: Path, dt_s: float) -> Path:
    """Memory, descriptors, ticks/s and recording size against robot time (hours), one panel each."""
    from scenarios.plotting import OURS, THIRD, figure, save
    fig, (memory, fds, speed, size) = figure(2, 2, height_in=4.6)
    hours = [s.tick * dt_s / 3600 for s in samples]
    for name in sorted(samples[-1].rss_bytes):
        memory.plot(hours, [s.rss_bytes.get(name, math.nan) / 2**20 for s in samples], label=name, lw=1)
        fds.plot(hours, [s.fds.get(name, math.nan) for s in samples], label=name, lw=1)
    memory.axvline(hours[int(len(hours) * WARM_UP_FRACTION)], color="#999999", ls=":", lw=0.8)
    memory.set(title="resident memory", ylabel="MiB", xlabel="robot time (h)")
    fds.set(title="open descriptors", xlabel="robot time (h)")
    fds.legend(fontsize=6, ncol=2)
    speed.plot(hours[1:], cpu_rates(samples), color=OURS, lw=1, label="per CPU second (judged)")
    speed.plot(hours[1:len(rates(samples)) + 1], rates(samples), color=THIRD, lw=0.8, label="per wall second")
    speed.set(title=f"ticks/s (per CPU s: first tenth {verdict.ticks_per_cpu_s[0]:.0f}, "
                    f"last {verdict.ticks_per_cpu_s[1]:.0f})", xlabel="robot time (h)", ylim=(0, None))
    speed.legend(fontsize=6)
    size.plot(hours, [s.recording_bytes / 2**20 for s in samples], color=OURS, lw=1)
    size.set(title="recording", ylabel="MiB", xlabel="robot time (h)")
    return save(fig, path)


def report_lines(samples: list[Sample], verdict: Verdict, facts: dict) -> list[str]:
    lines = [f"soak of {facts['scenario']} (seed {facts['seed']}): {facts['sim_hours']:g} h of robot time, "
             f"{facts['ticks']} ticks in {facts['wall_s']:.0f} s wall, {len(samples)} samples",
             f"  {'process':<14} {'MiB after warm-up':>17} {'MiB at end':>10} {'growth':>7} {'fds':>9}"]
    for name, (before, after) in verdict.memory.items():
        fds_before, fds_after = verdict.fds[name]
        lines.append(f"  {name:<14} {before / 2**20:>17.1f} {after / 2**20:>10.1f} {100 * (after / before - 1):>6.1f}% "
                     f"{fds_before:>4}->{fds_after:<4}")
    per_tick = facts["recording_bytes"] / max(1, facts["ticks"])
    (cpu_first, cpu_last), (wall_first, wall_last) = verdict.ticks_per_cpu_s, verdict.ticks_per_s
    lines.append(f"  ticks per CPU second: first tenth {cpu_first:.1f}, last tenth {cpu_last:.1f} "
                 f"(wall ticks/s {wall_first:.1f}, {wall_last:.1f})")
    lines.append(f"  recording {facts['recording_bytes'] / 2**20:.1f} MiB ({per_tick:.0f} bytes/tick)")
    lines += [f"  FAILED: {p}" for p in verdict.problems] or ["  passed: flat memory, no descriptor leak, steady ticks/s"]
    return lines


def main(args) -> int:
    """`simrob soak` (args from scenarios.cli); exit 0 when the soak passed, 1 when it found a problem."""
    from scenarios.loader import load_scenario
    scenario = load_scenario(args.scenario).with_overrides(seed=args.seed)
    soak_ticks(scenario, args.sim_hours)                 # bad input says so before anything starts
    samples, verdict, facts = soak(scenario, Path(args.out), args.sim_hours)
    if args.png:
        facts["png"] = str(draw(samples, verdict, Path(args.png), scenario.dt_s))
    if args.json:
        print(json.dumps({**facts, "problems": verdict.problems, "memory": verdict.memory, "fds": verdict.fds,
                          "ticks_per_cpu_s": verdict.ticks_per_cpu_s, "ticks_per_s": verdict.ticks_per_s,
                          "samples": [asdict(s) for s in samples]}))
    else:
        print("\n".join(report_lines(samples, verdict, facts)))
    sys.stdout.flush()
    return 1 if verdict.problems else 0

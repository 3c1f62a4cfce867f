"""`simrob bench clock`: ticks per second of the lockstep, in-process and over Zenoh, against a bare barrier.

All three numbers come from the same run on the same machine, so their ratios mean something even when
the machine is loaded: the framework over Zenoh against the bare barrier is the figure of merit.
`--tls` adds the framework over Zenoh with TLS links (mutual authentication, `simrob certs`) beside the
plain one, measured right after it: the cost of encryption as a ratio. `--sweep` adds how the cost grows: ticks/s against 1, 2, 4, 8 and 16 participants, each beside a bare
barrier of as many answering processes measured just before it; `--participants` the in-process
ticks/s against idle participants; `--rust` the same run over Zenoh with 7 counters in Python and with
7 in Rust (simrob-node-rs), whose difference per tick is what a Rust node saves per step.
`--png PATH` draws them (bench.figures).

On a loaded machine one pair of runs can disagree by a factor of 2, so the bare barrier and the framework
over Zenoh run `--repeat` times, alternately: the figures are the medians, the ratio the median of the
ratios of each pair. Beside ticks/s each reports the CPU time (all its processes: user + system) per tick,
which depends far less on what else the machine runs.
"""
from __future__ import annotations

import argparse
import json
import os
import queue
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from bus.participant import Participant

ROLES = 7
SWEEP = (1, 2, 4, 8, 16)


class Idle(Participant):
    """A participant that does no work: steps every tick and publishes nothing."""

    period = 1


def _idle_scenario(folder: Path, ticks: int, participants: int = ROLES):
    from scenarios.loader import load_scenario
    roles = "".join(f'[roles.idle{i}]\nimpl = "bench.clock:Idle"\n' for i in range(participants))
    path = folder / f"idle{participants}.toml"
    path.write_text(f'[run]\nname = "idle"\nseed = 1\ndt_s = 0.05\nticks = {ticks}\n{roles}')
    return load_scenario(path)


def tree_cpu_s() -> float:
    """CPU seconds (user + system) used so far by this process and by its child processes still running."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    total = usage.ru_utime + usage.ru_stime
    me, hz = os.getpid(), os.sysconf("SC_CLK_TCK")
    for entry in os.listdir("/proc") if os.path.isdir("/proc") else ():
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # after the command name: state, ppid, ...
        if int(fields[1]) == me:
            total += (int(fields[11]) + int(fields[12])) / hz
    return total


class _Rate:
    """Ticks per second between the first and the last tick closed (start-up excluded), and the CPU time
    per tick of this process and its children from the second tick closed to tick `end_tick - 2`."""

    def __init__(self, end_tick: int) -> None:
        self.first: float | None = None
        self.last = 0.0
        self.count = 0
        self.cpu_mark_tick = end_tick - 2
        self.cpu: list[tuple[int, float]] = []

    def __call__(self, tick, _grant) -> None:
        now = time.perf_counter()
        if self.first is None:
            self.first = now
        self.last = now
        self.count += 1
        if self.count == 2 or (tick == self.cpu_mark_tick and self.cpu):
            self.cpu.append((self.count, tree_cpu_s()))

    @property
    def ticks_per_s(self) -> float:
        return (self.count - 1) / (self.last - self.first)

    @property
    def cpu_ms_per_tick(self) -> float | None:
        if len(self.cpu) < 2 or self.cpu[-1][0] == self.cpu[0][0]:
            return None
        (count0, cpu0), (count1, cpu1) = self.cpu[0], self.cpu[-1]
        return 1e3 * (cpu1 - cpu0) / (count1 - count0)


def framework_inproc(scenario) -> float:
    from bus.inproc import run_scenario
    rate = _Rate(scenario.ticks)
    run_scenario(scenario, on_tick=rate)
    return rate.ticks_per_s


def framework_zenoh(scenario, folder: Path, tls: Path | None = None) -> float:
    return framework_zenoh_run(scenario, folder, tls)["ticks_per_s"]


def framework_zenoh_run(scenario, folder: Path, tls: Path | None = None) -> dict:
    """{ticks_per_s, cpu_ms_per_tick} of the framework over Zenoh (every process of the run)."""
    from bus.launcher import run_zenoh
    rate = _Rate(scenario.ticks)
    run_zenoh(scenario, folder / f"run{len(scenario.role_names)}", "bench-clock", record=False, on_tick=rate, tls=tls)
    return {"ticks_per_s": rate.ticks_per_s, "cpu_ms_per_tick": rate.cpu_ms_per_tick}


def alternate(folder: Path, ticks: int, participants: int, repeat: int) -> dict:
    """The bare barrier and the framework over Zenoh, `repeat` times one after the other: medians of each,
    the median of the pairs' ratios, and every pair."""
    scenario = _idle_scenario(folder, ticks, participants)
    pairs = [(bare_barrier_run(ticks, participants), framework_zenoh_run(scenario, folder)) for _ in range(repeat)]
    median = statistics.median

    def cpu(runs):
        values = [r["cpu_ms_per_tick"] for r in runs if r["cpu_ms_per_tick"] is not None]
        return median(values) if values else None

    bare, zenoh = [b for b, _ in pairs], [z for _, z in pairs]
    result = {"bare_barrier_ticks_per_s": median(r["ticks_per_s"] for r in bare),
              "zenoh_ticks_per_s": median(r["ticks_per_s"] for r in zenoh),
              "zenoh_over_bare": median(z["ticks_per_s"] / b["ticks_per_s"] for b, z in pairs),
              "bare_barrier_cpu_ms_per_tick": cpu(bare), "zenoh_cpu_ms_per_tick": cpu(zenoh),
              "pairs": [{"bare_barrier_ticks_per_s": b["ticks_per_s"], "zenoh_ticks_per_s": z["ticks_per_s"],
                         "bare_barrier_cpu_ms_per_tick": b["cpu_ms_per_tick"],
                         "zenoh_cpu_ms_per_tick": z["cpu_ms_per_tick"]} for b, z in pairs]}
    return result


def framework_zenoh_tls(scenario, folder: Path) -> float:
    """framework_zenoh with TLS links, certificates made for the occasion."""
    from bus.acl import CONDUCTOR, ROUTER_USER
    from bus.tls import make_certificates
    certs = folder / "certs"
    make_certificates([*scenario.role_names, CONDUCTOR, ROUTER_USER], certs)
    return framework_zenoh(scenario, folder, tls=certs)


def _counter_scenario(folder: Path, ticks: int, impl: str, participants: int = ROLES):
    """`participants` counters that read nothing, each with `impl` (a Python class or rust:counter)."""
    from scenarios.loader import load_scenario
    roles = "".join(f'[roles.c{i}]\nimpl = "{impl}"\n' for i in range(participants))
    path = folder / f"counters-{impl.replace(':', '-')}.toml"
    path.write_text(f'[run]\nname = "counters"\nseed = 1\ndt_s = 0.05\nticks = {ticks}\n{roles}')
    return load_scenario(path)


def rust_against_python(folder: Path, ticks: int) -> dict:
    """Ticks/s over Zenoh of ROLES counters in Python and of as many in Rust, and the wall time per tick
    (ms) each costs: the same work, the same bytes, only the nodes' language differs."""
    python = framework_zenoh(_counter_scenario(folder, ticks, "scenarios.counters.roles:Counter"), folder)
    rust = framework_zenoh(_counter_scenario(folder, ticks, "rust:counter"), folder)
    return {"python_ticks_per_s": python, "rust_ticks_per_s": rust, "rust_over_python": rust / python,
            "python_ms_per_tick": 1000 / python, "rust_ms_per_tick": 1000 / rust,
            "saved_ms_per_tick": 1000 / python - 1000 / rust}


def sweep(folder: Path, ticks: int, counts: tuple[int, ...] = SWEEP, repeat: int = 1) -> list[dict]:
    """Ticks/s of the framework over Zenoh and of a bare barrier, for each number of participants."""
    rows = []
    for count in counts:
        measured = alternate(folder, ticks, count, repeat)
        measured.pop("pairs")
        rows.append({"participants": count, **measured})
    return rows


def _bare_client(endpoint: str, index: int) -> None:
    """One answering process of the bare barrier: on every grant, put an 8-byte done (main thread)."""
    import zenoh
    from bus.acl import client_config
    session = zenoh.open(zenoh.Config.from_json5(client_config([endpoint], None, None)))
    done = session.declare_publisher(f"bare/done/{index}", express=True,
                                      congestion_control=zenoh.CongestionControl.BLOCK)
    grants: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    session.declare_subscriber("bare/grant", lambda sample: grants.put(sample.payload.to_bytes()))
    session.liveliness().declare_token(f"bare/alive/{index}")
    while (payload := grants.get()) != b"stop":
        done.put(payload)
    session.close()


def bare_barrier(ticks: int, participants: int = ROLES) -> float:
    """Ticks/s of one granting process (here) and `participants` answering processes through a plain router."""
    return bare_barrier_run(ticks, participants)["ticks_per_s"]


def bare_barrier_run(ticks: int, participants: int = ROLES) -> dict:
    """{ticks_per_s, cpu_ms_per_tick} of one granting process (here, with the router) and `participants`
    answering processes through a plain router (no ACL)."""
    import zenoh
    from bus.acl import client_config
    from bus.process import free_port, wait_for_port
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = zenoh.open(zenoh.Config.from_json5(json.dumps({
        "mode": "router", "listen": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}})))
    wait_for_port("127.0.0.1", port, 10)
    clients = [subprocess.Popen([sys.executable, "-m", "bench.clock", "--bare-client", endpoint, str(i)])
               for i in range(participants)]
    session = zenoh.open(zenoh.Config.from_json5(client_config([endpoint], None, None)))
    alive: set[str] = set()
    all_alive = threading.Event()

    def on_alive(sample):
        alive.add(str(sample.key_expr))
        if len(alive) == participants:
            all_alive.set()

    session.liveliness().declare_subscriber("bare/alive/*", on_alive, history=True)
    dones: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    session.declare_subscriber("bare/done/*", lambda sample: dones.put((str(sample.key_expr),
                                                                         sample.payload.to_bytes())))
    grant = session.declare_publisher("bare/grant", express=True, congestion_control=zenoh.CongestionControl.BLOCK)
    all_alive.wait(30)
    warm_up = b"warm-up"
    answered: set[str] = set()
    while len(answered) < participants:  # until every client's subscription has reached the router
        grant.put(warm_up)
        deadline = time.monotonic() + 0.5
        while len(answered) < participants and time.monotonic() < deadline:
            try:
                key, payload = dones.get(timeout=0.1)
            except queue.Empty:
                continue
            if payload == warm_up:
                answered.add(key)
    time.sleep(0.2)
    while not dones.empty():
        dones.get()
    started = time.perf_counter()
    cpu_started = tree_cpu_s()
    for tick in range(ticks):
        if tick == 1:
            started, cpu_started = time.perf_counter(), tree_cpu_s()
        payload = tick.to_bytes(8, "little")
        grant.put(payload)
        count = 0
        while count < participants:
            if dones.get(timeout=10)[1] == payload:
                count += 1
    elapsed, cpu_s = time.perf_counter() - started, tree_cpu_s() - cpu_started
    grant.put(b"stop")
    for client in clients:
        client.wait(10)
    session.close()
    router.close()
    return {"ticks_per_s": (ticks - 1) / elapsed, "cpu_ms_per_tick": 1e3 * cpu_s / (ticks - 1)}


def _cpu(ms: float | None, label: str = " CPU per tick") -> str:
    return f"{ms:.2f} ms{label}" if ms is not None else "-"


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="simrob bench clock", description=__doc__)
    parser.add_argument("--ticks", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=3,
                        help="run the bare barrier and the framework over Zenoh this many times, alternately")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--png", type=Path, default=None, help="also draw the numbers as a PNG figure here")
    parser.add_argument("--participants", type=int, nargs="*", default=[1, 3, 7, 15, 31],
                        help="in-process runs with these numbers of idle participants (how the cost grows)")
    parser.add_argument("--sweep", action="store_true",
                        help="also ticks/s over Zenoh against 1, 2, 4, 8, 16 participants, each beside a bare barrier")
    parser.add_argument("--tls", action="store_true", help="also the framework over Zenoh with TLS links")
    parser.add_argument("--rust", action="store_true",
                        help="also 7 counters over Zenoh in Python against 7 in Rust (needs `make rust`)")
    parser.add_argument("--bare-client", nargs=2, metavar=("ENDPOINT", "INDEX"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.bare_client:
        _bare_client(args.bare_client[0], int(args.bare_client[1]))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        scenario = _idle_scenario(folder, args.ticks)
        measured = alternate(folder, args.ticks, ROLES, max(1, args.repeat))
        bare, zenoh_rate = measured["bare_barrier_ticks_per_s"], measured["zenoh_ticks_per_s"]
        tls_rate = framework_zenoh_tls(scenario, folder) if args.tls else None
        inproc = framework_inproc(scenario)
        growth = {n: framework_inproc(_idle_scenario(folder, args.ticks, n)) for n in args.participants}
        rows = sweep(folder, args.ticks, repeat=max(1, args.repeat)) if args.sweep else []
        rust = rust_against_python(folder, args.ticks) if args.rust else None
    report = {"participants": ROLES, "ticks": args.ticks, "repeat": len(measured["pairs"]), **measured,
              "inproc_ticks_per_s": inproc, "inproc_over_bare": inproc / bare,
              "load_average": os.getloadavg(),
              "inproc_ticks_per_s_by_participants": {str(n): rate for n, rate in growth.items()}}
    if rows:
        report["sweep"] = rows
    if tls_rate is not None:
        report.update({"zenoh_tls_ticks_per_s": tls_rate, "tls_over_plain": tls_rate / zenoh_rate})
    if rust:
        report["rust"] = rust
    if args.png is not None:
        from bench.figures import write
        write("clock", report, args.png)
    if args.json:
        print(json.dumps(report))
    else:
        ratio = report["zenoh_over_bare"]
        load = " ".join(f"{v:.1f}" for v in report["load_average"])
        print(f"lockstep clock, {ROLES} participants doing no work, {args.ticks} ticks, medians of "
              f"{report['repeat']} alternate runs (load average {load})")
        print(f"  bare Zenoh barrier      {bare:9.0f} ticks/s   1.00x        {_cpu(report['bare_barrier_cpu_ms_per_tick'])}")
        print(f"  framework over Zenoh    {zenoh_rate:9.0f} ticks/s   {ratio:.2f}x of bare "
              f"{_cpu(report['zenoh_cpu_ms_per_tick'])}")
        for pair in report["pairs"]:
            print(f"    one pair: bare {pair['bare_barrier_ticks_per_s']:6.0f}, framework {pair['zenoh_ticks_per_s']:6.0f} "
                  f"ticks/s = {pair['zenoh_ticks_per_s'] / pair['bare_barrier_ticks_per_s']:.2f}x")
        if tls_rate is not None:
            print(f"  framework over TLS      {tls_rate:9.0f} ticks/s   {tls_rate / bare:.2f}x of bare, "
                  f"{tls_rate / zenoh_rate:.2f}x of plain")
        print(f"  framework in-process    {inproc:9.0f} ticks/s   {inproc / bare:.2f}x of bare")
        for n, rate in growth.items():
            print(f"  in-process, {n:>3} participants {rate:9.0f} ticks/s   {rate / inproc:.2f}x of {ROLES}")
        if rust:
            print(f"  {ROLES} counters in Python  {rust['python_ticks_per_s']:9.0f} ticks/s   "
                  f"{rust['python_ms_per_tick']:.2f} ms per tick")
            print(f"  {ROLES} counters in Rust    {rust['rust_ticks_per_s']:9.0f} ticks/s   "
                  f"{rust['rust_ms_per_tick']:.2f} ms per tick   {rust['rust_over_python']:.2f}x of Python")
        if rows:
            print("ticks/s against participants (each beside a bare barrier of as many processes)")
            print(f"  {'participants':>12} {'bare barrier':>13} {'framework':>10} {'ratio':>6}   CPU ms per tick: bare, framework")
            for r in rows:
                print(f"  {r['participants']:>12} {r['bare_barrier_ticks_per_s']:>13.0f} "
                      f"{r['zenoh_ticks_per_s']:>10.0f} {r['zenoh_over_bare']:>5.2f}x   "
                      f"{_cpu(r['bare_barrier_cpu_ms_per_tick'], '')}, {_cpu(r['zenoh_cpu_ms_per_tick'], '')}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

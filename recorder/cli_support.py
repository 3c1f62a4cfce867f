"""The `simrob replay`, `simrob inspect` and `simrob view` commands: argument parsing, summaries, exit codes.

Exit codes: 0 ok (replay equal), 1 divergence or a failed replay run, 2 bad input. With --json the
last line printed is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

from bus.errors import ScenarioError, SimulationError
from recorder.errors import RecordingError, RecordingWarning

OK, DIVERGED, BAD_INPUT = 0, 1, 2


def add_replay_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("run", help="a run folder (runs/<run_id>) or its run.mcap")
    parser.add_argument("--live", action="append", metavar="ROLE", default=None,
                        help="run this role live (repeatable); default: every role")
    parser.add_argument("--until", type=int, metavar="TICK", help="stop after this tick")
    parser.add_argument("--impl", action="append", metavar="[ROLE=]module:Class", default=[],
                        help="run a live role with another implementation (ROLE= may be left out with one --live)")
    parser.add_argument("--json", action="store_true", help="print a JSON object as the last line")
    return parser


def add_inspect_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("run", help="a run folder (runs/<run_id>) or its run.mcap")
    parser.add_argument("--json", action="store_true", help="print a JSON object as the last line")
    return parser


def add_view_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("run", help="a run folder (runs/<run_id>) or its run.mcap")
    parser.add_argument("--rebuild", action="store_true", help="write run.rrd again even when it exists")
    parser.add_argument("--no-viewer", action="store_true", help="only write run.rrd")
    return parser


def _finish(payload: dict[str, Any], as_json: bool, code: int) -> int:
    if as_json:
        print(json.dumps({**payload, "exit": code}, sort_keys=True))
    return code


def _bad_input(exc: Exception, as_json: bool) -> int:
    print(f"error: {exc}", file=sys.stderr)
    return _finish({"error": str(exc)}, as_json, BAD_INPUT)


def parse_impls(impls: list[str], live: list[str] | None) -> dict[str, str]:
    """['role=module:Class' or 'module:Class'] -> {role: 'module:Class'}; ValueError when ambiguous."""
    overrides = {}
    for item in impls:
        role, sep, impl = item.rpartition("=")
        if not sep:
            if not live or len(live) != 1:
                raise ValueError(f"--impl {item}: say which role it is for (ROLE=module:Class) or give one --live ROLE")
            role, impl = live[0], item
        if role in overrides:
            raise ValueError(f"--impl given twice for role {role!r}")
        overrides[role] = impl
    return overrides


def run_replay(args: argparse.Namespace) -> int:
    """`simrob replay RUN [--live ROLE ...] [--until TICK] [--impl [ROLE=]module:Class] [--json]`."""
    from recorder.replay import replay

    try:
        overrides = parse_impls(args.impl, args.live)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RecordingWarning)
            result = replay(args.run, live=args.live, until=args.until, impl_overrides=overrides)
    except (RecordingError, ScenarioError, ValueError) as exc:
        return _bad_input(exc, args.json)
    except SimulationError as exc:
        print(f"replay failed: {exc}", file=sys.stderr)
        return _finish({"error": str(exc), "equal": False}, args.json, DIVERGED)
    for note in result.warnings:
        print(f"warning: {note}", file=sys.stderr)
    print(f"replay of {args.run}: live {', '.join(result.live) or '-'}; played {', '.join(result.played) or '-'}")
    print(f"ticks {result.ticks} (last {result.last_tick})")
    print(f"fingerprint {result.fingerprint}")
    print(f"recorded    {result.recorded_fingerprint}")
    if result.equal:
        print("equal: the replay reproduces the recording")
        return _finish(result.as_dict(), args.json, OK)
    divergence = result.first_divergence
    if divergence is not None:
        print(f"DIVERGED at tick {divergence.tick}, key {divergence.key}, role {divergence.role}: {divergence.problem}")
    for key, count in result.differing.items():
        extra = f", max |difference| {result.max_abs_difference[key]:.6g}" if key in result.max_abs_difference else ""
        print(f"  {key}: differs at {count} ticks{extra}")
    return _finish(result.as_dict(), args.json, DIVERGED)


def inspection(path: str | Path) -> dict[str, Any]:
    """What `simrob inspect` reports, as a dict (raises RecordingError)."""
    from recorder.reader import RunReader

    reader = RunReader(path, quiet=True)
    meta = reader.metadata
    ticks = sum(1 for _ in reader.ticks()) if reader.last_tick is not None else 0
    events = [{"kind": e.kind, "tick": e.tick, "payload": _jsonable(e.payload)} for e in reader.events()]
    return {"scenario": meta["scenario"], "seed": meta["seed"], "run_id": meta["run_id"], "dt_s": meta["dt_s"],
            "roles": meta["roles"], "ticks": ticks, "last_tick": reader.last_tick,
            "sim_s": None if reader.last_tick is None else (reader.last_tick + 1) * meta["dt_s"],
            "complete": reader.complete, "segments": [p.name for p in reader.segments],
            "channels": reader.channels(), "fingerprint": reader.fingerprint.hex() if reader.fingerprint else None,
            "faults": [e for e in events if e["kind"] == "fault"], "swaps": [e for e in events if e["kind"] == "swap"],
            "attachments": sorted(reader.attachments), "versions": meta["versions"], "summary": reader.summary,
            "warnings": reader.warnings}


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, bytes):
        return value.hex()
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


def run_inspect(args: argparse.Namespace) -> int:
    """`simrob inspect RUN [--json]`."""
    try:
        info = inspection(args.run)
    except (RecordingError, ScenarioError) as exc:
        return _bad_input(exc, args.json)
    for note in info["warnings"]:
        print(f"warning: {note}", file=sys.stderr)
    state = "closed" if info["complete"] else "NOT closed (cut off; read to its last complete chunk)"
    print(f"run {info['run_id']}: scenario {info['scenario']}, seed {info['seed']}, dt {info['dt_s']} s, {state}")
    print(f"roles: {', '.join(info['roles'])}")
    print(f"ticks: {info['ticks']} (last {info['last_tick']}, sim {info['sim_s']} s); "
          f"segments: {', '.join(info['segments'])}")
    print(f"fingerprint: {info['fingerprint']}")
    print("channels:")
    for topic, count in info["channels"].items():
        print(f"  {topic:<32} {count:>8}")
    for kind in ("faults", "swaps"):
        print(f"{kind}: {len(info[kind])}")
        for event in info[kind]:
            print(f"  tick {event['tick']}: {event['payload']}")
    return _finish(info, args.json, OK)


def run_view(args: argparse.Namespace) -> int:
    """`simrob view RUN`: write run.rrd if needed and open it in the Rerun viewer."""
    from recorder.reader import RunReader
    from recorder.rerun_view import RRD_NAME, rrd_from_recording

    try:
        folder = RunReader(args.run, quiet=True).segments[0].parent
        rrd = folder / RRD_NAME
        if args.rebuild or not rrd.is_file():
            rrd = rrd_from_recording(folder)
    except (RecordingError, ScenarioError) as exc:
        return _bad_input(exc, False)
    print(f"rerun recording: {rrd}")
    if not args.no_viewer:
        viewer = Path(sys.executable).parent / "rerun"
        subprocess.Popen([str(viewer) if viewer.exists() else "rerun", str(rrd)])
    return OK


def replay_main(argv: list[str] | None = None) -> int:
    return run_replay(add_replay_arguments(argparse.ArgumentParser(prog="simrob replay")).parse_args(argv))


def inspect_main(argv: list[str] | None = None) -> int:
    return run_inspect(add_inspect_arguments(argparse.ArgumentParser(prog="simrob inspect")).parse_args(argv))


def view_main(argv: list[str] | None = None) -> int:
    return run_view(add_view_arguments(argparse.ArgumentParser(prog="simrob view")).parse_args(argv))

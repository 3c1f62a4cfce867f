"""The run recorder: writes one run's ticks, events, metadata and scenario files to an MCAP segment."""
from __future__ import annotations

import hashlib
import json
import os
import platform
import socket
import sys
import time
from collections.abc import Mapping
from datetime import datetime, timezone
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any


from bus.codec import encode_value
from bus.errors import ScenarioError
from bus.keys import split_key
from recorder.errors import RecordingError
from recorder.mcap_stream import McapStream, stream_start
from recorder.layout import (ENCODING, EVENT_TOPICS, FINGERPRINT_TOPIC, FIXED_TOPICS, FORMAT, GRANT_TOPIC,
                             LIBRARY, PROFILE, RUN_METADATA, SEGMENT_METADATA, SIDECAR, SUMMARY_METADATA,
                             TICKS_PER_CHUNK, pending_path, segment_path, segment_paths)
from scenarios.loader import SCENARIOS_DIR
from scenarios.model import Scenario

#: Packages whose versions go into the metadata (fixed for a pinned environment).
VERSIONED_PACKAGES = ("simrob", "numpy", "msgpack", "eclipse-zenoh", "trimesh", "mcap", "rerun-sdk")
_MEDIA_TYPES = {".toml": "application/toml", ".dxf": "image/vnd.dxf", ".obj": "model/obj", ".stl": "model/stl",
                ".json": "application/json", ".yaml": "application/yaml", ".yml": "application/yaml",
                ".png": "image/png", ".pgm": "image/x-portable-graymap", ".txt": "text/plain",
                ".mtl": "model/mtl"}
_WALL_KEYS = ("wall_s", "host", "started_utc", "finished_utc")


def package_versions() -> dict[str, str]:
    """{package: version} of the packages a run's bytes depend on."""
    found = {}
    for name in VERSIONED_PACKAGES:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = "not installed"
    return found


def _walk_strings(value: Any, field: str):
    if isinstance(value, str):
        yield field, value
    elif isinstance(value, Mapping):
        for key in value:
            yield from _walk_strings(value[key], f"{field}.{key}")
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from _walk_strings(item, f"{field}[{i}]")


def scenario_files(scenario: Scenario) -> dict[str, Path]:
    """{name relative to the scenario folder: path} of the TOML and every file its tables name.

    Strings in the sections, role params and event fields that name an existing file relative to
    the scenario's folder count as references; an absolute path to a file is a ScenarioError,
    because the recording could not carry it.
    """
    files = {scenario.path.name: scenario.path}
    tables = [(name, scenario.sections[name]) for name in scenario.sections]
    tables += [(f"roles.{spec.name}", spec.params) for spec in scenario.roles]
    tables += [(f"events[{i}]", event.fields) for i, event in enumerate(scenario.events)]
    for table_field, table in tables:
        for field, text in _walk_strings(table, table_field):
            if not text or "\n" in text or len(text) > 4096:
                continue
            candidate = scenario.directory / text
            if not candidate.is_file():
                continue
            if Path(text).is_absolute():
                raise ScenarioError(str(scenario.path), field, f"{text!r} is an absolute path",
                                    "write it relative to the scenario file so recordings carry it")
            files.setdefault(os.path.normpath(text).replace(os.sep, "/"), candidate)
    return files


def _media_type(name: str) -> str:
    return _MEDIA_TYPES.get(Path(name).suffix.lower(), "application/octet-stream")


def _json_default(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.hex()
    raise TypeError(f"a {type(value).__name__} cannot go into the recording's metadata; use JSON values")


def _metadata_strings(values: Mapping[str, Any]) -> dict[str, str]:
    """{key: JSON text} (bytes as hex), keys sorted: MCAP metadata holds strings only."""
    return {key: json.dumps(values[key], sort_keys=True, default=_json_default) for key in sorted(values)}


class RunWriter:
    """One segment of a run's recording; the runtime calls write_tick/write_event/flush, then close.

    path: the segment file (e.g. runs/<run_id>/run.mcap); roles: the run's role names. Everything
    written is a function of the calls: log/publish times are sim ns, attachments carry time 0.

    The segment's chunks hold TICKS_PER_CHUNK ticks each (zstd finds far more to share across ticks
    than within one). A flush that does not complete a chunk writes the messages since the last flush
    to the pending file beside the segment (`run.mcap.pending`: an MCAP stream of one chunk per
    flush, without indexes or summary) instead, so every flushed tick survives a SIGKILL as before; the pending file is removed
    once its ticks are in a chunk of the segment, and RunReader reads it after a segment cut off by a
    crash.
    """

    def __init__(self, path: Path, scenario: Scenario, run_id: str, roles: list[str], *,
                 segment: int = 0, resumed_after_tick: int | None = None, impls: dict[str, str] | None = None):
        self.path = Path(path)
        self.segment = segment
        self.last_tick = resumed_after_tick
        self._segment_last: int | None = None
        self.messages = 0
        self.bytes = 0
        self._closed = False
        self._started_wall = time.time()
        self._started_mono = time.monotonic()
        files = scenario_files(scenario)
        blobs = {name: files[name].read_bytes() for name in files}
        source = ""
        if scenario.path.resolve().is_relative_to(SCENARIOS_DIR):
            source = scenario.path.resolve().relative_to(SCENARIOS_DIR).as_posix()
        self.run_metadata = {
            "format": FORMAT, "scenario": scenario.name, "scenario_file": scenario.path.name,
            "scenario_source": source, "seed": scenario.seed, "run_id": run_id, "dt_s": scenario.dt_s,
            "ticks": scenario.ticks, "roles": list(roles), "versions": package_versions(),
            "attachments": {name: hashlib.sha256(blobs[name]).hexdigest() for name in blobs},
        }
        if impls:  # `simrob run --impl ROLE=IMPL`: a replay runs these roles with the same implementations
            self.run_metadata["impls"] = dict(sorted(impls.items()))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._pending_path = pending_path(self.path)
        self._pending_path.unlink(missing_ok=True)        # an earlier writer's, of the file replaced now
        self._pending_handle = None
        self._pending_from = 0             # the records of the chunk in progress up to here are in the pending file
        self._window_ns: tuple[int, int] | None = None           # log times of the messages since the last flush
        self._chunk_ticks = 0                                    # ticks in the segment's chunk in progress
        self._stream = open(self.path, "wb")
        self._mcap = McapStream(self._stream, profile=PROFILE, library=LIBRARY)
        self._mcap.metadata(RUN_METADATA, _metadata_strings(self.run_metadata))
        self._mcap.metadata(SEGMENT_METADATA, _metadata_strings(
            {"index": segment, "resumed_after_tick": resumed_after_tick}))
        for name in blobs:
            self._mcap.attachment(name, _media_type(name), blobs[name])
        self._channels: dict[str, int] = {}
        for topic in FIXED_TOPICS:
            self._channel(topic, {})
        self._mcap.flush()  # header, metadata and attachments reach the OS before the first tick
        self._write_sidecar({"status": "recording"})

    @classmethod
    def resume(cls, run_dir: Path, scenario: Scenario, run_id: str, roles: list[str]) -> "RunWriter":
        """Continue a run whose recorder died: a new segment after the last one on disk.

        The new writer's `last_tick` is the last tick the earlier segments hold completely (None when
        none): the runtime continues after it. A restarted runtime may also re-send ticks up to it
        (e.g. from an older checkpoint): they are written again and the reader checks them equal.
        """
        from recorder.reader import RunReader

        run_dir = Path(run_dir)
        existing = segment_paths(run_dir)
        if not existing:
            raise RecordingError(str(run_dir), "no segment to resume (no run.mcap)",
                                 "start a new recording with RunWriter(path, ...)")
        reader = RunReader(run_dir, quiet=True)
        if reader.metadata["run_id"] != run_id:
            raise RecordingError(str(existing[0]), f"holds run {reader.metadata['run_id']!r}, not {run_id!r}",
                                 "resume into the run's own folder")
        last = reader.last_tick
        return cls(segment_path(run_dir, len(existing)), scenario, run_id, roles,
                   segment=len(existing), resumed_after_tick=last, impls=reader.metadata.get("impls"))

    def _channel(self, topic: str, metadata: dict[str, str]) -> int:
        channel_id = self._channels.get(topic)
        if channel_id is None:
            channel_id = self._mcap.channel(topic, ENCODING, metadata)
            self._channels[topic] = channel_id
        return channel_id

    def _add(self, topic: str, sequence: int, sim_ns: int, data: bytes) -> None:
        self._mcap.message(self._channels[topic], sequence, sim_ns, data)
        window = self._window_ns
        self._window_ns = (sim_ns, sim_ns) if window is None else (min(window[0], sim_ns), max(window[1], sim_ns))
        self.messages += 1
        self.bytes += len(data)

    def _flush_pending(self) -> None:
        """The records since the last flush, as one chunk of the pending file, handed to the OS."""
        parts = self._mcap.parts
        if parts == self._pending_from or self._window_ns is None:
            return
        chunk = self._mcap.partial_chunk(self._pending_from, *self._window_ns)
        if self._pending_handle is None:
            self._pending_handle = open(self._pending_path, "wb")
            chunk = stream_start(PROFILE, LIBRARY) + chunk
        self._pending_handle.write(chunk)
        self._pending_handle.flush()
        self._pending_from, self._window_ns = parts, None

    def _drop_pending(self) -> None:
        """Remove the pending file: its ticks are in the segment now."""
        self._pending_from, self._window_ns = 0, None
        if self._pending_handle is not None:
            self._pending_handle.close()
            self._pending_handle = None
        self._pending_path.unlink(missing_ok=True)

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: the recording is closed")

    def write_tick(self, tick: int, sim_ns: int, grant: bytes, writes: list[tuple[str, bytes]],
                   fingerprint: bytes) -> None:
        """One tick: the grant's bytes, the tick's ("role/entry", envelope bytes) sorted by key, the chain value.

        sim_ns: the tick's sim time in ns (log and publish time of every message); fingerprint: 32 bytes.
        """
        self._check_open()
        if self._segment_last is not None and tick <= self._segment_last:
            raise ValueError(f"tick {tick} written after tick {self._segment_last}; ticks must increase")
        if len(fingerprint) != 32:
            raise ValueError(f"fingerprint of tick {tick} has {len(fingerprint)} bytes, not 32")
        keys = [key for key, _ in writes]
        if keys != sorted(set(keys)):
            raise ValueError(f"writes of tick {tick} must be sorted by key without repeats")
        self._add(GRANT_TOPIC, tick, sim_ns, bytes(grant))
        for key, data in writes:
            if key not in self._channels:
                role, _ = split_key(key)
                self._channel(key, {"role": role})
            self._add(key, tick, sim_ns, bytes(data))
        self._add(FINGERPRINT_TOPIC, tick, sim_ns, encode_value(bytes(fingerprint)))
        self._chunk_ticks += 1
        self._segment_last = tick
        self.last_tick = tick if self.last_tick is None else max(self.last_tick, tick)

    def write_event(self, kind: str, tick: int, sim_ns: int, payload: dict) -> None:
        """A swap, fault or operator event at `tick` (payload: a canonical-encodable dict)."""
        self._check_open()
        if kind not in EVENT_TOPICS:
            raise ValueError(f"event kind {kind!r} is not one of {sorted(EVENT_TOPICS)}")
        self._add(EVENT_TOPICS[kind], tick, sim_ns, encode_value(dict(payload)))

    def flush(self) -> None:
        """Hand everything written so far to the OS, so that it survives a SIGKILL of this process: the
        chunk in progress once it holds TICKS_PER_CHUNK ticks, else the messages since the last flush
        to the pending file."""
        self._check_open()
        if self._chunk_ticks >= TICKS_PER_CHUNK:
            self._mcap.flush()
            self._chunk_ticks = 0
            self._drop_pending()
        else:
            self._flush_pending()

    def close(self, summary: dict, wall: dict | None = None) -> None:
        """Write the summary (deterministic facts only) and the footer; wall-clock facts go to run.json."""
        self._check_open()
        misplaced = [key for key in _WALL_KEYS if key in summary]
        if misplaced:
            raise ValueError(f"summary keys {misplaced} are wall-clock facts; pass them as close(wall=...)")
        self._mcap.flush()
        self._mcap.metadata(SUMMARY_METADATA, _metadata_strings(summary))
        self._mcap.finish()
        self._stream.close()
        self._drop_pending()
        self._closed = True
        self._write_sidecar({"status": "closed", **(wall or {})})

    def _write_sidecar(self, facts: dict) -> None:
        sidecar = self.path.parent / SIDECAR
        previous = {}
        if sidecar.is_file():
            try:
                previous = json.loads(sidecar.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                previous = {}
        segments = previous.get("segments", {}) if previous.get("run_id") == self.run_metadata["run_id"] else {}
        now = time.time()
        segments[self.path.name] = {
            "started_utc": datetime.fromtimestamp(self._started_wall, timezone.utc).isoformat(),
            "recorder_open_s": round(time.monotonic() - self._started_mono, 6),
            "host": socket.gethostname(), "pid": os.getpid(), "python": sys.version.split()[0],
            "platform": platform.platform(), "updated_utc": datetime.fromtimestamp(now, timezone.utc).isoformat(),
            **facts,
        }
        body = {"run_id": self.run_metadata["run_id"], "scenario": self.run_metadata["scenario"],
                "segments": segments}
        tmp = sidecar.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(body, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        os.replace(tmp, sidecar)

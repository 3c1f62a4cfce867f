"""Reads a run's MCAP segments back as one recording: metadata, attachments, ticks in order, events."""
from __future__ import annotations

import atexit
import hashlib
import json
import os
import shutil
import struct
import tempfile
import warnings
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path, PurePosixPath
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Header, Message, Metadata
from mcap.stream_reader import CRCValidationError, breakup_chunk

from bus.codec import CodecError, Envelope, decode_value, encode_value
from recorder.errors import RecordingError, RecordingWarning
from recorder.layout import (EVENT_TOPICS, FINGERPRINT_TOPIC, FIXED_TOPICS, FORMAT, GRANT_TOPIC, PROFILE, RUN_METADATA,
                             SEGMENT_METADATA, SUMMARY_METADATA, pending_path, segment_index, segment_paths)

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_KIND_OF_TOPIC = {topic: kind for kind, topic in EVENT_TOPICS.items()}
PENDING = object()  # marks where a segment's records end and its pending file's begin
_TOP_LEVEL = {Opcode.HEADER: Header, Opcode.METADATA: Metadata, Opcode.CHANNEL: Channel,
              Opcode.DATA_END: DataEnd, Opcode.FOOTER: Footer}


@dataclass(frozen=True)
class TickRecord:
    """One recorded tick: grant bytes, the writes ("role/entry", envelope bytes) sorted by key, chain value."""

    tick: int
    sim_ns: int
    grant: bytes
    writes: list[tuple[str, bytes]]
    fingerprint: bytes

    def values(self) -> dict[str, Any]:
        """{"role/entry": decoded value} of this tick's writes."""
        return {key: Envelope.decode(data).v for key, data in self.writes}


@dataclass(frozen=True)
class EventRecord:
    """A recorded swap or fault event."""

    kind: str
    tick: int
    sim_ns: int
    payload: dict


class _Segment:
    """One MCAP file, read record by record; a file cut off by a crash yields its complete part."""

    def __init__(self, path: Path):
        self.path = path
        self.cut: str | None = None
        self.closed = False
        self.metadata: dict[str, dict[str, Any]] = {}
        self.attachments: dict[str, bytes] = {}
        self.profile: str | None = None

    def _fail(self, problem: str, fix: str = "") -> RecordingError:
        return RecordingError(str(self.path), problem, fix)

    def _parse(self, opcode: int, body: bytes) -> Any:
        stream = ReadDataStream(BytesIO(body))
        if opcode == Opcode.MESSAGE:
            return Message.read(stream, len(body))
        if opcode == Opcode.CHUNK:
            return Chunk.read(stream)
        if opcode == Opcode.ATTACHMENT:
            stored = struct.unpack("<I", body[-4:])[0]
            if stored and stored != zlib.crc32(body[:-4]):
                raise self._fail("an attachment fails its CRC (the file is corrupt)", "record the run again")
            return Attachment.read(stream)
        cls = _TOP_LEVEL.get(opcode)
        return None if cls is None else cls.read(stream)

    def records(self) -> Iterator[Any]:
        """Header, Metadata, Attachment, Channel and Message records in file order (chunks opened). A segment
        cut off by a crash is followed by the records of its pending file (recorder.writer.RunWriter), after
        the marker PENDING."""
        yield from self._file_records(self.path)
        pending = pending_path(self.path)
        if not self.closed and pending.is_file():
            cut = self.cut
            yield PENDING
            yield from self._file_records(pending, metadata=False)
            self.cut, self.closed = f"{cut}; its last flushed ticks are read from {pending.name}", False

    def _file_records(self, path: Path, metadata: bool = True) -> Iterator[Any]:
        self.cut, self.closed = None, False
        try:
            handle = open(path, "rb")
        except OSError as exc:
            raise self._fail(f"cannot be opened ({exc.strerror})", "check the path") from exc
        with handle:
            size = os.fstat(handle.fileno()).st_size
            magic = handle.read(8)
            if len(magic) < 8 and MAGIC.startswith(magic):
                self.cut = f"cut off at byte {len(magic)}, inside its MCAP magic"
                return
            if magic != MAGIC:
                raise self._fail("is not an MCAP file (bad magic bytes)", "give a run folder or a run.mcap file")
            offset, crc = 8, zlib.crc32(MAGIC)
            while True:
                head = handle.read(9)
                if len(head) < 9:
                    self.cut = (f"ends at byte {size} without its footer (its recorder stopped before closing it)"
                                if offset == size else f"cut off inside a record header at byte {offset} of {size}")
                    return
                opcode, length = struct.unpack("<BQ", head)
                if offset + 9 + length > size:
                    self.cut = f"cut off inside a record at byte {offset} of {size}"
                    return
                if opcode == 0 or opcode > 0x7F:
                    raise self._fail(f"holds an invalid record (opcode {opcode:#x}) at byte {offset}",
                                     "the file is corrupt; record the run again")
                body = handle.read(length)
                crc_before = crc
                crc = zlib.crc32(body, zlib.crc32(head, crc))
                try:
                    record = self._parse(opcode, body)
                except RecordingError:
                    raise
                except Exception as exc:  # noqa: BLE001 - a malformed record body raises many types
                    raise self._fail(f"holds a malformed record (opcode {opcode:#x}) at byte {offset}: {exc}",
                                     "the file is corrupt; record the run again") from exc
                offset += 9 + length
                if isinstance(record, Header):
                    self.profile = record.profile
                    if record.profile != PROFILE:
                        raise self._fail(f"is an MCAP file of profile {record.profile!r}, not a simrob recording",
                                         "give a recording made by `simrob run`")
                elif isinstance(record, Metadata):
                    if metadata:
                        self.metadata[record.name] = record.metadata
                elif isinstance(record, Attachment):
                    self.attachments[record.name] = record.data
                elif isinstance(record, DataEnd):
                    if record.data_section_crc and record.data_section_crc != crc_before:
                        raise self._fail("fails its data section CRC (the file is corrupt)", "record the run again")
                elif isinstance(record, Footer):
                    if handle.read(8) != MAGIC:
                        self.cut = "cut off inside its closing magic bytes"
                        return
                    self.closed = True
                    return
                elif isinstance(record, Chunk):
                    try:
                        yield from breakup_chunk(record, validate_crc=True)
                    except CRCValidationError as exc:
                        raise self._fail(f"a chunk at byte {offset - 9 - length} fails its CRC ({exc})",
                                         "the file is corrupt; record the run again") from exc
                    except Exception as exc:  # noqa: BLE001 - corrupt chunk contents
                        raise self._fail(f"a chunk at byte {offset - 9 - length} is malformed: {exc}",
                                         "the file is corrupt; record the run again") from exc
                elif isinstance(record, (Channel, Message)):
                    yield record

    def items(self) -> Iterator[TickRecord | EventRecord]:
        """Complete ticks and events in file order; a tick without its fingerprint message is left out."""
        topics: dict[int, str] = {}
        pending: dict[str, Any] | None = None
        last, from_pending = -1, False
        for record in self.records():
            if record is PENDING:                 # the pending file: its own channel ids, and it may repeat
                topics, pending, from_pending = {}, None, True   # the ticks of a chunk written just before
                continue
            if isinstance(record, Channel):
                topics[record.id] = record.topic
                continue
            topic = topics.get(record.channel_id)
            if topic is None:
                raise self._fail(f"a message names channel {record.channel_id}, which is not declared",
                                 "the file is corrupt; record the run again")
            tick, sim_ns = record.sequence, record.log_time
            if topic == GRANT_TOPIC:
                pending = {"tick": tick, "sim_ns": sim_ns, "grant": record.data, "writes": []}
            elif topic in _KIND_OF_TOPIC:
                yield EventRecord(_KIND_OF_TOPIC[topic], tick, sim_ns, self._decode(record.data, topic))
            elif pending is None or pending["tick"] != tick:
                raise self._fail(f"a {topic!r} message of tick {tick} is not preceded by that tick's grant",
                                 "the file was not written by simrob's recorder")
            elif topic == FINGERPRINT_TOPIC:
                fingerprint = self._decode(record.data, topic)
                if not isinstance(fingerprint, bytes) or len(fingerprint) != 32:
                    raise self._fail(f"the fingerprint of tick {tick} is not 32 bytes", "record the run again")
                if not (from_pending and tick <= last):
                    last = tick
                    yield TickRecord(tick, sim_ns, pending["grant"], pending["writes"], fingerprint)
                pending = None
            else:
                pending["writes"].append((topic, record.data))

    def _decode(self, data: bytes, topic: str) -> Any:
        try:
            return decode_value(data)
        except CodecError as exc:
            raise self._fail(f"a {topic!r} message is not canonical msgpack ({exc})", "record the run again") from exc


def _decode_metadata(segment: _Segment, name: str) -> dict[str, Any]:
    try:
        return {key: json.loads(text) for key, text in segment.metadata[name].items()}
    except ValueError as exc:
        raise segment._fail(f"metadata {name!r} is not JSON ({exc})", "record the run again") from exc


class RunReader:
    """A recorded run: a run folder, or one of its segment files (all segments are read as one).

    Attributes: metadata (dict: scenario, seed, run_id, dt_s, roles, versions, ...), summary (dict,
    None when the run was not closed), attachments (name -> bytes), segments (paths), last_tick,
    fingerprint (32 bytes of the last complete tick, None when none), warnings (list of str).
    """

    def __init__(self, path_or_dir: str | Path, *, quiet: bool = False):
        path = Path(path_or_dir)
        if path.is_dir():
            paths = segment_paths(path)
            if not paths:
                raise RecordingError(str(path), "holds no run.mcap", "give a run folder written by `simrob run`")
        elif path.is_file():
            paths = segment_paths(path.parent) if segment_index(path) is not None else [path]
        else:
            raise RecordingError(str(path), "no such file or folder", "give a run folder or a run.mcap file")
        self.segments = paths
        self.warnings: list[str] = []
        self._quiet = quiet
        self._segments = [_Segment(p) for p in paths]
        self._take_after: list[int] = []
        self._counts: dict[str, int] = dict.fromkeys(FIXED_TOPICS, 0)
        self._fingerprints: dict[int, bytes] = {}
        self.last_tick: int | None = None
        self.fingerprint: bytes | None = None
        self.metadata: dict[str, Any] = {}
        self.summary: dict[str, Any] | None = None
        self.attachments: dict[str, bytes] = {}
        self._scan()

    def _warn(self, message: str) -> None:
        self.warnings.append(message)
        if not self._quiet:
            warnings.warn(message, RecordingWarning, stacklevel=3)

    def _scan(self) -> None:
        seen_events: set[tuple[str, int, bytes]] = set()
        for number, segment in enumerate(self._segments):
            after = -1 if self.last_tick is None else self.last_tick
            self._take_after.append(after)
            last_here = after
            for item in segment.items():
                if isinstance(item, EventRecord):
                    key = (item.kind, item.tick, encode_value(item.payload))
                    if key not in seen_events:
                        seen_events.add(key)
                        topic = EVENT_TOPICS[item.kind]
                        self._counts[topic] = self._counts.get(topic, 0) + 1
                    continue
                if item.tick <= after:
                    if self._fingerprints.get(item.tick, item.fingerprint) != item.fingerprint:
                        raise RecordingError(str(segment.path), f"re-records tick {item.tick} with another "
                                             "fingerprint than the segment before it",
                                             "the restarted run diverged; record the run again")
                    continue
                if item.tick <= last_here:
                    raise segment._fail(f"tick {item.tick} comes after tick {last_here}",
                                        "the file was not written by simrob's recorder")
                last_here = item.tick
                self._fingerprints[item.tick] = item.fingerprint
                for topic in [GRANT_TOPIC, FINGERPRINT_TOPIC] + [key for key, _ in item.writes]:
                    self._counts[topic] = self._counts.get(topic, 0) + 1
                self.last_tick, self.fingerprint = item.tick, item.fingerprint
            self._check_segment(number, segment)

    def _check_segment(self, number: int, segment: _Segment) -> None:
        if RUN_METADATA not in segment.metadata:
            if segment.cut and number > 0:
                self._warn(f"{segment.path}: {segment.cut}, before its run metadata (a restarted recorder "
                           "that died at once); left out")
                return
            if segment.cut:
                raise segment._fail(f"is {segment.cut}, before its run metadata", "the run recorded nothing")
            raise segment._fail("is an MCAP file without simrob run metadata", "give a recording made by `simrob run`")
        metadata = _decode_metadata(segment, RUN_METADATA)
        if metadata.get("format") != FORMAT:
            raise segment._fail(f"is in recording format {metadata.get('format')!r}; this simrob reads {FORMAT!r}",
                                f"use the simrob version that recorded it ({metadata.get('versions', {})})")
        if number == 0:
            self.metadata = metadata
        elif metadata["run_id"] != self.metadata["run_id"] or metadata["attachments"] != self.metadata["attachments"]:
            raise segment._fail(f"belongs to run {metadata['run_id']!r}, not to {self.metadata['run_id']!r}",
                                "keep only one run's segments in a run folder")
        if SEGMENT_METADATA in segment.metadata:
            index = _decode_metadata(segment, SEGMENT_METADATA).get("index")
            if index != number:
                raise segment._fail(f"is segment {index} of its run but stands at position {number}",
                                    "restore the run folder's files as the recorder wrote them")
        if number == 0:
            for name, expected in metadata["attachments"].items():
                data = segment.attachments.get(name)
                if data is None or hashlib.sha256(data).hexdigest() != expected:
                    raise segment._fail(f"attachment {name!r} is missing or altered", "record the run again")
            self.attachments = {name: segment.attachments[name] for name in metadata["attachments"]}
        if segment.cut:
            self._warn(f"{segment.path}: {segment.cut}; read up to its last complete chunk "
                       f"(last complete tick: {self.last_tick})")
        if number == len(self._segments) - 1:
            self.summary = _decode_metadata(segment, SUMMARY_METADATA) if SUMMARY_METADATA in segment.metadata else None

    @property
    def complete(self) -> bool:
        """True when the last segment was closed (it has its summary and footer)."""
        return self._segments[-1].closed and self.summary is not None

    def ticks(self) -> Iterator[TickRecord]:
        """Every complete tick in tick order, each once across segments."""
        for segment, after in zip(self._segments, self._take_after):
            for item in segment.items():
                if isinstance(item, TickRecord) and item.tick > after:
                    yield item

    def series(self, key: str) -> Iterator[tuple[int, int, Any]]:
        """(tick, sim_ns, decoded value) of every recorded write of `key` ('role/entry'), in tick order."""
        for record in self.ticks():
            for written, data in record.writes:
                if written == key:
                    yield record.tick, record.sim_ns, Envelope.decode(data).v

    def events(self) -> list[EventRecord]:
        """Swap, fault and operator events in recorded order, each once across segments."""
        found, seen = [], set()
        for segment in self._segments:
            for item in segment.items():
                if isinstance(item, EventRecord):
                    key = (item.kind, item.tick, encode_value(item.payload))
                    if key not in seen:
                        seen.add(key)
                        found.append(item)
        return found

    def channels(self) -> dict[str, int]:
        """{topic: message count} over the recording, the clock and event channels always listed (a tick
        recorded in two segments counts once)."""
        return dict(sorted(self._counts.items()))

    def fingerprint_at(self, tick: int) -> bytes | None:
        """The chain value after the last recorded tick <= `tick` (empty ticks are skipped), None before any."""
        if tick in self._fingerprints:
            return self._fingerprints[tick]
        earlier = [t for t in self._fingerprints if t <= tick]
        return self._fingerprints[max(earlier)] if earlier else None

    def extract(self, directory: Path) -> Path:
        """Write the scenario's files into `directory` as they lay beside the TOML; returns the TOML's path."""
        names = list(self.attachments)
        depth = max((PurePosixPath(n).parts.count("..") for n in names), default=0)
        root = Path(directory).resolve()
        base = root.joinpath(*(["scenario"] * (depth + 1)))
        for name in names:
            target = (base / name).resolve()
            if not target.is_relative_to(root):
                raise RecordingError(str(self.segments[0]), f"attachment name {name!r} leaves the scenario folder",
                                     "the file was not written by simrob's recorder")
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(self.attachments[name])
        return base / self.metadata["scenario_file"]

    def scenario(self, directory: Path | None = None):
        """The recorded scenario, rebuilt from the attachments in `directory` (default: a temporary
        folder removed when the process exits)."""
        from scenarios.loader import load_scenario

        if directory is None:
            directory = Path(tempfile.mkdtemp(prefix="simrob-recording-"))
            atexit.register(shutil.rmtree, directory, True)
        return load_scenario(self.extract(directory))
